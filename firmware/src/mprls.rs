//! Honeywell MPRLS0025PA pressure sensor (0–25 psi absolute) over I²C.
//!
//! Every call is one bounded bus transaction; nothing here waits for the
//! conversion. A measurement is `start_conversion` (`AA 00 00`), then, once
//! the conversion is over, `read` (status + 24-bit count). [`Conversion`]
//! decides "is it over yet?" from the EOC pin or the elapsed time, so the
//! device loop can poll it every cycle without blocking.
//!
//! Every status bit and every bus error reaches the caller as an [`Error`]:
//! public drivers for this part wait forever, drop read errors, or test the
//! saturation bit with a mask that never matches.
//!
//! Six sensors share address 0x18, one per channel of a TCA9548A: an
//! `Mprls` works unchanged over a [`crate::mux::Channel`], which selects
//! and reads back the channel before every transaction (why, and the bus
//! time that costs, is in [`crate::mux`]). The bus errors the driver
//! passes on are then the mux's, which say whether the sensor, the mux or
//! the bus failed.

use core::task::Poll;

use embedded_hal::i2c::{Error as _, ErrorKind, I2c};

use crate::clock::Clock;

/// The factory-default 7-bit address (others are orderable, see HARDWARE.md).
pub const DEFAULT_ADDRESS: u8 = 0x18;

/// The "exit standby, measure" command.
pub const START_CONVERSION: [u8; 3] = [0xAA, 0x00, 0x00];

/// Output count at 0 psi (10 % of 2^24), transfer function A.
pub const COUNTS_MIN: u32 = 0x19_999A;
/// Output count at 25 psi (90 % of 2^24), transfer function A.
pub const COUNTS_MAX: u32 = 0xE6_6666;
/// Pressure at [`COUNTS_MIN`], kPa absolute.
pub const PRESSURE_MIN_KPA: f32 = 0.0;
/// Pressure at [`COUNTS_MAX`]: 25 psi in kPa absolute.
pub const PRESSURE_MAX_KPA: f32 = 172.369;

/// Transfer function A: output counts to kPa absolute.
///
/// Linear through (`COUNTS_MIN`, 0) and (`COUNTS_MAX`, 172.369). Counts
/// outside the 10 %–90 % band convert on the same line (below 0 kPa or above
/// 172.369 kPa); whether that is a fault is the caller's decision.
pub fn counts_to_kpa(counts: u32) -> f32 {
    // Both operands are below 2^24, so the difference is exact in f32.
    let offset = counts as f32 - COUNTS_MIN as f32;
    let span = (COUNTS_MAX - COUNTS_MIN) as f32;
    PRESSURE_MIN_KPA + offset * (PRESSURE_MAX_KPA - PRESSURE_MIN_KPA) / span
}

/// The sensor's status byte, kept whole so no bit is lost.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Status(pub u8);

impl Status {
    /// Set when the device is powered; a clear bit means no valid data.
    pub const POWERED: u8 = 0x40;
    /// Set while a conversion runs; the data bytes are stale.
    pub const BUSY: u8 = 0x20;
    /// Set when the sensor's calibration memory failed its integrity check.
    pub const MEMORY_ERROR: u8 = 0x04;
    /// Set when the internal math saturated; the count is clipped.
    pub const MATH_SATURATION: u8 = 0x01;
    /// The bits that carry meaning; the others read 0.
    pub const MASK: u8 = Self::POWERED | Self::BUSY | Self::MEMORY_ERROR | Self::MATH_SATURATION;

    /// `Ok` when the status says the data is valid (`status & MASK == POWERED`),
    /// else the most serious problem as an error that carries the whole byte.
    ///
    /// Order: not powered (nothing else means anything), memory integrity
    /// (permanent fault), busy (data not ready), saturation (data clipped).
    pub fn check<E>(self) -> Result<(), Error<E>> {
        let bits = self.0;
        if bits & Self::POWERED == 0 {
            Err(Error::NotPowered(self))
        } else if bits & Self::MEMORY_ERROR != 0 {
            Err(Error::MemoryIntegrity(self))
        } else if bits & Self::BUSY != 0 {
            Err(Error::Busy(self))
        } else if bits & Self::MATH_SATURATION != 0 {
            Err(Error::MathSaturation(self))
        } else {
            Ok(())
        }
    }
}

/// Everything that can go wrong talking to an MPRLS.
///
/// Status variants carry the full [`Status`] so a combination of faults is
/// visible to the caller even though the variant names only one of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Error<E> {
    /// Bus error, unchanged; a missing sensor is `ErrorKind::NoAcknowledge`.
    I2c(E),
    /// Status bit 0x40 clear.
    NotPowered(Status),
    /// Status bit 0x04 set.
    MemoryIntegrity(Status),
    /// Status bit 0x20 set.
    Busy(Status),
    /// Status bit 0x01 set.
    MathSaturation(Status),
    /// Still busy (by EOC pin or status) past the conversion deadline.
    Timeout,
}

/// One valid measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Raw 24-bit output count.
    pub counts: u32,
    /// `counts_to_kpa(counts)`, kPa absolute.
    pub pressure_kpa: f32,
}

/// Driver for one MPRLS at one address on one bus (or one mux channel).
#[derive(Debug)]
pub struct Mprls<I2C> {
    i2c: I2C,
    address: u8,
}

impl<I2C: I2c> Mprls<I2C> {
    /// Takes the bus; no bytes are sent.
    pub const fn new(i2c: I2C, address: u8) -> Self {
        Self { i2c, address }
    }

    /// Gives the bus back.
    pub fn release(self) -> I2C {
        self.i2c
    }

    /// The 7-bit address this driver talks to.
    pub const fn address(&self) -> u8 {
        self.address
    }

    /// Starts one conversion: writes `AA 00 00`.
    pub fn start_conversion(&mut self) -> Result<(), Error<I2C::Error>> {
        self.i2c
            .write(self.address, &START_CONVERSION)
            .map_err(Error::I2c)
    }

    /// Reads the status byte alone (1-byte read), e.g. to poll for busy
    /// without an EOC pin. Faults are in the returned byte, not an error:
    /// busy is the expected answer here.
    pub fn read_status(&mut self) -> Result<Status, Error<I2C::Error>> {
        let mut buf = [0u8; 1];
        self.i2c.read(self.address, &mut buf).map_err(Error::I2c)?;
        let [status] = buf;
        Ok(Status(status))
    }

    /// Reads status and the 24-bit big-endian count (4-byte read).
    ///
    /// Any status fault, busy included, is an error: the count that came
    /// with it is not a measurement.
    pub fn read(&mut self) -> Result<Sample, Error<I2C::Error>> {
        let mut buf = [0u8; 4];
        self.i2c.read(self.address, &mut buf).map_err(Error::I2c)?;
        let [status, high, mid, low] = buf;
        Status(status).check()?;
        let counts = u32::from_be_bytes([0, high, mid, low]);
        Ok(Sample {
            counts,
            pressure_kpa: counts_to_kpa(counts),
        })
    }

    /// Presence check at start-up: one 1-byte status read.
    ///
    /// `Ok(None)` when the address is not acknowledged (no sensor there),
    /// `Ok(Some(status))` when a device answered (its status may still
    /// show a fault), `Err` for any other bus error.
    pub fn probe(&mut self) -> Result<Option<Status>, I2C::Error> {
        let mut buf = [0u8; 1];
        match self.i2c.read(self.address, &mut buf) {
            Ok(()) => {
                let [status] = buf;
                Ok(Some(Status(status)))
            }
            Err(e) if matches!(e.kind(), ErrorKind::NoAcknowledge(_)) => Ok(None),
            Err(e) => Err(e),
        }
    }
}

/// When a conversion counts as over, and when it has failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Timing {
    /// Without an EOC pin: read once this long after the start (datasheet:
    /// about 5 ms).
    pub ready_after_us: u64,
    /// Still busy this long after the start: [`Error::Timeout`].
    pub timeout_us: u64,
}

impl Timing {
    /// 5 ms nominal conversion, 10 ms deadline.
    pub const DEFAULT: Self = Self {
        ready_after_us: 5_000,
        timeout_us: 10_000,
    };
}

impl Default for Timing {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// A conversion in progress on one sensor; polled, never waited on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Conversion {
    started_us: u64,
    timing: Timing,
}

impl Conversion {
    /// Sends `AA 00 00` and notes the time the conversion began (after the
    /// write, when the sensor has the command).
    pub fn start<I2C: I2c>(
        sensor: &mut Mprls<I2C>,
        clock: &impl Clock,
        timing: Timing,
    ) -> Result<Self, Error<I2C::Error>> {
        sensor.start_conversion()?;
        Ok(Self {
            started_us: clock.now_us(),
            timing,
        })
    }

    /// When the conversion was started, µs on the caller's clock.
    pub const fn started_us(&self) -> u64 {
        self.started_us
    }

    /// At most one 4-byte read; `Pending` until the sample is ready.
    ///
    /// `eoc` is the level of the sensor's EOC pin if it is wired (high =
    /// conversion over); `None` falls back to `timing.ready_after_us`. A
    /// sensor that still says busy, by pin or by status, past
    /// `timing.timeout_us` is [`Error::Timeout`]; other faults come back
    /// as soon as they are read.
    pub fn poll<I2C: I2c>(
        &self,
        sensor: &mut Mprls<I2C>,
        clock: &impl Clock,
        eoc: Option<bool>,
    ) -> Poll<Result<Sample, Error<I2C::Error>>> {
        let elapsed = clock.now_us().saturating_sub(self.started_us);
        let timed_out = elapsed >= self.timing.timeout_us;
        let ready = eoc.unwrap_or(elapsed >= self.timing.ready_after_us);
        if !ready {
            return if timed_out {
                Poll::Ready(Err(Error::Timeout))
            } else {
                Poll::Pending
            };
        }
        match sensor.read() {
            Err(Error::Busy(_)) if timed_out => Poll::Ready(Err(Error::Timeout)),
            Err(Error::Busy(_)) => Poll::Pending,
            result => Poll::Ready(result),
        }
    }
}

//! The rig's I²C bus: a TCA9548A at 0x70 with one MPRLS0025PA at 0x18 on
//! each of its first channels, failing the way the Teensy's LPI2C reports
//! it. Sensors take 5 ms to convert, report busy meanwhile, and can be
//! pulled out, stuck busy, frozen or made to report errors; the mux can
//! switch to the wrong channel, and the bus can be held low.
//!
//! Errors are the controller's status bits ([`Lpi2cError`]): a NACK comes
//! with BUS_BUSY set, as the real controller reports it (the STOP after
//! the NACK is not out yet), and a stuck line is a pin-low timeout after
//! the board's [`PIN_LOW_TIMEOUT_US`]. Sensors selected together answer
//! together: their bytes are ANDed on the wire, with no error at all.

use std::{
    cell::{Cell, RefCell},
    rc::Rc,
};

use embedded_hal::i2c::Operation;
use firmware::{Clock, lpi2c::Lpi2cError, mprls, mux::RecoverableBus};

use crate::{SimTime, plant::Plant};

/// The mux's address (A0..A2 low).
pub const MUX_ADDRESS: u8 = firmware::mux::DEFAULT_ADDRESS;
/// Conversion time of a simulated sensor (µs).
pub const CONVERSION_US: u64 = 5_000;
/// How long a transaction on a stuck bus takes to fail: the board's
/// pin-low timeout (`board::i2c::PIN_LOW_TIMEOUT_US`).
pub const PIN_LOW_TIMEOUT_US: u64 = 1_000;
/// One I²C clock at 400 kHz (ns).
const CLOCK_NS: u64 = 2_500;
/// A recovery: nine clocks and a STOP (the controller's reset and the
/// mux's RESET pulse take well under a clock).
const RECOVERY_CLOCKS: u64 = 10;

/// A missing device: NACK detected, the bus still busy.
const NACK: Lpi2cError = Lpi2cError(Lpi2cError::NACK_DETECTED | Lpi2cError::BUS_BUSY);
/// SDA held low: the pin-low timeout, the bus busy.
const STUCK: Lpi2cError = Lpi2cError(Lpi2cError::PIN_LOW_TIMEOUT | Lpi2cError::BUS_BUSY);

/// Time a transaction holds the bus: an address byte per operation, the
/// data bytes, and start/stop.
fn bus_time_us(ops: &[Operation<'_>]) -> u64 {
    let bytes: usize = ops
        .iter()
        .map(|op| {
            1 + match op {
                Operation::Write(b) => b.len(),
                Operation::Read(b) => b.len(),
            }
        })
        .sum();
    ((bytes as u64 * 9 + 2) * CLOCK_NS).div_ceil(1_000)
}

/// What can be done to one sensor.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SensorFaults {
    /// Unplugged: its address is not acknowledged.
    pub absent: bool,
    /// Never finishes converting.
    pub stuck_busy: bool,
    /// Status bits it reports (0x04 memory error, 0x01 saturation; clearing
    /// 0x40 "powered" is done with `unpowered`).
    pub error_bits: u8,
    /// Reports "not powered".
    pub unpowered: bool,
    /// Frozen: converts and answers OK, always with the same count.
    pub stuck: bool,
}

/// What can be done to the mux and the bus.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BusFaults {
    /// The mux switches to the next channel, not the one asked for, and
    /// its control register reads back what it actually selected.
    pub mux_wrong: bool,
    /// A device holds SDA low: every transaction, mux selects included,
    /// fails with a pin-low timeout, and recovery fails, until it lets go.
    pub stuck: bool,
}

struct SimSensor {
    converting_until: Option<u64>,
    /// The last conversion's count; `None` before the first.
    counts: Option<u32>,
}

impl SimSensor {
    /// Takes a write; `AA 00 00` starts a conversion.
    fn write(&mut self, bytes: &[u8], faults: SensorFaults, now: u64) {
        if bytes == mprls::START_CONVERSION {
            self.converting_until = Some(if faults.stuck_busy {
                u64::MAX
            } else {
                now + CONVERSION_US
            });
        }
    }

    /// Status and count, as the sensor drives them onto the wire.
    fn answer(
        &mut self,
        faults: SensorFaults,
        now: u64,
        pressure_kpa: impl FnOnce() -> f64,
    ) -> [u8; 4] {
        let busy = self.converting_until.is_some_and(|end| now < end);
        if !busy
            && self.converting_until.take().is_some()
            && !(faults.stuck && self.counts.is_some())
        {
            self.counts = Some(kpa_to_counts(pressure_kpa()));
        }
        let powered = if faults.unpowered {
            0
        } else {
            mprls::Status::POWERED
        };
        let status = powered | if busy { mprls::Status::BUSY } else { 0 } | faults.error_bits;
        let [_, c2, c1, c0] = self.counts.unwrap_or(0).to_be_bytes();
        [status, c2, c1, c0]
    }
}

/// The bus, shared by the mux driver. Each transaction takes its time on
/// a 400 kHz wire (9 clocks a byte, 2 for start and stop), so the device
/// loop's rate includes the bus's cost.
pub struct SimBus {
    time: SimTime,
    plant: Rc<RefCell<Plant>>,
    sensors: Vec<SimSensor>,
    faults: Rc<RefCell<Vec<SensorFaults>>>,
    bus_faults: Rc<Cell<BusFaults>>,
    /// The channels the mux connects.
    mask: u8,
    /// Transactions seen, every address (for tests of the bus budget).
    pub transactions: u64,
    /// Calls of [`RecoverableBus::recover`].
    pub recoveries: u64,
}

/// Inverse of transfer function A: the sensor's count for a pressure.
fn kpa_to_counts(kpa: f64) -> u32 {
    let (lo, hi) = (f64::from(mprls::COUNTS_MIN), f64::from(mprls::COUNTS_MAX));
    let span = f64::from(mprls::PRESSURE_MAX_KPA - mprls::PRESSURE_MIN_KPA);
    let counts = lo + (kpa - f64::from(mprls::PRESSURE_MIN_KPA)) * (hi - lo) / span;
    counts.round().clamp(0.0, f64::from(0x00FF_FFFFu32)) as u32
}

impl SimBus {
    /// A bus with one sensor per entry of `faults`, on channels 0..,
    /// reading `plant`; `bus_faults` act on the mux and the wires.
    pub fn new(
        time: SimTime,
        plant: Rc<RefCell<Plant>>,
        faults: Rc<RefCell<Vec<SensorFaults>>>,
        bus_faults: Rc<Cell<BusFaults>>,
    ) -> Self {
        let n = faults.borrow().len();
        let sensors = (0..n)
            .map(|_| SimSensor {
                converting_until: None,
                counts: None,
            })
            .collect();
        Self {
            time,
            plant,
            sensors,
            faults,
            bus_faults,
            mask: 0,
            transactions: 0,
            recoveries: 0,
        }
    }

    fn mux_transaction(&mut self, ops: &mut [Operation<'_>]) {
        for op in ops {
            match op {
                Operation::Write(bytes) => {
                    if let Some(&mask) = bytes.last() {
                        self.mask = if self.bus_faults.get().mux_wrong {
                            mask.rotate_left(1)
                        } else {
                            mask
                        };
                    }
                }
                Operation::Read(buf) => buf.iter_mut().for_each(|b| *b = self.mask),
            }
        }
    }

    /// Every sensor on a selected channel takes part; none answering is a NACK.
    fn sensor_transaction(&mut self, ops: &mut [Operation<'_>]) -> Result<(), Lpi2cError> {
        let now = self.time.now_us();
        let t_s = now as f64 * 1e-6;
        let faults = self.faults.borrow();
        let mut answering = Vec::new();
        for (channel, (sensor, f)) in self.sensors.iter_mut().zip(faults.iter()).enumerate() {
            if self.mask & (1 << channel) == 0 {
                continue;
            }
            if f.absent {
                // Pulled out: whatever it was doing is lost.
                sensor.converting_until = None;
            } else {
                answering.push((channel, sensor, *f));
            }
        }
        if answering.is_empty() {
            return Err(NACK);
        }
        for op in ops {
            match op {
                Operation::Write(bytes) => {
                    for (_, sensor, f) in &mut answering {
                        sensor.write(bytes, *f, now);
                    }
                }
                Operation::Read(buf) => {
                    buf.fill(0xFF);
                    for (channel, sensor, f) in &mut answering {
                        let plant = &self.plant;
                        let answer = sensor
                            .answer(*f, now, || plant.borrow_mut().pressure_kpa(*channel, t_s));
                        // Open drain: a 0 from any sensor wins.
                        for (slot, byte) in buf.iter_mut().zip(answer) {
                            *slot &= byte;
                        }
                    }
                }
            }
        }
        Ok(())
    }
}

impl embedded_hal::i2c::ErrorType for SimBus {
    type Error = Lpi2cError;
}

impl embedded_hal::i2c::I2c for SimBus {
    fn transaction(&mut self, address: u8, ops: &mut [Operation<'_>]) -> Result<(), Lpi2cError> {
        self.transactions += 1;
        if self.bus_faults.get().stuck {
            self.time.advance_us(PIN_LOW_TIMEOUT_US);
            return Err(STUCK);
        }
        self.time.advance_us(bus_time_us(ops));
        match address {
            MUX_ADDRESS => {
                self.mux_transaction(ops);
                Ok(())
            }
            mprls::DEFAULT_ADDRESS => self.sensor_transaction(ops),
            _ => Err(NACK),
        }
    }
}

impl RecoverableBus for SimBus {
    /// Frees the bus unless the device still holds SDA; the RESET pulse
    /// leaves the mux with no channel selected.
    fn recover(&mut self) -> bool {
        self.recoveries += 1;
        self.time
            .advance_us((RECOVERY_CLOCKS * CLOCK_NS).div_ceil(1_000));
        self.mask = 0;
        !self.bus_faults.get().stuck
    }
}

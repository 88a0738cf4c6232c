//! TCA9548A I²C mux, checked on every transaction, and the start-up scan of
//! its channels.
//!
//! All six MPRLS answer at 0x18, so a mux left on the wrong channel gives
//! another actuator's pressure with a healthy status: nothing in the
//! sensor's answer shows it. A driver that caches the selection (xca9548a
//! does) trusts a select the mux took but reported as failed, one it never
//! saw after a glitch or a reset, and one whose byte was corrupted on the
//! way. So before every transaction a [`Channel`] writes the select byte
//! (`1 << ch`) and reads the control register back; a read-back that
//! differs is [`Error::Mismatch`] and the transaction is not done. There
//! is no cache, so nothing stale survives an error. The mux takes a new
//! selection at the select's STOP, so the write and the read-back are two
//! transactions, not one with a repeated START.
//!
//! The select and the read-back are one byte each, two lines of code;
//! xca9548a's API offers them only beside its cache and its
//! "could not acquire" error, so this driver talks to the bus itself.
//!
//! Bus time at 400 kHz, 2.5 µs a clock (START 1 clock, a byte with its ACK
//! 9, STOP 1): select 20 clocks (50 µs), read-back 20 (50 µs), MPRLS read
//! of status + count 47 (117.5 µs), start `AA 00 00` 38 (95 µs). A sensor
//! per cycle is a read and a start, each behind its own select and
//! read-back: 165 clocks, 412.5 µs; six sensors 990 clocks, 2.48 ms of
//! the 5 ms conversion (the cached select cost 105 clocks, 1.58 ms for
//! six). They fit, with the bus idle half the time.
//!
//! A stuck bus (a device holding SDA low after a brown-out mid-byte) fails
//! every transaction with a pin-low timeout, each costing the timeout
//! (1 ms on the board: six sensors would spend 6 ms a cycle on it). The
//! driver then stops using the bus: every
//! transaction is [`Error::BusStuck`] without touching it, and at growing
//! intervals one of them calls [`RecoverableBus::recover`] instead. Once
//! that frees the bus, transactions go through again by themselves. See
//! [`RECOVERY_WAIT_MAX`] for the intervals.

use core::cell::RefCell;

use embedded_hal::i2c::{ErrorKind, ErrorType, I2c, Operation};

use crate::mprls::Mprls;

/// The mux's 7-bit address with A0..A2 low (0x70–0x77 by those pins).
pub const DEFAULT_ADDRESS: u8 = 0x70;
/// Channels 0..=7.
pub const CHANNELS: usize = 8;
/// Most transactions refused between two attempts at recovery. The first
/// transaction after the bus is found stuck tries to recover it; after the
/// n-th failed attempt in a row the next 2^n − 1 are refused (1, 3, 7, 15,
/// then 31 each time), at no bus time. The device loop tries each of six
/// sensors once a 5 ms cycle while the bus is stuck: recovery every cycle
/// at first, then at least once every 6 cycles (30 ms), so a freed bus is
/// back within 32 transactions. A transaction that gets through (or fails
/// otherwise than stuck) starts the sequence afresh. A failed recovery
/// costs little (nine clocks, a reset); the back-off keeps a bus that
/// stays stuck from being reset over and over, each time one the device
/// loop's sensors is tried.
pub const RECOVERY_WAIT_MAX: u16 = 31;
const RECOVERY_STEPS_MAX: u8 = 5;
const _: () = assert!(RECOVERY_WAIT_MAX == (1 << RECOVERY_STEPS_MAX) - 1);

/// A bus that can be freed when a device holds a line low.
pub trait RecoverableBus: I2c {
    /// Nine SCL clocks, a STOP, the controller reset with its timing
    /// reapplied, and a pulse on the mux's RESET line; true if the bus is
    /// free afterwards.
    fn recover(&mut self) -> bool;
}

/// What the mux driver needs to know about a bus error beyond its kind.
pub trait BusErrorClass {
    /// A line is held low: nothing on the bus can answer until it is freed.
    fn is_stuck(&self) -> bool;
}

/// What a failed transaction through the mux means for the rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Diagnosis {
    /// The mux is on the channel and nothing acknowledged the address.
    Missing,
    /// The mux read back another selection than the one written.
    MuxMismatch,
    /// A line is held low; the bus is being recovered.
    BusStuck,
    /// Any other bus failure, a mux that does not answer included.
    Bus,
}

/// An error that says what it means for the rig without its type.
pub trait Diagnose {
    /// The diagnosis.
    fn diagnosis(&self) -> Diagnosis;
}

/// Everything that can go wrong in a transaction through the mux.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Error<E> {
    /// The select write or the read-back failed on the bus (a missing mux
    /// does not acknowledge its address). The transaction was not done.
    Mux(E),
    /// The mux reads back `read` after `wanted` was written. The
    /// transaction was not done.
    Mismatch {
        /// The mask written.
        wanted: u8,
        /// The mask read back.
        read: u8,
    },
    /// The bus is stuck; no transaction is done until it has been freed.
    BusStuck,
    /// The transaction itself failed after the channel was confirmed.
    Device(E),
    /// The mux was already in use. One transaction runs at a time on one
    /// thread, so this cannot happen; it is a value rather than a panic.
    InUse,
}

impl<E: embedded_hal::i2c::Error> embedded_hal::i2c::Error for Error<E> {
    /// The device's kind passes through; a NACK of the mux is not a
    /// missing device, so it is `Other`, as a mismatch is.
    fn kind(&self) -> ErrorKind {
        match self {
            Self::Device(e) => e.kind(),
            Self::Mux(e) => match e.kind() {
                ErrorKind::NoAcknowledge(_) => ErrorKind::Other,
                kind => kind,
            },
            Self::BusStuck => ErrorKind::Bus,
            Self::Mismatch { .. } | Self::InUse => ErrorKind::Other,
        }
    }
}

impl<E: embedded_hal::i2c::Error> Diagnose for Error<E> {
    fn diagnosis(&self) -> Diagnosis {
        match self {
            Self::Device(e) if matches!(e.kind(), ErrorKind::NoAcknowledge(_)) => {
                Diagnosis::Missing
            }
            Self::Mismatch { .. } => Diagnosis::MuxMismatch,
            Self::BusStuck => Diagnosis::BusStuck,
            Self::Device(_) | Self::Mux(_) | Self::InUse => Diagnosis::Bus,
        }
    }
}

impl<E: core::fmt::Debug> core::fmt::Display for Error<E> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Mux(e) => write!(f, "mux select or read-back failed: {e:?}"),
            Self::Mismatch { wanted, read } => {
                write!(f, "mux reads back {read:#010b}, {wanted:#010b} written")
            }
            Self::BusStuck => f.write_str("bus stuck"),
            Self::Device(e) => write!(f, "bus error: {e:?}"),
            Self::InUse => f.write_str("mux in use"),
        }
    }
}

/// Whether the bus works, and how long to wait before freeing it again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Health {
    Working,
    /// Stuck: `refuse` more transactions, then try to recover.
    Stuck {
        refuse: u16,
    },
}

#[derive(Debug)]
struct Shared<I2C> {
    bus: I2C,
    health: Health,
    /// Times found stuck or not freed since a transaction last got through
    /// (or failed otherwise): the step of the back-off.
    episodes: u8,
}

impl<I2C> Shared<I2C>
where
    I2C: RecoverableBus,
    I2C::Error: BusErrorClass,
{
    fn stuck(&mut self) -> Error<I2C::Error> {
        let steps = self.episodes.min(RECOVERY_STEPS_MAX);
        self.health = Health::Stuck {
            refuse: (1 << steps) - 1,
        };
        self.episodes = self.episodes.saturating_add(1);
        Error::BusStuck
    }

    /// A stuck error starts recovery; others are wrapped.
    fn check<T>(
        &mut self,
        result: Result<T, I2C::Error>,
        wrap: fn(I2C::Error) -> Error<I2C::Error>,
    ) -> Result<T, Error<I2C::Error>> {
        result.map_err(|e| if e.is_stuck() { self.stuck() } else { wrap(e) })
    }

    /// `op` on the bus, behind the select and its read-back, or refused
    /// while the bus is stuck.
    fn run(
        &mut self,
        mux: u8,
        mask: u8,
        op: impl FnOnce(&mut I2C) -> Result<(), I2C::Error>,
    ) -> Result<(), Error<I2C::Error>> {
        if let Health::Stuck { refuse } = &mut self.health {
            if let Some(left) = refuse.checked_sub(1) {
                *refuse = left;
                return Err(Error::BusStuck);
            }
            if !self.bus.recover() {
                return Err(self.stuck());
            }
            self.health = Health::Working;
        }
        let result = self.checked(mux, mask, op);
        if !matches!(result, Err(Error::BusStuck)) {
            self.episodes = 0;
        }
        result
    }

    /// Select, read back, compare, then `op`.
    fn checked(
        &mut self,
        mux: u8,
        mask: u8,
        op: impl FnOnce(&mut I2C) -> Result<(), I2C::Error>,
    ) -> Result<(), Error<I2C::Error>> {
        let written = self.bus.write(mux, &[mask]);
        self.check(written, Error::Mux)?;
        let mut buf = [0u8];
        let read = self.bus.read(mux, &mut buf);
        self.check(read, Error::Mux)?;
        let [read] = buf;
        if read != mask {
            return Err(Error::Mismatch { wanted: mask, read });
        }
        let done = op(&mut self.bus);
        self.check(done, Error::Device)
    }
}

/// A TCA9548A shared by the devices on its channels.
#[derive(Debug)]
pub struct Tca9548a<I2C> {
    shared: RefCell<Shared<I2C>>,
    address: u8,
}

impl<I2C> Tca9548a<I2C> {
    /// Takes the bus; no bytes are sent.
    pub const fn new(bus: I2C, address: u8) -> Self {
        Self {
            shared: RefCell::new(Shared {
                bus,
                health: Health::Working,
                episodes: 0,
            }),
            address,
        }
    }

    /// The mux's 7-bit address.
    pub const fn address(&self) -> u8 {
        self.address
    }

    /// The bus on channel `channel` (0..=7), or `None` for another number.
    pub fn channel(&self, channel: u8) -> Option<Channel<'_, I2C>> {
        let mask = 1u8.checked_shl(u32::from(channel))?;
        Some(Channel { mux: self, mask })
    }

    /// Channels 0..N in order; N ≤ 8 is checked at compile time.
    pub fn channels<const N: usize>(&self) -> [Channel<'_, I2C>; N] {
        const { assert!(N <= CHANNELS, "a TCA9548A has 8 channels") };
        core::array::from_fn(|i| Channel {
            mux: self,
            mask: 1 << i,
        })
    }

    /// Gives the bus back.
    pub fn release(self) -> I2C {
        self.shared.into_inner().bus
    }
}

/// One channel of a [`Tca9548a`], as a bus of its own.
#[derive(Debug)]
pub struct Channel<'a, I2C> {
    mux: &'a Tca9548a<I2C>,
    mask: u8,
}

impl<I2C: ErrorType> ErrorType for Channel<'_, I2C> {
    type Error = Error<I2C::Error>;
}

impl<I2C> Channel<'_, I2C>
where
    I2C: RecoverableBus,
    I2C::Error: BusErrorClass,
{
    fn run(
        &mut self,
        op: impl FnOnce(&mut I2C) -> Result<(), I2C::Error>,
    ) -> Result<(), Error<I2C::Error>> {
        let mut shared = self.mux.shared.try_borrow_mut().map_err(|_| Error::InUse)?;
        shared.run(self.mux.address, self.mask, op)
    }
}

/// Each call is the same call on the bus, behind the select and read-back.
impl<I2C> I2c for Channel<'_, I2C>
where
    I2C: RecoverableBus,
    I2C::Error: BusErrorClass,
{
    fn transaction(
        &mut self,
        address: u8,
        operations: &mut [Operation<'_>],
    ) -> Result<(), Self::Error> {
        self.run(|bus| bus.transaction(address, operations))
    }

    fn read(&mut self, address: u8, read: &mut [u8]) -> Result<(), Self::Error> {
        self.run(|bus| bus.read(address, read))
    }

    fn write(&mut self, address: u8, write: &[u8]) -> Result<(), Self::Error> {
        self.run(|bus| bus.write(address, write))
    }

    fn write_read(
        &mut self,
        address: u8,
        write: &[u8],
        read: &mut [u8],
    ) -> Result<(), Self::Error> {
        self.run(|bus| bus.write_read(address, write, read))
    }
}

/// Why a mux scan stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScanError<E> {
    /// Channel numbers go 0..=7 on a TCA9548A.
    InvalidChannel(u8),
    /// Probing a channel failed other than by its device's NACK.
    Channel {
        /// The channel being probed.
        channel: u8,
        /// What failed; [`Error::Mux`] with a NACK is a missing mux.
        error: Error<E>,
    },
}

impl<E: core::fmt::Debug> core::fmt::Display for ScanError<E> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::InvalidChannel(c) => write!(f, "no mux channel {c}"),
            Self::Channel { channel, error } => write!(f, "channel {channel}: {error}"),
        }
    }
}

/// Finds which of `channels` have an MPRLS answering at `address`.
///
/// Probes each channel with a 1-byte status read through the checked
/// channel, so a mux that does not answer ([`Error::Mux`]) or is elsewhere
/// ([`Error::Mismatch`]) is told apart from an empty channel (the sensor's
/// NACK). Returns a mask with bit `ch` set for each channel that answered,
/// whatever its status says.
pub fn find_sensors<I2C>(
    mux: &Tca9548a<I2C>,
    channels: &[u8],
    address: u8,
) -> Result<u8, ScanError<I2C::Error>>
where
    I2C: RecoverableBus,
    I2C::Error: BusErrorClass,
{
    let mut present = 0u8;
    for &channel in channels {
        let bus = mux
            .channel(channel)
            .ok_or(ScanError::InvalidChannel(channel))?;
        let mask = bus.mask;
        let answered = Mprls::new(bus, address)
            .probe()
            .map_err(|error| ScanError::Channel { channel, error })?;
        if answered.is_some() {
            present |= mask;
        }
    }
    Ok(present)
}

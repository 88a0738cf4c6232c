//! The i.MX RT1062 LPI2C controller's errors, as its status register (MSR)
//! reports them, without the hardware.
//!
//! imxrt-hal 0.6.0 returns the whole MSR as the error of a failed transfer,
//! and its embedded-hal `kind()` answers `ErrorKind::Bus` whenever BUS_BUSY
//! is set, before it looks at NACK_DETECTED. The controller reports a NACK
//! with the bus still busy (the STOP it sends after the NACK is not out
//! yet), so through that `kind()` a missing sensor reads as a bus error, and
//! a pin-low timeout (a stuck line) is `Other`. [`Lpi2cError`] keeps the
//! raw bits the board adapter gets from `ControllerStatus::bits()` and
//! classifies them by what went wrong first, the bus being busy last.

use embedded_hal::i2c::{ErrorKind, NoAcknowledgeSource};

use crate::mux::BusErrorClass;

/// A failed LPI2C transfer: the raw MSR bits at the moment it failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Lpi2cError(pub u32);

/// What an [`Lpi2cError`] says went wrong, most telling first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lpi2cFault {
    /// MSR.NDF: an address or data byte was not acknowledged.
    Nack,
    /// MSR.ALF: another driver of the bus won (or a line was not where the
    /// controller put it).
    ArbitrationLost,
    /// MSR.PLTF: SCL or SDA stayed low past the pin-low timeout: a stuck bus.
    PinLowTimeout,
    /// MSR.FEF: data was queued without a START.
    FifoError,
    /// MSR.BBF alone: the bus was busy before the transfer could start.
    BusBusy,
    /// None of the above bits.
    Other,
}

impl Lpi2cError {
    /// MSR.NDF, NACK detected (bit 10).
    pub const NACK_DETECTED: u32 = 1 << 10;
    /// MSR.ALF, arbitration lost (bit 11).
    pub const ARBITRATION_LOST: u32 = 1 << 11;
    /// MSR.FEF, FIFO error (bit 12).
    pub const FIFO_ERROR: u32 = 1 << 12;
    /// MSR.PLTF, pin-low timeout (bit 13).
    pub const PIN_LOW_TIMEOUT: u32 = 1 << 13;
    /// MSR.MBF, the controller is busy (bit 24).
    pub const CONTROLLER_BUSY: u32 = 1 << 24;
    /// MSR.BBF, the bus is busy (bit 25).
    pub const BUS_BUSY: u32 = 1 << 25;

    const fn has(self, bit: u32) -> bool {
        self.0 & bit != 0
    }

    /// The first of NACK, arbitration lost, pin-low timeout, FIFO error,
    /// bus busy that is set.
    pub const fn fault(self) -> Lpi2cFault {
        if self.has(Self::NACK_DETECTED) {
            Lpi2cFault::Nack
        } else if self.has(Self::ARBITRATION_LOST) {
            Lpi2cFault::ArbitrationLost
        } else if self.has(Self::PIN_LOW_TIMEOUT) {
            Lpi2cFault::PinLowTimeout
        } else if self.has(Self::FIFO_ERROR) {
            Lpi2cFault::FifoError
        } else if self.has(Self::BUS_BUSY) {
            Lpi2cFault::BusBusy
        } else {
            Lpi2cFault::Other
        }
    }

    /// A line was held low past the timeout, whatever else is set with it:
    /// only a stuck bus does that, and a NACK flag next to it may be stale
    /// (the HAL refuses a busy bus before it clears the flags).
    pub const fn is_pin_low_timeout(self) -> bool {
        self.has(Self::PIN_LOW_TIMEOUT)
    }
}

impl embedded_hal::i2c::Error for Lpi2cError {
    /// A NACK is `NoAcknowledge(Unknown)`: the controller does not say
    /// whether it was the address or a data byte.
    fn kind(&self) -> ErrorKind {
        match self.fault() {
            Lpi2cFault::Nack => ErrorKind::NoAcknowledge(NoAcknowledgeSource::Unknown),
            Lpi2cFault::ArbitrationLost => ErrorKind::ArbitrationLoss,
            Lpi2cFault::PinLowTimeout | Lpi2cFault::BusBusy => ErrorKind::Bus,
            Lpi2cFault::FifoError | Lpi2cFault::Other => ErrorKind::Other,
        }
    }
}

impl BusErrorClass for Lpi2cError {
    fn is_stuck(&self) -> bool {
        self.is_pin_low_timeout()
    }
}

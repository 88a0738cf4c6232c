//! The status word of a frame: what each bit means and is called.
//!
//! A frame's `status` carries the estimator's [`Status`] in bits 0–15 and
//! the device's [`Fault`]s in bits 16–31, so one number says everything
//! that makes an estimate untrustworthy; any bit set raises the alarm. The
//! names are those of the estimates file's `status` column.

use bitflags::bitflags;
use estimator_core::Status;

bitflags! {
    /// What is wrong with the rig itself.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
    pub struct Fault: u32 {
        /// A sensor did not answer (absent at start-up, or a NACK since).
        const SENSOR_MISSING = 1 << 16;
        /// A sensor answered with an error status (not powered, memory, saturation).
        const SENSOR_ERROR = 1 << 17;
        /// A sensor stayed busy past its conversion timeout.
        const SENSOR_TIMEOUT = 1 << 18;
        /// The I²C bus failed other than by a NACK (arbitration, stuck bus, mux).
        const BUS_ERROR = 1 << 19;
        /// A pump's position is older than allowed.
        const PUMP_STALE = 1 << 20;
        /// The pump controller refused a request or its reply was bad.
        const PUMP_ERROR = 1 << 21;
        /// No valid calibration is loaded.
        const NO_CALIBRATION = 1 << 22;
        /// The mux's selection read back is not the channel asked for: the
        /// sensor read would have been another actuator's.
        const MUX_MISMATCH = 1 << 23;
        /// A line of the bus is held low: nothing on it answers until a
        /// recovery frees it.
        const BUS_STUCK = 1 << 24;
        /// The pump controller restarted (its positions read from 0): the
        /// volumes are unknown until the pumps are referenced again.
        const PUMP_RESET = 1 << 25;
        /// The watchdog does not run at the loop's timeout: a hung loop
        /// would leave the alarm as it was.
        const NO_WATCHDOG = 1 << 26;
    }
}

/// Each device fault with its name in logs (the `status` column).
pub const FAULT_NAMES: [(Fault, &str); 11] = [
    (Fault::SENSOR_MISSING, "sensor_missing"),
    (Fault::SENSOR_ERROR, "sensor_error"),
    (Fault::SENSOR_TIMEOUT, "sensor_timeout"),
    (Fault::BUS_ERROR, "bus_error"),
    (Fault::PUMP_STALE, "pump_stale"),
    (Fault::PUMP_ERROR, "pump_error"),
    (Fault::NO_CALIBRATION, "no_calibration"),
    (Fault::MUX_MISMATCH, "mux_mismatch"),
    (Fault::BUS_STUCK, "bus_stuck"),
    (Fault::PUMP_RESET, "pump_reset"),
    (Fault::NO_WATCHDOG, "no_watchdog"),
];

/// The whole status word of a frame.
pub fn status_word(status: Status, faults: Fault) -> u32 {
    u32::from(status.bits()) | faults.bits()
}

/// The names of the bits set in a frame's status word, estimator flags
/// first; unknown bits (a newer firmware) are named `bitN`.
pub fn status_names(word: u32) -> impl Iterator<Item = StatusName> {
    (0..32u8)
        .filter(move |b| word & (1 << b) != 0)
        .map(StatusName)
}

/// The name of one status bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StatusName(u8);

impl core::fmt::Display for StatusName {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let bit = 1u32 << self.0;
        let estimator = Status::NAMES.iter().map(|(s, n)| (u32::from(s.bits()), *n));
        let device = FAULT_NAMES.iter().map(|(s, n)| (s.bits(), *n));
        match estimator.chain(device).find(|(b, _)| *b == bit) {
            Some((_, name)) => f.write_str(name),
            None => write!(f, "bit{}", self.0),
        }
    }
}

/// The status word a `status` cell names (the inverse of [`status_names`]):
/// `ok` or nothing is 0, `bitN` is bit N; `None` if a name is unknown.
pub fn parse_status_names(text: &str) -> Option<u32> {
    let mut word = 0u32;
    for name in text.split(';').map(str::trim).filter(|n| !n.is_empty()) {
        if name == "ok" {
            continue;
        }
        let estimator = Status::NAMES.iter().map(|(s, n)| (u32::from(s.bits()), *n));
        let device = FAULT_NAMES.iter().map(|(s, n)| (s.bits(), *n));
        let bit = match estimator.chain(device).find(|(_, n)| *n == name) {
            Some((bit, _)) => bit,
            None => {
                let n: u32 = name.strip_prefix("bit")?.parse().ok()?;
                1u32.checked_shl(n)?
            }
        };
        word |= bit;
    }
    Some(word)
}

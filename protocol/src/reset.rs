//! Why the device last started, as the chip's reset controller says.

use serde::{Deserialize, Serialize};

/// The cause of the device's last reset, reported in [`DeviceState`](crate::DeviceState)
/// so that a watchdog reset (state lost, the alarm raised from boot) is
/// never mistaken for a power-on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ResetCause {
    /// Power applied (or the power-on reset pin).
    PowerOn,
    /// The watchdog: the device loop stopped completing cycles.
    Watchdog,
    /// The core locked up, or software asked for a reset (fault handlers).
    Software,
    /// The reset pin or the debugger.
    External,
    /// The temperature sensor's reset.
    Temperature,
    /// The chip gave no cause the firmware knows.
    Unknown,
}

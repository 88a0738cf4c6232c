//! Why the device last reset, as its chip's reset controller recorded it
//! (the i.MX RT1062's SRC_SRSR; the firmware's `reset_cause` module reads
//! the bits). Its postcard encoding is the variant's index: new causes go
//! at the end.

use serde::{Deserialize, Serialize};

/// The cause of the device's last reset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ResetCause {
    /// Power-up, or the POR_B pin (SRSR.IPP_RESET_B).
    PowerOn,
    /// The user reset input (SRSR.IPP_USER_RESET_B).
    Pin,
    /// The firmware's watchdog, RTWDOG (SRSR.WDOG3_RST_B): the device loop
    /// stopped completing cycles, or a panic or fault waited for it.
    Watchdog,
    /// WDOG1 or WDOG2 (SRSR.WDOG_RST_B), which the firmware never starts.
    OtherWatchdog,
    /// A core lockup or a software reset request (SRSR.LOCKUP_SYSRESETREQ:
    /// one bit for both): a panic or fault while no watchdog ran, a fault
    /// inside a fault handler, or a debugger.
    LockupOrSoftware,
    /// The security unit (SRSR.CSU_RESET_B).
    Security,
    /// A debugger through JTAG or SWD (SRSR.JTAG_RST_B or JTAG_SW_RST).
    Jtag,
    /// The temperature monitor: the chip overheated (SRSR.TEMPSENSE_RST_B).
    TempSense,
    /// No bit the decoder knows was set.
    Unknown,
}

impl ResetCause {
    /// True when the reset came from something going wrong (a hang, a
    /// crash, heat, a reset nobody recorded) rather than from power, a
    /// person or a tool.
    pub fn after_failure(self) -> bool {
        match self {
            Self::PowerOn | Self::Pin | Self::Jtag => false,
            Self::Watchdog
            | Self::OtherWatchdog
            | Self::LockupOrSoftware
            | Self::Security
            | Self::TempSense
            | Self::Unknown => true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::ResetCause::{self, *};

    const ALL: [ResetCause; 9] = [
        PowerOn,
        Pin,
        Watchdog,
        OtherWatchdog,
        LockupOrSoftware,
        Security,
        Jtag,
        TempSense,
        Unknown,
    ];

    #[test]
    fn each_cause_is_one_byte_its_index() {
        for (index, cause) in ALL.into_iter().enumerate() {
            let mut buf = [0u8; 4];
            let bytes = postcard::to_slice(&cause, &mut buf).unwrap();
            assert_eq!(bytes, [index as u8], "{cause:?}");
            assert_eq!(postcard::from_bytes::<ResetCause>(bytes).unwrap(), cause);
        }
    }

    #[test]
    fn an_index_past_the_last_cause_is_refused() {
        assert!(postcard::from_bytes::<ResetCause>(&[ALL.len() as u8]).is_err());
    }

    #[test]
    fn only_power_a_person_or_a_tool_is_not_a_failure() {
        let benign: [ResetCause; 3] = [PowerOn, Pin, Jtag];
        for cause in ALL {
            assert_eq!(cause.after_failure(), !benign.contains(&cause), "{cause:?}");
        }
    }
}

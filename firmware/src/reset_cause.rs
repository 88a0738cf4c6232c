//! The i.MX RT1062's reset status register (SRC_SRSR) decoded into a
//! [`ResetCause`]. The bit positions are imxrt-ral 0.6's
//! (`src/blocks/imxrt1051/src.rs`, `SRSR`, the block the RT1062 uses); the
//! board binary checks them against it at compile time.
//!
//! # Several bits
//!
//! SRSR is reset only by a power-on: every other reset adds its bit to
//! those already there until software writes them back (write 1 to clear).
//! The board clears them at every boot, so one bit, the last reset's, is the
//! rule. Several mean resets that came before any clear (a firmware that
//! never clears, a reset early in boot): [`decode_srsr`] then names the one
//! that most needs attention, in this order:
//!
//! 1. [`TempSense`](ResetCause::TempSense): the chip overheated.
//! 2. [`Watchdog`](ResetCause::Watchdog): the loop hung, or a crash waited for it.
//! 3. [`OtherWatchdog`](ResetCause::OtherWatchdog): a watchdog this firmware never starts.
//! 4. [`LockupOrSoftware`](ResetCause::LockupOrSoftware): a crash with no watchdog, or a lockup.
//! 5. [`Security`](ResetCause::Security).
//! 6. [`Jtag`](ResetCause::Jtag): a debugger.
//! 7. [`Pin`](ResetCause::Pin): a person.
//! 8. [`PowerOn`](ResetCause::PowerOn), last: every later reset inherits
//!    its bit until something clears it.
//!
//! No known bit is [`Unknown`](ResetCause::Unknown).

use protocol::ResetCause;

/// POR_B pin, the power-up sequence.
pub const IPP_RESET_B: u32 = 1 << 0;
/// Core lockup, or SYSRESETREQ in the core's AIRCR.
pub const LOCKUP_SYSRESETREQ: u32 = 1 << 1;
/// The central security unit.
pub const CSU_RESET_B: u32 = 1 << 2;
/// The user reset input, qualified as a cold reset.
pub const IPP_USER_RESET_B: u32 = 1 << 3;
/// WDOG1 or WDOG2 timed out.
pub const WDOG_RST_B: u32 = 1 << 4;
/// JTAG HIGH-Z reset.
pub const JTAG_RST_B: u32 = 1 << 5;
/// JTAG software reset.
pub const JTAG_SW_RST: u32 = 1 << 6;
/// WDOG3 (RTWDOG) timed out.
pub const WDOG3_RST_B: u32 = 1 << 7;
/// The temperature sensor's reset.
pub const TEMPSENSE_RST_B: u32 = 1 << 8;

/// Each cause's bits, in the order of the module documentation.
const BY_PRIORITY: [(u32, ResetCause); 8] = [
    (TEMPSENSE_RST_B, ResetCause::TempSense),
    (WDOG3_RST_B, ResetCause::Watchdog),
    (WDOG_RST_B, ResetCause::OtherWatchdog),
    (LOCKUP_SYSRESETREQ, ResetCause::LockupOrSoftware),
    (CSU_RESET_B, ResetCause::Security),
    (JTAG_RST_B | JTAG_SW_RST, ResetCause::Jtag),
    (IPP_USER_RESET_B, ResetCause::Pin),
    (IPP_RESET_B, ResetCause::PowerOn),
];

/// The cause SRSR's `bits` name; bits above the ninth are ignored.
pub fn decode_srsr(bits: u32) -> ResetCause {
    BY_PRIORITY
        .iter()
        .find(|&&(mask, _)| bits & mask != 0)
        .map_or(ResetCause::Unknown, |&(_, cause)| cause)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ResetCause::*;

    /// Every bit with the cause it names alone.
    const EACH: [(u32, ResetCause); 9] = [
        (IPP_RESET_B, PowerOn),
        (LOCKUP_SYSRESETREQ, LockupOrSoftware),
        (CSU_RESET_B, Security),
        (IPP_USER_RESET_B, Pin),
        (WDOG_RST_B, OtherWatchdog),
        (JTAG_RST_B, Jtag),
        (JTAG_SW_RST, Jtag),
        (WDOG3_RST_B, Watchdog),
        (TEMPSENSE_RST_B, TempSense),
    ];

    #[test]
    fn the_bits_are_srsrs_first_nine() {
        let all = EACH.iter().fold(0, |acc, &(bit, _)| {
            assert_eq!(bit.count_ones(), 1);
            assert_eq!(acc & bit, 0, "{bit:#x} twice");
            acc | bit
        });
        assert_eq!(all, 0x1FF);
    }

    #[test]
    fn each_bit_alone_names_its_cause() {
        for (bit, cause) in EACH {
            assert_eq!(decode_srsr(bit), cause, "{bit:#05x}");
        }
    }

    #[test]
    fn no_known_bit_is_unknown() {
        assert_eq!(decode_srsr(0), Unknown);
        assert_eq!(decode_srsr(!0x1FF), Unknown);
    }

    #[test]
    fn bits_above_the_ninth_do_not_change_the_cause() {
        for (bit, cause) in EACH {
            assert_eq!(decode_srsr(bit | 0xFFFF_FE00), cause, "{bit:#05x}");
        }
    }

    #[test]
    fn power_on_comes_after_every_other_cause() {
        // A reset after a power-up that nobody cleared.
        for (bit, cause) in EACH.into_iter().filter(|&(bit, _)| bit != IPP_RESET_B) {
            assert_eq!(decode_srsr(IPP_RESET_B | bit), cause, "{bit:#05x}");
        }
    }

    #[test]
    fn the_documented_order_holds_for_every_pair() {
        let order = [
            TempSense,
            Watchdog,
            OtherWatchdog,
            LockupOrSoftware,
            Security,
            Jtag,
            Pin,
            PowerOn,
        ];
        let rank = |cause| order.iter().position(|&c| c == cause).unwrap();
        for (a, cause_a) in EACH {
            for (b, cause_b) in EACH {
                let first = if rank(cause_a) <= rank(cause_b) {
                    cause_a
                } else {
                    cause_b
                };
                assert_eq!(decode_srsr(a | b), first, "{a:#05x} | {b:#05x}");
            }
        }
    }

    #[test]
    fn a_software_reset_after_an_uncleared_power_up_reads_as_software() {
        // What NXP's SDK example prints after a debugger's reset: 0x3.
        assert_eq!(decode_srsr(0x3), LockupOrSoftware);
    }

    #[test]
    fn with_every_bit_set_the_overheat_comes_first_then_the_watchdog() {
        assert_eq!(decode_srsr(0x1FF), TempSense);
        assert_eq!(decode_srsr(0x1FF & !TEMPSENSE_RST_B), Watchdog);
    }
}

//! The reset controller's status (SRC_SRSR): why the chip last reset, read
//! once at boot and cleared, so that the next boot sees only the next
//! reset's bits. Decoded by [`firmware::reset_cause`].

use firmware::reset_cause as bits;
use teensy4_bsp::ral::{self, src::SRC};

// The library's bit positions are imxrt-ral's (`src/blocks/imxrt1051/src.rs`,
// the SRC block of the RT1062).
const _: () = {
    use ral::src::SRSR;
    assert!(bits::IPP_RESET_B == SRSR::IPP_RESET_B::mask);
    assert!(bits::LOCKUP_SYSRESETREQ == SRSR::LOCKUP_SYSRESETREQ::mask);
    assert!(bits::CSU_RESET_B == SRSR::CSU_RESET_B::mask);
    assert!(bits::IPP_USER_RESET_B == SRSR::IPP_USER_RESET_B::mask);
    assert!(bits::WDOG_RST_B == SRSR::WDOG_RST_B::mask);
    assert!(bits::JTAG_RST_B == SRSR::JTAG_RST_B::mask);
    assert!(bits::JTAG_SW_RST == SRSR::JTAG_SW_RST::mask);
    assert!(bits::WDOG3_RST_B == SRSR::WDOG3_RST_B::mask);
    assert!(bits::TEMPSENSE_RST_B == SRSR::TEMPSENSE_RST_B::mask);
};

/// SRSR as boot found it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ResetStatus {
    /// The bits set at boot.
    pub bits: u32,
    /// Those still set after writing them back: a flag that clears only on
    /// a power-on would name every later reset too.
    pub stuck: u32,
}

/// Reads SRSR and clears what it held (write 1 to clear).
pub fn take(src: &mut SRC) -> ResetStatus {
    let bits = ral::read_reg!(ral::src, src, SRSR);
    ral::write_reg!(ral::src, src, SRSR, bits);
    let stuck = ral::read_reg!(ral::src, src, SRSR) & bits;
    ResetStatus { bits, stuck }
}

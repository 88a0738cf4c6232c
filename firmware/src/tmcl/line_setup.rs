//! What the board writes so that the LPUART itself drives the RS-485
//! transceiver's DE: the register values and their order, free of the
//! hardware so that the host tests them against a simulated register block
//! (`firmware/tests/tmcl/line_setup.rs`). The board glue
//! (`board/tmcl_port.rs`) implements [`LineRegisters`] with one register
//! write per call and checks at compile time that the bits below are
//! imxrt-ral's.
//!
//! Sources:
//! - MODIR bits: imxrt-ral 0.6.2, `src/blocks/imxrt1011/lpuart.rs`, `pub mod
//!   MODIR` (the block every i.MX RT1062 LPUART uses, `src/imxrt1062.rs`).
//!   TXRTSE: "RTS asserts one bit time before the start bit is transmitted
//!   [and] deasserts one bit time after all characters in the transmitter
//!   data buffer and shift register are completely sent, including the last
//!   stop bit."
//! - Pin 34 is the pad GPIO_SD_B0_03, whose ALT2 is LPUART8_RTS_B:
//!   teensy4-pins 0.4.0, `src/t40.rs` (`P34`, and the pin table).
//! - The pad's mux register: MUX_MODE in bits 3..0 and SION in bit 4,
//!   imxrt-iomuxc 0.3.2, `src/lib.rs` (`alternate`, `SION_BIT`); GPIO_SD_B0_03's
//!   is at 0x401F_81C8 (`src/imxrt1060/pads.rs`).
//! - The order: MODIR's transmitter bits are changed with CTRL.TE = 0, as
//!   NXP's own `LPUART_Init` (MCUXpresso SDK, `fsl_lpuart.c`) writes MODIR
//!   between clearing TE/RE and setting them again. The pad is muxed last,
//!   once the RTS output already idles at the inactive level, so DE never
//!   pulses while the setup runs.

/// MODIR.TXCTSE, bit 0: CTS gates the transmitter. Kept 0: nothing drives
/// CTS, which would stall every request.
pub const MODIR_TXCTSE: u32 = 1 << 0;
/// MODIR.TXRTSE, bit 1: the transmitter drives RTS around each transfer.
pub const MODIR_TXRTSE: u32 = 1 << 1;
/// MODIR.TXRTSPOL, bit 2: the transmitter's RTS is active high (DE is).
pub const MODIR_TXRTSPOL: u32 = 1 << 2;
/// MODIR.RXRTSE, bit 3: the receiver drives RTS as flow control. Kept 0:
/// it would hold DE high whenever the receiver has room, jamming the
/// module's reply.
pub const MODIR_RXRTSE: u32 = 1 << 3;

/// The MODIR bits the setup owns: the RTS/CTS controls above.
pub const MODIR_OWNED: u32 = MODIR_TXCTSE | MODIR_TXRTSE | MODIR_TXRTSPOL | MODIR_RXRTSE;
/// Their values for a transceiver driven by RTS.
pub const MODIR_DRIVE_ENABLE: u32 = MODIR_TXRTSE | MODIR_TXRTSPOL;

/// GPIO_SD_B0_03's mux mode for LPUART8_RTS_B (ALT2).
pub const DE_PAD_ALT: u32 = 2;
/// SION for the DE pad: off, the pad is an output only.
pub const DE_PAD_SION: bool = false;

/// How the transceiver's direction is switched.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// DE and /RE tied together on pin 34, driven by LPUART8's RTS.
    DriveEnable,
    /// The transceiver switches by itself (feature `rs485-auto-direction`):
    /// no register is touched, pin 34 stays the input it is after reset.
    Auto,
}

/// The writes [`set_up_direction`] makes, each one register access.
pub trait LineRegisters {
    /// CTRL.TE, the transmitter enable.
    fn set_transmitter_enable(&mut self, on: bool);
    /// MODIR becomes `(MODIR & !clear) | set`.
    fn modify_modir(&mut self, clear: u32, set: u32);
    /// The DE pad's MUX_MODE.
    fn set_de_pad_alt(&mut self, alt: u32);
    /// The DE pad's SION bit.
    fn set_de_pad_sion(&mut self, on: bool);
}

/// Makes the LPUART's transmitter drive DE, or, for
/// [`Direction::Auto`], nothing. Call after the UART is set up (baud,
/// enables, interrupts) and before anything is sent: the transmitter goes
/// off for the MODIR change and on again after it.
pub fn set_up_direction(regs: &mut impl LineRegisters, direction: Direction) {
    if direction == Direction::Auto {
        return;
    }
    regs.set_transmitter_enable(false);
    regs.modify_modir(MODIR_OWNED, MODIR_DRIVE_ENABLE);
    regs.set_transmitter_enable(true);
    regs.set_de_pad_alt(DE_PAD_ALT);
    regs.set_de_pad_sion(DE_PAD_SION);
}

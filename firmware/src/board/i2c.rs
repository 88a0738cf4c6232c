//! LPI2C1 at 400 kHz on pins 19 (SCL) and 18 (SDA), to the TCA9548A.
//!
//! The HAL's transfer loops end only on the controller's error flags, so a
//! line held low (a sensor stuck mid-byte after a brown-out, a short) would
//! hang them. With the pin-low timeout set, SCL or SDA low for longer than
//! [`PIN_LOW_TIMEOUT_US`] raises MSR.PLTF, and the transfer returns that
//! as an error (a `BUS_ERROR` fault in the device) instead of waiting
//! forever. The bus-idle timeout (MCFGR2.BUSIDLE), which lets the
//! controller start again after a STOP it never saw, is already set by the
//! HAL from the timing. A NACK (missing sensor or mux) ends the transfer
//! that met it, as an error.
//!
//! What this does not do: clock a stuck slave free (nine SCL pulses); the
//! bus then stays an error, every cycle, and the alarm stays raised.

use teensy4_bsp::{
    board::{self, Lpi2c, Lpi2cBaud, Lpi2cClockSpeed},
    pins::common::{P18, P19},
    ral,
};

/// Longest time either line may stay low before a transfer fails: far
/// above any low phase at 400 kHz (a byte holds SDA low for 22.5 µs at
/// most), so only a stuck line, or a device stretching the clock for a
/// millisecond, trips it.
pub const PIN_LOW_TIMEOUT_US: u32 = 1_000;

const SPEED: Lpi2cClockSpeed = Lpi2cClockSpeed::KHz400;
/// The timing `board::lpi2c` programs for [`SPEED`].
const TIMING: Lpi2cBaud = board::lpi2c_baud(SPEED);

/// MCFGR3.PINLOW counts 256 prescaled functional-clock cycles.
const PINLOW: u32 = {
    let cycles_per_us = board::LPI2C_FREQUENCY / 1_000_000 / TIMING.prescaler().divider() as u32;
    (PIN_LOW_TIMEOUT_US * cycles_per_us).div_ceil(256)
};
const _: () = assert!(PINLOW > 0 && PINLOW <= 0xFFF, "PINLOW is a 12-bit field");

/// The bus, with the pin-low timeout on both lines.
pub fn open(lpi2c1: ral::lpi2c::LPI2C1, scl: P19, sda: P18) -> Lpi2c {
    let mut bus = board::lpi2c(lpi2c1, scl, sda, SPEED);
    // SAFETY: a second handle to LPI2C1's registers, used only here, while
    // `disabled` holds the driver mutably (nothing else can touch the
    // peripheral) and the controller is off, as MCFGR1 and MCFGR3 require.
    // It changes two fields the HAL never writes after its reset, and is
    // dropped before the driver is used. No interrupt uses LPI2C1.
    let regs = unsafe { ral::lpi2c::LPI2C1::instance() };
    bus.disabled(|_| {
        ral::modify_reg!(ral::lpi2c, regs, MCFGR1, TIMECFG: TIMECFG_1);
        ral::write_reg!(ral::lpi2c, regs, MCFGR3, PINLOW: PINLOW);
    });
    bus
}

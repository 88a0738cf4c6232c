//! The alarm output: pin 2, driven to [`ACTIVE_HIGH`]'s level while the
//! alarm is raised, and the on-board LED (pin 13), lit while it is raised.
//!
//! Raised from the moment the pins are configured until a cycle proves the
//! tip safe, and by the panic handler, which then lets the watchdog reset
//! the board. Between a reset and the pins' configuration (a few ms at
//! boot) pin 2 is an input: give the line a resistor to the active level on
//! the receiving side. For an interlock that must also trip when the board
//! is unpowered, use active low with a pull-down there: a dead board then
//! reads as raised.

use firmware::alarm::AlarmOutput;
use teensy4_bsp::{
    board,
    hal::{
        gpio::{Output, Port},
        iomuxc::gpio::{self, Pin},
    },
    pins::common::{P2, P13},
    ral,
};

/// The alarm pin (GPIO4_IO04).
pub type AlarmPin = P2;
/// The on-board LED (GPIO2_IO03).
pub type LedPin = P13;
/// The alarm pin's level when raised: `true` high, `false` low.
pub const ACTIVE_HIGH: bool = true;

/// The alarm pin and the LED, raised at once.
pub fn output(
    gpio4: &mut Port,
    pin: AlarmPin,
    gpio2: &mut Port,
    led: LedPin,
) -> AlarmOutput<Output, Output> {
    let pin = gpio4.output(pin).expect("the alarm pin is a GPIO4 pin");
    AlarmOutput::new(pin, board::led(gpio2, led), ACTIVE_HIGH)
}

/// Raises the alarm from anywhere, whoever owns the pins: configures both
/// pads as GPIO outputs and drives them, register by register. For the
/// panic and fault handlers, which then reset the chip.
pub fn raise_from_panic() {
    const ALARM: u32 = 1 << <AlarmPin as Pin<4>>::OFFSET;
    const LED: u32 = 1 << <LedPin as Pin<2>>::OFFSET;
    // SAFETY: called only on the way to a reset (main's `fail`, from the
    // panic and fault handlers), with interrupts off, after which nothing
    // that was running resumes: these aliases of the pads and GPIO ports
    // cannot race with their owners. Each write sets only these two pins.
    let (mut alarm_pad, mut led_pad, gpio4, gpio2) = unsafe {
        (
            AlarmPin::new(),
            LedPin::new(),
            ral::gpio::GPIO4::instance(),
            ral::gpio::GPIO2::instance(),
        )
    };
    if ACTIVE_HIGH {
        ral::write_reg!(ral::gpio, gpio4, DR_SET, ALARM);
    } else {
        ral::write_reg!(ral::gpio, gpio4, DR_CLEAR, ALARM);
    }
    ral::write_reg!(ral::gpio, gpio2, DR_SET, LED);
    ral::modify_reg!(ral::gpio, gpio4, GDIR, |dir| dir | ALARM);
    ral::modify_reg!(ral::gpio, gpio2, GDIR, |dir| dir | LED);
    gpio::prepare(&mut alarm_pad);
    gpio::prepare(&mut led_pad);
}

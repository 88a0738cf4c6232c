//! The alarm output: pin 2, low while the alarm is raised and high while
//! it is clear ([`ACTIVE_HIGH`] is `false`), and the on-board LED (pin 13),
//! lit while it is raised.
//!
//! Active low so that every state of the Teensy but a running firmware
//! that found the tip safe reads as raised: unpowered, in reset or still
//! booting, pin 2 drives nothing (a reset makes it an input again), and a
//! pull-down on the receiving side (10 kΩ, to outweigh whatever pull or
//! keeper the pad has at reset: measure it at bring-up) reads it low. The firmware drives it low from the
//! moment it is an output ([`super::gpio::output_at`]: imxrt-hal's
//! `Port::output` alone would drive its data register's reset value), and
//! high only once a cycle proves the tip safe. The panic and fault handlers
//! drive it low again before the chip resets.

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

use super::gpio::output_at;

/// The alarm pin (GPIO4_IO04).
pub type AlarmPin = P2;
/// The on-board LED (GPIO2_IO03).
pub type LedPin = P13;
/// The alarm pin's level when raised: `true` high, `false` low.
pub const ACTIVE_HIGH: bool = false;

/// The alarm pin and the LED, raised at once: the pin drives the raised
/// level from its first instant as an output.
pub fn output(
    gpio4: &mut Port,
    pin: AlarmPin,
    gpio2: &mut Port,
    led: LedPin,
) -> AlarmOutput<Output, Output> {
    let pin = output_at(gpio4, pin, ACTIVE_HIGH);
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

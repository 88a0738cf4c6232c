//! The alarm output: the pin and the LED that show the latch's verdict
//! ([`estimator_core::AlarmLatch`], the same rule offline).

use embedded_hal::digital::{OutputPin, PinState};

/// The alarm pin and the on-board LED.
pub struct AlarmOutput<A, L> {
    pin: A,
    led: L,
    active_high: bool,
    /// Pin writes that failed (a GPIO on this board cannot fail; counted anyway).
    failures: u32,
}

impl<A: OutputPin, L: OutputPin> AlarmOutput<A, L> {
    /// Takes the pins and raises the alarm at once: until the first good
    /// estimate, nothing is known. `active_high`: the alarm pin's level
    /// when raised; the LED is lit when raised.
    pub fn new(pin: A, led: L, active_high: bool) -> Self {
        let mut out = Self {
            pin,
            led,
            active_high,
            failures: 0,
        };
        out.set(true);
        out
    }

    /// Drives both outputs.
    pub fn set(&mut self, raised: bool) {
        let level = PinState::from(raised == self.active_high);
        let ok =
            self.pin.set_state(level).is_ok() & self.led.set_state(PinState::from(raised)).is_ok();
        if !ok {
            self.failures = self.failures.saturating_add(1);
        }
    }

    /// Pin writes that failed.
    pub fn failures(&self) -> u32 {
        self.failures
    }
}

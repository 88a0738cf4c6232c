//! The alarm output: raised within the cycle that finds an unsafe tip or
//! any fault, cleared only once the tip is back inside the target by a
//! margin for a while, so that noise at the boundary does not make it chatter.

use embedded_hal::digital::{OutputPin, PinState};

/// When the alarm may fall (its pin level is the board's: [`AlarmOutput`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlarmConfig {
    /// The tip must be this far inside the admissible radius to clear (mm).
    pub clear_margin_mm: f32,
    /// …for this many consecutive cycles (about 5 ms each).
    pub clear_cycles: u16,
}

impl AlarmConfig {
    /// 0.05 mm margin, 20 cycles (≈ 0.1 s).
    pub const DEFAULT: Self = Self {
        clear_margin_mm: 0.05,
        clear_cycles: 20,
    };
}

/// The alarm's state across cycles. It starts raised: nothing is known yet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AlarmLatch {
    raised: bool,
    safe_cycles: u16,
}

impl Default for AlarmLatch {
    fn default() -> Self {
        Self {
            raised: true,
            safe_cycles: 0,
        }
    }
}

impl AlarmLatch {
    /// Takes one cycle's verdict: `alarm` (unsafe tip or anything flagged)
    /// and the tip deflection; returns whether the alarm is raised.
    pub fn update(
        &mut self,
        alarm: bool,
        tip_mm: f32,
        admissible_radius_mm: f32,
        config: &AlarmConfig,
    ) -> bool {
        if alarm {
            self.raised = true;
            self.safe_cycles = 0;
        } else if self.raised {
            // NaN is not clear.
            if tip_mm <= admissible_radius_mm - config.clear_margin_mm {
                self.safe_cycles = self.safe_cycles.saturating_add(1);
            } else {
                self.safe_cycles = 0;
            }
            if self.safe_cycles >= config.clear_cycles {
                self.raised = false;
            }
        }
        self.raised
    }

    /// Whether the alarm is raised.
    pub fn is_raised(&self) -> bool {
        self.raised
    }
}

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

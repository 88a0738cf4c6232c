//! Which volumes have moved lately: while a volume moves, and for a while
//! after, a membrane's `P_int` reads off its curve by up to its hysteresis
//! (inflating above, deflating below, then creeping back), which the step
//! then counts in the pressure's variance ([`crate::Estimator::step`]'s
//! `moving`). Kept the same way on the device and offline: a monitor over
//! the last [`MOVED_READINGS`] readings, so a replay cut into chunks gives
//! the same rows after [`crate::plausibility::HISTORY`] readings of lead-in.

use crate::{MAX_ACTUATORS, Reading, Real};

/// Readings after a volume last changed during which it counts as moving:
/// about half a second on the device (5.3 ms a cycle), a second in a
/// 100 Hz recording; longer than the time a membrane takes to settle once
/// its pump stops.
pub const MOVED_READINGS: u16 = 100;

/// Per actuator, the last volume and how many readings it has held since
/// it changed (at most [`MOVED_READINGS`]). Nothing known yet counts as
/// moving.
#[derive(Debug, Clone, Copy)]
pub struct Motion<T: Real> {
    last_ul: [T; MAX_ACTUATORS],
    still: [u16; MAX_ACTUATORS],
}

impl<T: Real> Default for Motion<T> {
    fn default() -> Self {
        Self {
            last_ul: [T::nan(); MAX_ACTUATORS],
            still: [0; MAX_ACTUATORS],
        }
    }
}

impl<T: Real> Motion<T> {
    /// The last reading's volumes (NaN before any).
    pub fn last_ul(&self) -> &[T; MAX_ACTUATORS] {
        &self.last_ul
    }

    /// Takes the next reading; returns bit `i` set where actuator `i + 1`'s
    /// volume changed (to the bit: a volume going missing is a change)
    /// within the last [`MOVED_READINGS`] readings.
    pub fn update(&mut self, reading: &Reading<T>) -> u8 {
        let mut moving = 0u8;
        let slots = self.last_ul.iter_mut().zip(self.still.iter_mut());
        for (i, ((last, still), &v)) in slots.zip(&reading.volumes_ul).enumerate() {
            // To the bit, so that a slot without an actuator (NaN) stands.
            *still = if v.to_f64().to_bits() == last.to_f64().to_bits() {
                (*still + 1).min(MOVED_READINGS)
            } else {
                0
            };
            *last = v;
            if *still < MOVED_READINGS {
                moving |= 1 << i;
            }
        }
        moving
    }
}

//! The alarm rule and its latch: raised within the cycle whose tip bound
//! crosses the admissible radius ([`crate::Estimate::alarm`]) or that has
//! anything untrusted, and falling only once [`CLEAR_CYCLES`] cycles in a
//! row have been neither and had the tip inside the target by the clear
//! margin, so that noise at the boundary does not make it chatter. The
//! count needs the bound inside the radius, so the tip is then at least
//! `z σ` inside too; holding the bound itself the margin inside as well
//! would keep the alarm up longer at every exit (measured: a third more
//! false alarms on noisy robots) and catch no unsafe row, since an unsafe
//! tip is found on the way in. The device drives its pin with this, and
//! `estimate` replays it row by row, so a recording replayed offline gives
//! the device's alarm frame for frame.

use crate::{Real, Settings};

/// Consecutive safe cycles before the alarm falls (about 0.1 s at the
/// sensors' 5 ms conversion).
pub const CLEAR_CYCLES: u16 = 20;

/// The alarm's state across cycles. On the device it starts raised
/// ([`Default`]): nothing is known yet.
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
    /// A latch with nothing against the tip yet: a verdict raises it at
    /// once, as ever; it only does not hold the boot's alarm, which an
    /// offline trial, known from its first row, does not have.
    pub const fn lowered() -> Self {
        Self {
            raised: false,
            safe_cycles: 0,
        }
    }

    /// Takes one cycle's verdict — `unsafe_or_untrusted`: the estimate's
    /// own alarm or any device fault — and its tip deflection; returns
    /// whether the alarm is raised.
    pub fn update<T: Real>(
        &mut self,
        unsafe_or_untrusted: bool,
        tip_mm: T,
        settings: &Settings<T>,
    ) -> bool {
        if unsafe_or_untrusted {
            self.raised = true;
            self.safe_cycles = 0;
        } else if self.raised {
            // NaN is not clear.
            if tip_mm <= settings.admissible_radius_mm - settings.clear_margin_mm {
                self.safe_cycles = self.safe_cycles.saturating_add(1);
            } else {
                self.safe_cycles = 0;
            }
            if self.safe_cycles >= CLEAR_CYCLES {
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

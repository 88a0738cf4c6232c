//! Contact as a state with a history (docs/interfaces.md "The estimator"):
//! eq. 10's rule with a band below its threshold, a Schmitt trigger. A
//! force above the threshold is contact, as the rule has it; one below
//! the band, [`BAND_Z`] of its white-noise deviation (the pressure
//! sensor's noise through `a`) under the threshold, is not. Within the
//! band an actuator stays in contact if its force was above the threshold
//! within the last [`HOLD_READINGS`] readings, and is out otherwise.
//!
//! The band lies below the threshold, not about it: the threshold (the
//! noise floor by default) is already what keeps a free membrane's noise
//! out of contact, and contact's truth is any force above zero, so a
//! contact is taken as soon as the rule sees it; one that dips under the
//! threshold by no more than the noise is the same contact, and neither
//! its force nor the filter ([`crate::filter`] starts again on a change of
//! the contact set) flips with it.
//!
//! The state is a function of the last [`HOLD_READINGS`] + 1 readings: a
//! replay cut into chunks gives the rows of the whole after
//! [`crate::history::LEAD_IN`] readings of lead-in. With the filter off
//! (`Settings::filter`) the rule alone decides, row by row; the state is
//! kept all the same.

use serde::{Deserialize, Serialize};

use crate::{MAX_ACTUATORS, plausibility};

/// The band's depth below the threshold, in white-noise deviations of the
/// force: the step's [`crate::estimate::HOLD_Z`], one-sided 95 %, so a
/// force in contact dips below the band through noise alone in 5 % of
/// its readings at most.
pub const BAND_Z: f64 = crate::estimate::HOLD_Z;

/// Readings after the last one above the threshold for which contact is
/// held within the band: about
/// 0.18 s on the device (5.3 ms a cycle), 0.32 s at 100 Hz; long beside
/// the few readings noise keeps a force within the band, short beside a
/// robot's motion at a few Hz. Within the lead-in's plausibility window.
pub const HOLD_READINGS: u8 = 32;
const _: () = assert!((HOLD_READINGS as usize) < plausibility::HISTORY);

/// Per actuator, the readings since its force was last above the
/// threshold (saturating; `u8::MAX` once it was clearly below: nothing to
/// hold).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ContactState {
    since: [u8; MAX_ACTUATORS],
}

impl Default for ContactState {
    fn default() -> Self {
        Self {
            since: [u8::MAX; MAX_ACTUATORS],
        }
    }
}

impl ContactState {
    /// An actuator's decision this reading, `since` its slot: in contact
    /// when the rule says so (`row`); out when its force is below the
    /// band (`below`); within the band, in contact while it was above the
    /// threshold within the last [`HOLD_READINGS`] readings and `hold`
    /// (the filter on). The state is kept either way.
    #[inline(always)]
    pub(crate) fn decide(since: &mut u8, row: bool, below: bool, hold: bool) -> bool {
        if row {
            *since = 0;
            return true;
        }
        if below {
            *since = u8::MAX;
            return false;
        }
        *since = since.saturating_add(1);
        hold && *since <= HOLD_READINGS
    }

    /// An actuator whose reading could not be judged (a sensor fault, no
    /// error model): nothing of it is held across.
    #[inline(always)]
    pub(crate) fn forget(since: &mut u8) {
        *since = u8::MAX;
    }

    /// Each actuator's slot, for the step.
    #[inline]
    pub(crate) fn slots(&mut self) -> &mut [u8; MAX_ACTUATORS] {
        &mut self.since
    }
}

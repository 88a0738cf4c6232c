//! What a row's estimate depends on of the rows before it, kept the same
//! way on the device, in `estimate` and on the M7: the volumes' motion,
//! the plausibility monitor, the learnt preloads and the contact history. Each is a function of
//! a bounded window of past readings, so a replay cut into chunks gives
//! the rows of the whole after [`LEAD_IN`] readings of lead-in, each taken
//! with [`History::step`] as the device takes it.

use crate::{
    Estimate, Estimator, Reading, Real, Settings,
    contact::ContactState,
    motion::Motion,
    plausibility,
    plausibility::Plausibility,
    preload::{PRELOAD_ROWS, Preload},
};

/// Readings of lead-in a chunk needs: the preloads' window and, before
/// its first reading, the readings that reading's motion and plausibility
/// depend on ([`plausibility::HISTORY`]).
pub const LEAD_IN: usize = PRELOAD_ROWS as usize + plausibility::HISTORY;

/// The memory of the step across readings.
#[derive(Debug, Clone, Default)]
pub struct History<T: Real> {
    motion: Motion<T>,
    plausibility: Plausibility<T>,
    preload: Preload<T>,
    contact: ContactState,
}

impl<T: Real> History<T> {
    /// The next reading's estimate, with its plausibility flags, as the
    /// device makes it.
    pub fn step(
        &mut self,
        estimator: &Estimator<T>,
        settings: &Settings<T>,
        reading: &Reading<T>,
    ) -> Estimate<T> {
        let moving = self.motion.update(reading);
        let mut e = estimator.step(
            settings,
            reading,
            moving,
            &mut self.preload,
            &mut self.contact,
        );
        e.flag(self.plausibility.check(estimator, reading));
        e
    }

    /// The preloads learnt so far (the M7's vectors take them as input).
    pub fn preload(&self) -> &Preload<T> {
        &self.preload
    }

    /// The contact history so far (the M7's vectors take it as input).
    pub fn contact(&self) -> &ContactState {
        &self.contact
    }
}

//! What a row's estimate depends on of the rows before it, kept the same
//! way on the device, in `estimate` and on the M7: the volumes' motion,
//! the plausibility monitor, the learnt preloads and the contact history.
//! Each is a function of a bounded window of past readings, so a replay
//! cut into chunks gives the rows of the whole after [`LEAD_IN`] readings
//! of lead-in, taken with [`History::lead_in`] (or each with
//! [`History::step`], as the device takes it).

use crate::{
    Estimate, Estimator, Reading, Real, Settings, Status,
    contact::{ContactState, HOLD_READINGS},
    motion::Motion,
    plausibility,
    plausibility::Plausibility,
    preload::{PRELOAD_ROWS, PRELOAD_SAMPLES, Preload},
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
        let (moving, flags) = self.track(estimator, reading);
        let mut e = estimator.step(
            settings,
            reading,
            moving,
            &mut self.preload,
            &mut self.contact,
        );
        e.flag(flags);
        e
    }

    /// Takes the next reading into every state but the preloads' window:
    /// its volumes' motion and its plausibility flags.
    fn track(&mut self, estimator: &Estimator<T>, reading: &Reading<T>) -> (u8, Status) {
        let moving = self.motion.update(reading);
        (moving, self.plausibility.check(estimator, reading))
    }

    /// Takes a chunk's lead-in, `readings` in order, leaving the history
    /// as [`History::step`] on each would, with the step itself run only
    /// where the window keeps what it learns: the newest [`PRELOAD_SAMPLES`]
    /// readings learnt from since a volume last moved (which empties the
    /// window) and within [`PRELOAD_ROWS`] of the chunk. Elsewhere the
    /// window only ticks. Exact because the step learns only where every
    /// actuator holds, and then uses no preload: whether and what it learns
    /// is the reading's alone, which a step into an empty window shows,
    /// newest first. Where the volumes stand still with every actuator
    /// holding, the lead-in costs some [`PRELOAD_SAMPLES`] steps in place of
    /// [`LEAD_IN`] (offline `estimate` steps one per piece); at worst, one
    /// step per reading, as stepping each would. What the contact history
    /// decides next depends on the last [`HOLD_READINGS`] readings alone,
    /// and learning never on it (a contact held within the band never
    /// surely holds): those last readings are stepped for it.
    pub fn lead_in(
        &mut self,
        estimator: &Estimator<T>,
        settings: &Settings<T>,
        readings: &[Reading<T>],
    ) {
        let mut motion = self.motion;
        let mut still_from = 0;
        for (k, reading) in readings.iter().enumerate() {
            if motion.update(reading) != 0 {
                still_from = k + 1;
            }
        }
        let kept_from = still_from.max(readings.len().saturating_sub(PRELOAD_ROWS as usize));
        // The readings learnt from that the window keeps, newest first.
        let mut learnt = [0; PRELOAD_SAMPLES];
        let mut found = 0;
        for (k, reading) in readings.iter().enumerate().skip(kept_from).rev() {
            let Some(slot) = learnt.get_mut(found) else {
                break;
            };
            let mut empty = Preload::default();
            estimator.step(
                settings,
                reading,
                0,
                &mut empty,
                &mut ContactState::default(),
            );
            if empty.learnt().is_some() {
                *slot = k;
                found += 1;
            }
        }
        let contact_from = readings.len().saturating_sub(HOLD_READINGS as usize);
        let mut learnt = learnt.iter().take(found).rev().peekable();
        for (k, reading) in readings.iter().enumerate() {
            let (moving, _) = self.track(estimator, reading);
            if learnt.next_if_eq(&&k).is_some() {
                estimator.step(
                    settings,
                    reading,
                    moving,
                    &mut self.preload,
                    &mut self.contact,
                );
            } else {
                self.preload.tick(moving);
                if k >= contact_from {
                    let mut scratch = Preload::default();
                    estimator.step(settings, reading, moving, &mut scratch, &mut self.contact);
                }
            }
        }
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

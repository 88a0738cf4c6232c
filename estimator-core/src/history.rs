//! What a row's estimate depends on of the rows before it, kept the same
//! way on the device, in `estimate` and on the M7: the volumes' motion,
//! the plausibility monitor, the learnt preloads, the contact history and
//! the membranes' branches. All but the branches are functions of a
//! bounded window of past readings, so a replay cut into chunks gives the
//! rows of the whole after [`LEAD_IN`] readings of lead-in, taken with
//! [`History::lead_in`] (or each with [`History::step`], as the device
//! takes it). A branch is known exactly once its interval is one point
//! ([`crate::hysteresis`]); a lingering play the lead-in did not settle
//! needs the history the chunk before ended with ([`History::lead_in`]
//! says where).

use crate::{
    Estimate, Estimator, Reading, Real, Settings, Status,
    contact::{ContactState, HOLD_READINGS},
    hysteresis::Branch,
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
    branch: Branch<T>,
}

impl<T: Real> History<T> {
    /// The next reading's estimate, `elapsed_us` after the reading before
    /// (0: unknown), with its plausibility flags, as the device makes it.
    pub fn step(
        &mut self,
        estimator: &Estimator<T>,
        settings: &Settings<T>,
        reading: &Reading<T>,
        elapsed_us: u32,
    ) -> Estimate<T> {
        let (moving, flags) = self.track(estimator, reading, elapsed_us);
        let mut e = estimator.step(
            settings,
            reading,
            moving,
            &self.branch,
            &mut self.preload,
            &mut self.contact,
        );
        e.flag(flags);
        e
    }

    /// Takes the next reading into every state but the preloads' window
    /// and the contact's: its branches, its volumes' motion and its
    /// plausibility flags.
    fn track(
        &mut self,
        estimator: &Estimator<T>,
        reading: &Reading<T>,
        elapsed_us: u32,
    ) -> (u8, Status) {
        let calibration = estimator.calibration();
        let last_ul = self.motion.last_ul();
        self.branch
            .update(calibration, last_ul, &reading.volumes_ul, elapsed_us);
        let moving = self.motion.update(reading);
        (moving, self.plausibility.check(estimator, reading))
    }

    /// Takes a chunk's lead-in, `readings` in order (`elapsed_us[k]` before
    /// reading `k`, 0 where missing), leaving the history as
    /// [`History::step`] on each would, with the step itself run only
    /// where the window keeps what it learns: the newest [`PRELOAD_SAMPLES`]
    /// readings learnt from since a volume last moved (which empties the
    /// window) and within [`PRELOAD_ROWS`] of the chunk. Elsewhere the
    /// window only ticks. Exact because the step learns only where every
    /// actuator holds, and then uses no preload: whether and what it learns
    /// is the reading's and its branch's alone, which a step into an empty
    /// window shows, newest first (the volumes stand still there, so the
    /// branches only relax: where they do not change, one branch serves
    /// every reading; where they relax, the readings are stepped in order).
    /// Where the volumes stand still with every actuator holding, the
    /// lead-in costs some [`PRELOAD_SAMPLES`] steps in place of
    /// [`LEAD_IN`] (offline `estimate` steps one per piece); at worst, one
    /// step per reading, as stepping each would. What the contact history
    /// decides next depends on the last [`HOLD_READINGS`] readings alone,
    /// and learning never on it (a contact held within the band never
    /// surely holds): those last readings are stepped for it.
    ///
    /// Returns whether the history left is the one a pass over the whole
    /// recording has here: every branch known from the first reading
    /// stepped on (an interval that holds the true branch and is one point
    /// is it), or no reading at all. A lead-in that starts the recording
    /// is exact too; elsewhere, where it is not, the chunk must start from
    /// the history the chunk before ended with.
    pub fn lead_in(
        &mut self,
        estimator: &Estimator<T>,
        settings: &Settings<T>,
        readings: &[Reading<T>],
        elapsed_us: &[u32],
    ) -> bool {
        let elapsed = |k: usize| elapsed_us.get(k).copied().unwrap_or(0);
        let calibration = estimator.calibration();
        let n = readings.len();
        let window_from = n.saturating_sub(PRELOAD_ROWS as usize);
        let (mut motion, mut branch) = (self.motion, self.branch);
        // The branches at the readings where the kept rows may start.
        let (mut at_still, mut at_window) = (branch, branch);
        let mut still_from = 0;
        for (k, reading) in readings.iter().enumerate() {
            branch.update(
                calibration,
                motion.last_ul(),
                &reading.volumes_ul,
                elapsed(k),
            );
            if k == still_from {
                at_still = branch;
            }
            if k == window_from {
                at_window = branch;
            }
            if motion.update(reading) != 0 {
                still_from = k + 1;
            }
        }
        let kept_from = still_from.max(window_from);
        let at_kept = if kept_from == still_from {
            at_still
        } else {
            at_window
        };
        // The readings learnt from that the window keeps, newest first.
        let mut learnt = [0; PRELOAD_SAMPLES];
        let mut found = 0;
        let learns = |reading: &Reading<T>, branch: &Branch<T>| {
            let mut empty = Preload::default();
            let (contact, moving) = (&mut ContactState::default(), 0);
            estimator.step(settings, reading, moving, branch, &mut empty, contact);
            empty.learnt().is_some()
        };
        if at_kept == branch {
            for (k, reading) in readings.iter().enumerate().skip(kept_from).rev() {
                let Some(slot) = learnt.get_mut(found) else {
                    break;
                };
                if learns(reading, &branch) {
                    *slot = k;
                    found += 1;
                }
            }
        } else {
            // Relaxing: in order, the newest kept in a ring.
            let mut seen = 0;
            let mut relaxing = at_kept;
            let mut last = readings.get(kept_from).map(|r| r.volumes_ul);
            for (k, reading) in readings.iter().enumerate().skip(kept_from) {
                if k > kept_from
                    && let Some(last_ul) = &last
                {
                    relaxing.update(calibration, last_ul, &reading.volumes_ul, elapsed(k));
                }
                last = Some(reading.volumes_ul);
                if learns(reading, &relaxing) {
                    if let Some(slot) = learnt.get_mut(seen % PRELOAD_SAMPLES) {
                        *slot = k;
                    }
                    seen += 1;
                }
            }
            found = seen.min(PRELOAD_SAMPLES);
            // Newest first, as the scan above leaves them.
            let newest = seen % PRELOAD_SAMPLES;
            learnt.rotate_left(if seen > PRELOAD_SAMPLES { newest } else { 0 });
            if let Some(kept) = learnt.get_mut(..found) {
                kept.reverse();
            }
        }
        let contact_from = n.saturating_sub(HOLD_READINGS as usize);
        let exact_from = kept_from.min(contact_from);
        let mut exact = n == 0;
        let mut learnt = learnt.iter().take(found).rev().peekable();
        for (k, reading) in readings.iter().enumerate() {
            let (moving, _) = self.track(estimator, reading, elapsed(k));
            if k == exact_from {
                exact = self.branch.settled(estimator.len());
            }
            if learnt.next_if_eq(&&k).is_some() {
                estimator.step(
                    settings,
                    reading,
                    moving,
                    &self.branch,
                    &mut self.preload,
                    &mut self.contact,
                );
            } else {
                self.preload.tick(moving);
                if k >= contact_from {
                    let mut scratch = Preload::default();
                    let contact = &mut self.contact;
                    estimator.step(
                        settings,
                        reading,
                        moving,
                        &self.branch,
                        &mut scratch,
                        contact,
                    );
                }
            }
        }
        exact
    }

    /// The preloads learnt so far (the M7's vectors take them as input).
    pub fn preload(&self) -> &Preload<T> {
        &self.preload
    }

    /// The contact history so far (the M7's vectors take it as input).
    pub fn contact(&self) -> &ContactState {
        &self.contact
    }

    /// The branches as known so far (the M7's vectors take them as input).
    pub fn branch(&self) -> &Branch<T> {
        &self.branch
    }
}

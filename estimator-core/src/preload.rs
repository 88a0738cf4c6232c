//! Each actuator's preload, learnt from the rows where every actuator
//! surely holds the robot (paper eqs. 7–9), so that the step can solve
//! for the deflection exactly when one lets go ([`crate::Estimator::step`]).
//!
//! Deployed, the preloads balance (`H p = 0`) and an actuator in contact
//! has `fᵢ = pᵢ + kᵢ qᵢ`, `q = Hᵀ u`. On a row where all hold, `u = K⁻¹ H f`
//! and `p = f − diag(k) q`: the part of the forces that the deflection does
//! not explain (`H p = H f − K u = 0` by construction). Its first-order
//! error is `δp = P (δf − q ∘ δk)`, `Pⱼₘ = δⱼₘ − kⱼ hⱼᵀ gₘ`, `gₘ = K⁻¹ hₘ`
//! ([`sample`]). A row is learnt only where every force is beyond doubt a
//! spring's (see the step): one from a membrane off the wall would teach
//! a preload that is not there.
//!
//! The preload depends on the volumes, and the lumen relaxes with time, so
//! what is kept is a bounded window: the last [`PRELOAD_SAMPLES`] such rows
//! among the last [`PRELOAD_ROWS`] readings, emptied whenever a volume
//! moves ([`crate::motion`]). The state is therefore a function of the last
//! [`PRELOAD_ROWS`] + [`crate::motion::MOVED_READINGS`] + 1 readings, and a
//! replay cut into chunks gives the rows of the whole after
//! [`crate::history::LEAD_IN`] readings of lead-in.

use nalgebra::Vector4;
use serde::{Deserialize, Serialize};

use crate::{MAX_ACTUATORS, Real, bound::ActuatorError, ldlt::Ldlt4};

/// Rows averaged into the preload: 16 rows, under 0.1 s at the device's
/// 180 Hz and 0.16 s at 100 Hz, enough to halve and halve again a
/// reading's white noise while the lumen barely moves; a power of two (the
/// ring's index is masked).
pub const PRELOAD_SAMPLES: usize = 16;
/// Readings a learnt preload stays trusted without a new row to confirm
/// it: about 5.6 s on the device (5.3 ms a cycle), 10 s at 100 Hz. Long
/// enough to bridge an actuator that lets go for a breath or two of a
/// lumen's slow motion (its forces then never all clear their thresholds),
/// short beside the tens of seconds over which tissue relaxes and
/// membranes creep with the volumes standing still.
pub const PRELOAD_ROWS: u32 = 1000;

const MASK: usize = PRELOAD_SAMPLES - 1;
const _: () = assert!(PRELOAD_SAMPLES.is_power_of_two() && PRELOAD_SAMPLES <= 255);

/// One row's preloads (mN) and their variances (mN²), per actuator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Real")]
pub struct Sample<T: Real> {
    /// Preload per actuator (mN), first `n` entries.
    pub preload_mn: [T; MAX_ACTUATORS],
    /// Its variance (mN²).
    pub variance_mn2: [T; MAX_ACTUATORS],
}

impl<T: Real> Default for Sample<T> {
    fn default() -> Self {
        Self {
            preload_mn: [T::zero(); MAX_ACTUATORS],
            variance_mn2: [T::zero(); MAX_ACTUATORS],
        }
    }
}

/// The window of learnt rows: a ring of the newest [`PRELOAD_SAMPLES`],
/// each with the reading it was learnt at.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Real")]
pub struct Preload<T: Real> {
    samples: [Sample<T>; PRELOAD_SAMPLES],
    at: [u32; PRELOAD_SAMPLES],
    /// Slot of the next sample.
    head: u8,
    /// Samples in the window, newest first from `head − 1`.
    len: u8,
    /// Readings taken (wrapping: only differences count).
    now: u32,
}

impl<T: Real> Default for Preload<T> {
    fn default() -> Self {
        Self {
            samples: [Sample::default(); PRELOAD_SAMPLES],
            at: [0; PRELOAD_SAMPLES],
            head: 0,
            len: 0,
            now: 0,
        }
    }
}

impl<T: Real> Preload<T> {
    /// Takes the next reading: forgets everything if a volume moved
    /// (`moving` non-zero) and the samples older than [`PRELOAD_ROWS`].
    #[inline]
    pub fn tick(&mut self, moving: u8) {
        self.now = self.now.wrapping_add(1);
        if moving != 0 {
            self.len = 0;
        }
        while self.len > 0 {
            let oldest = (usize::from(self.head) + PRELOAD_SAMPLES - usize::from(self.len)) & MASK;
            let at = self.at.get(oldest).copied().unwrap_or(self.now);
            if self.now.wrapping_sub(at) <= PRELOAD_ROWS {
                break;
            }
            self.len -= 1;
        }
    }

    /// Adds this reading's sample (see [`sample`]).
    #[inline]
    pub fn learn(&mut self, sample: Sample<T>) {
        let slot = usize::from(self.head) & MASK;
        if let (Some(s), Some(at)) = (self.samples.get_mut(slot), self.at.get_mut(slot)) {
            *s = sample;
            *at = self.now;
        }
        self.head = ((slot + 1) & MASK) as u8;
        self.len = (self.len + 1).min(PRELOAD_SAMPLES as u8);
    }

    /// The learnt preloads, the mean of the window's samples, with the mean
    /// of their variances (not divided by their number: the offsets at
    /// rest, which dominate, do not average out); `None` with none learnt.
    /// Summed newest first, so that the bits depend on the window alone.
    pub fn learnt(&self) -> Option<Sample<T>> {
        if self.len == 0 {
            return None;
        }
        let mut sum = Sample::default();
        for back in 1..=usize::from(self.len) {
            let slot = (usize::from(self.head) + PRELOAD_SAMPLES - back) & MASK;
            let Some(s) = self.samples.get(slot) else {
                continue;
            };
            for (a, b) in sum.preload_mn.iter_mut().zip(&s.preload_mn) {
                *a += *b;
            }
            for (a, b) in sum.variance_mn2.iter_mut().zip(&s.variance_mn2) {
                *a += *b;
            }
        }
        let scale = T::one() / T::of(f64::from(self.len));
        sum.preload_mn.iter_mut().for_each(|x| *x *= scale);
        sum.variance_mn2.iter_mut().for_each(|x| *x *= scale);
        Some(sum)
    }

    /// The same window in another precision (the M7's reference).
    pub fn cast<U: Real>(&self) -> Preload<U> {
        let cast = |s: &Sample<T>| Sample {
            preload_mn: s.preload_mn.map(|x| U::of(x.to_f64())),
            variance_mn2: s.variance_mn2.map(|x| U::of(x.to_f64())),
        };
        Preload {
            samples: self.samples.each_ref().map(cast),
            at: self.at,
            head: self.head,
            len: self.len,
            now: self.now,
        }
    }
}

/// One row's preloads, where every actuator holds: `p = f − diag(k) Hᵀ u`
/// (mN; `k` N/mm, `u` from `K`'s factor `ldlt`), with the first-order
/// variance `Σₘ Pⱼₘ² sₘ`, `sₘ = σfₘ² + qₘ² σkₘ²` as [`crate::bound`] counts it.
pub fn sample<T: Real>(
    rows: &[Vector4<T>],
    ldlt: &Ldlt4<T>,
    u: &Vector4<T>,
    forces_mn: &[T],
    k: &[T],
    errors: &[ActuatorError<T>],
) -> Sample<T> {
    let (kilo, mega) = (T::of(1e3), T::of(1e6));
    let mut out = Sample::default();
    for (((p, h), &f), &kj) in out.preload_mn.iter_mut().zip(rows).zip(forces_mn).zip(k) {
        *p = f - kilo * kj * h.dot(u);
    }
    for (m, (hm, e)) in rows.iter().zip(errors).enumerate() {
        let q = hm.dot(u);
        let s = e.force_mn2 + mega * e.stiffness * q * q;
        let g = ldlt.solve(hm);
        for (j, ((var, hj), &kj)) in out.variance_mn2.iter_mut().zip(rows).zip(k).enumerate() {
            let own = if j == m { T::one() } else { T::zero() };
            let pjm = own - kj * hj.dot(&g);
            *var += pjm * pjm * s;
        }
    }
    out
}

//! Choosing an actuator's hysteresis model ([`crate::hysteresis`]) by
//! held-out sweeps: each candidate is fitted on one sweep (its own
//! `P_int` curve, with the segments chosen for the whole, and the branch's
//! amplitude by least squares on that curve's residuals) and scored on
//! the other, the branch run over the whole recording in time order. The
//! candidates, in the order they claim more at rest: none; a
//! rate-dependent branch ([`RATE_SHARES`]), 0 at rest; a play over the
//! volume's travel ([`PLAY_WIDTHS`]), which stays on its branch. The first
//! whose held-out mean square is within one standard error of the best is
//! chosen. A play's relaxation at rest is not in the sweeps
//! (they do not rest on a branch): the loading levels, each reached by
//! inflating or deflating to it and then held, set it from their samples
//! without load ([`relaxation`]), and their fit of `a` takes the branch's
//! offset out of their pressure.

use heapless::Vec;

use super::{InflationSample, LoadingSample, MAX_LEVELS, SplineFit};
use crate::hysteresis::Hysteresis;

/// A play's widths tried, as shares of the largest volume.
pub const PLAY_WIDTHS: [f64; 13] = [
    0.005, 0.0071, 0.01, 0.014, 0.02, 0.028, 0.04, 0.057, 0.08, 0.11, 0.16, 0.23, 0.32,
];
/// A rate-dependent branch's rates tried, as shares of the sweeps' median
/// speed.
pub const RATE_SHARES: [f64; 6] = [0.05, 0.1, 0.2, 0.4, 0.8, 1.6];

/// A model family.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// The mid-curve alone.
    None,
    /// A play over the volume's travel.
    Play,
    /// A rate-dependent branch.
    Rate,
}

impl Kind {
    /// Its name in `calibrate`'s summary.
    pub fn name(self) -> &'static str {
        match self {
            Kind::None => "none",
            Kind::Play => "play",
            Kind::Rate => "rate",
        }
    }
}

/// What the held-out sweeps showed, and the model chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Choice {
    /// Held-out RMS (kPa) of none, the best play and the best rate branch;
    /// NaN where not tried (one sweep: nothing is held out; no times: no
    /// rate).
    pub held_out_rms_kpa: [f64; 3],
    /// The family chosen.
    pub kind: Kind,
    /// The model fitted on every sweep (its relaxation still 0), `None`
    /// for [`Kind::None`].
    pub model: Option<Hysteresis<f64>>,
}

/// A candidate's unit-amplitude model.
fn unit(kind: Kind, parameter: f64) -> Hysteresis<f64> {
    match kind {
        Kind::Rate => Hysteresis::rate(1.0, parameter),
        _ => Hysteresis::play(1.0, parameter, 0.0),
    }
}

/// The branch at sample `i` from `s` at the sample before (the first
/// sample keeps `s`).
fn branch_at(model: &Hysteresis<f64>, inflation: &[InflationSample], i: usize, s: f64) -> f64 {
    match (
        i.checked_sub(1).and_then(|j| inflation.get(j)),
        inflation.get(i),
    ) {
        (Some(a), Some(b)) => model.next(s, b.volume_ul - a.volume_ul, step_s(a, b)),
        _ => s,
    }
}

/// The time from sample `a` to `b` (s), to the microsecond: recordings
/// keep times to a few digits, and a step of 10 ms written at 230.00 s
/// must read as one written at 0.00 s (either layout of the same sweeps
/// then gives the same model).
fn step_s(a: &InflationSample, b: &InflationSample) -> f64 {
    libm::round((b.t_s - a.t_s) * 1e6) * 1e-6
}

/// The median of the sweeps' speed where they move (µL/s), NaN without
/// increasing times.
fn median_speed(inflation: &[InflationSample]) -> f64 {
    let speed =
        |w: &[InflationSample]| (w[1].volume_ul - w[0].volume_ul).abs() / step_s(&w[0], &w[1]);
    if inflation.windows(2).any(|w| !(step_s(&w[0], &w[1]) > 0.0)) {
        return f64::NAN;
    }
    let moving = inflation.windows(2).map(speed).filter(|&v| v > 0.0);
    super::quantile_abs(moving, 0.5)
}

/// Chooses the model of one actuator: `fold_of` assigns each sample to
/// one of two sweeps' folds (`sweeps` found), `full` is `P_int` fitted on
/// all of them (each fold's curve has as many segments).
pub(super) fn choose(
    inflation: &[InflationSample],
    fold_of: impl Fn(usize) -> usize,
    sweeps: usize,
    max_volume_ul: f64,
    full: &super::Spline,
) -> Choice {
    let nothing = Choice {
        held_out_rms_kpa: [f64::NAN; 3],
        kind: Kind::None,
        model: None,
    };
    if sweeps < 2 {
        return nothing;
    }
    let fitted = [0, 1].map(|k| {
        let mut fit = SplineFit::new(full.segments(), 0.0, max_volume_ul)?;
        for (i, s) in inflation.iter().enumerate() {
            if fold_of(i) == k {
                fit.add(s.volume_ul, s.pressure_kpa);
            }
        }
        fit.solve()
    });
    let [Some(s0), Some(s1)] = fitted else {
        return nothing;
    };
    // Residuals against each fold's curve are recomputed per candidate:
    // fitting allocates nothing.
    score_all(inflation, &fold_of, [&s0, &s1], max_volume_ul, full).unwrap_or(nothing)
}

/// Every candidate scored; the choice and its model fitted on all sweeps.
fn score_all(
    inflation: &[InflationSample],
    fold_of: &impl Fn(usize) -> usize,
    splines: [&super::Spline; 2],
    max_volume_ul: f64,
    full: &super::Spline,
) -> Option<Choice> {
    let mut best: [(f64, f64, f64); 3] = [(f64::INFINITY, f64::NAN, f64::NAN); 3];
    let speed = median_speed(inflation);
    let candidates = PLAY_WIDTHS
        .iter()
        .map(|w| (Kind::Play, w * max_volume_ul))
        .chain(RATE_SHARES.iter().map(|r| (Kind::Rate, r * speed)))
        .filter(|(_, p)| p.is_finite() && *p > 0.0);
    let scored = |model: Option<&Hysteresis<f64>>| {
        let residuals = splines.map(|spline| residual(inflation, spline));
        score(model, inflation, fold_of, residuals)
    };
    let (none_mse, none_se) = scored(None);
    best[0] = (none_mse, none_se, 0.0);
    for (kind, parameter) in candidates {
        let (mse, se) = scored(Some(&unit(kind, parameter)));
        let slot = if kind == Kind::Play { 1 } else { 2 };
        if mse < best[slot].0 {
            best[slot] = (mse, se, parameter);
        }
    }
    let top = best
        .iter()
        .filter(|b| b.0.is_finite())
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .copied()?;
    // What claims least at rest first: none, a rate branch (0 at rest, as
    // the mid-curve), then a play (a branch that stays): the step takes a
    // play's lingering offset out, which a rate-dependent membrane the
    // sweeps cannot tell from a narrow play does not have.
    let order = [(Kind::None, 0), (Kind::Rate, 2), (Kind::Play, 1)];
    let (kind, parameter) = order
        .iter()
        .filter_map(|&(k, i)| best.get(i).map(|b| (k, b)))
        .find(|(_, b)| b.0 <= top.0 + top.1)
        .map(|(k, b)| (k, b.2))?;
    let rms = best.map(|b| {
        if b.0.is_finite() {
            libm::sqrt(b.0)
        } else {
            f64::NAN
        }
    });
    let model = match kind {
        Kind::None => None,
        _ => {
            let mut m = unit(kind, parameter);
            m.amplitude_kpa = amplitude(&m, inflation, full);
            // The error it leaves on the sweep it did not see.
            let index = if kind == Kind::Play { 1 } else { 2 };
            m.held_out_kpa = rms.get(index).copied().unwrap_or(f64::NAN);
            Some(m)
        }
    };
    Some(Choice {
        held_out_rms_kpa: rms,
        kind,
        model,
    })
}

/// Sample `i`'s residual against `spline` (kPa).
fn residual<'a>(
    inflation: &'a [InflationSample],
    spline: &'a super::Spline,
) -> impl Fn(usize) -> f64 + 'a {
    move |i| {
        inflation
            .get(i)
            .map_or(0.0, |s| s.pressure_kpa - spline.eval(s.volume_ul).0)
    }
}

/// Mean and standard error of the held-out squared errors of `model`,
/// `residual[k](i)` being sample `i`'s against the curve fitted on fold
/// `k`; the amplitude is fitted per fold (at least 0: the inflating
/// branch is the upper one).
fn score(
    model: Option<&Hysteresis<f64>>,
    inflation: &[InflationSample],
    fold_of: &impl Fn(usize) -> usize,
    residual: [impl Fn(usize) -> f64; 2],
) -> (f64, f64) {
    let mut normal = [(0.0, 0.0); 2];
    let mut s = 0.0;
    for i in 0..inflation.len() {
        if let Some(m) = model {
            s = branch_at(m, inflation, i, s);
        }
        let k = fold_of(i).min(1);
        if let (Some(f), Some(slot)) = (residual.get(k), normal.get_mut(k)) {
            let r = f(i);
            *slot = (slot.0 + r * s, slot.1 + s * s);
        }
    }
    let amplitude = normal.map(|(rs, ss)| if ss > 0.0 { (rs / ss).max(0.0) } else { 0.0 });
    let (mut n, mut sum, mut sum_sq) = (0.0, 0.0, 0.0);
    let mut s = 0.0;
    for i in 0..inflation.len() {
        if let Some(m) = model {
            s = branch_at(m, inflation, i, s);
        }
        let trained = 1 - fold_of(i).min(1);
        let (Some(f), Some(a)) = (residual.get(trained), amplitude.get(trained)) else {
            continue;
        };
        let e = f(i) - a * s;
        n += 1.0;
        sum += e * e;
        sum_sq += e * e * e * e;
    }
    if n < 2.0 {
        return (f64::NAN, f64::NAN);
    }
    let mse = sum / n;
    (mse, libm::sqrt((sum_sq / n - mse * mse).max(0.0) / n))
}

/// The least-squares amplitude of a unit model against the residuals of
/// `spline` over every sweep, at least 0.
fn amplitude(
    model: &Hysteresis<f64>,
    inflation: &[InflationSample],
    spline: &super::Spline,
) -> f64 {
    let (mut rs, mut ss, mut s) = (0.0, 0.0, 0.0);
    for (i, x) in inflation.iter().enumerate() {
        s = branch_at(model, inflation, i, s);
        let r = x.pressure_kpa - spline.eval(x.volume_ul).0;
        rs += r * s;
        ss += s * s;
    }
    if ss > 0.0 { (rs / ss).max(0.0) } else { 0.0 }
}

/// A play's relaxation rates tried on the loading levels (1/s), simplest
/// first: 0, a branch that lingers, offsets a level by a constant, which
/// the level's intercept takes whole (as without a model); so does a
/// branch gone at once (the fastest rate), and a rate-dependent branch,
/// which is 0 at rest.
pub const RELAX_RATES: [f64; 18] = [
    0.0, 0.0625, 0.088, 0.125, 0.177, 0.25, 0.354, 0.5, 0.707, 1.0, 1.41, 2.0, 2.83, 4.0, 5.66,
    8.0, 11.3, 16.0,
];

/// One loading level as its branch sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Span {
    /// Its volume (µL).
    pub volume_ul: f64,
    /// Its first and last sample's time (s).
    pub time_s: [f64; 2],
}

/// The branch at each level's first sample, `spans` in the order they were
/// recorded: each level reached from the one before (the first from the
/// mid-curve at zero volume) over the travel between them, once the branch
/// has relaxed through the level before.
pub(super) fn starts(model: &Hysteresis<f64>, spans: &[Span]) -> Vec<f64, MAX_LEVELS> {
    let (mut s, mut volume_ul) = (0.0, 0.0);
    let mut out = Vec::new();
    for span in spans {
        s = model.next(s, span.volume_ul - volume_ul, 0.0);
        let _ = out.push(s);
        s = model.next(s, 0.0, span.time_s[1] - span.time_s[0]);
        volume_ul = span.volume_ul;
    }
    out
}

/// `P_int`'s branch offset (kPa) at `t_s` in a level whose first sample,
/// at `first_s`, was on branch `start`: the level's volume is fixed, so
/// the branch only relaxes.
pub(super) fn loading_offset_kpa(
    model: &Hysteresis<f64>,
    start: f64,
    first_s: f64,
    t_s: f64,
) -> f64 {
    model.offset_kpa(model.next(start, 0.0, t_s - first_s))
}

/// Fewest samples without load a level needs to show its branch relax
/// (its own intercept takes one).
const MIN_UNLOADED: usize = 4;

/// A play's relaxation at rest from the loading levels' samples without
/// load (compression 0: before the tube's contact and after its release).
/// There the pressure above `P_int` (`p_ext`) is the branch's offset and a
/// level's constant alone; under load a play in the force (a viscoelastic
/// loop, which never relaxes) imitates a relaxing branch, but without load
/// it stands still. Each rate of [`RELAX_RATES`] fits each level's
/// unloaded samples with an intercept of its own; the rate that fits all
/// levels but one predicts the one left out. A rate beyond 0 must lower
/// those held-out mean squares by more than one standard error (as the
/// model itself is chosen), and is then the rate that fits every level.
/// 0 with fewer than two levels that show enough samples without load.
pub(super) fn relaxation(
    model: &Hysteresis<f64>,
    spans: &[Span],
    loading: &[LoadingSample],
    level_of: impl Fn(&LoadingSample) -> Option<usize>,
    p_ext: impl Fn(&LoadingSample) -> f64,
) -> f64 {
    // Per rate and level, the squares about the level's mean; per level,
    // its samples without load.
    let mut sse = [[0.0; MAX_LEVELS]; RELAX_RATES.len()];
    let mut count = [0usize; MAX_LEVELS];
    for (row, &relax_per_s) in sse.iter_mut().zip(&RELAX_RATES) {
        let m = Hysteresis {
            relax_per_s,
            ..*model
        };
        let first = starts(&m, spans);
        // Per level: its first value (the sums are taken about it), count,
        // sum and sum of squares.
        let mut sums = [(None, 0usize, 0.0, 0.0); MAX_LEVELS];
        for s in loading.iter().filter(|s| s.compression_mm <= 0.0) {
            let Some(g) = level_of(s) else { continue };
            let (Some(slot), Some(&start), Some(span)) =
                (sums.get_mut(g), first.get(g), spans.get(g))
            else {
                continue;
            };
            let y = p_ext(s) - loading_offset_kpa(&m, start, span.time_s[0], s.t_s);
            let d = y - *slot.0.get_or_insert(y);
            *slot = (slot.0, slot.1 + 1, slot.2 + d, slot.3 + d * d);
        }
        for ((out, n), (_, len, sum, sum_sq)) in row.iter_mut().zip(&mut count).zip(sums) {
            *n = len;
            if len > 0 {
                *out = (sum_sq - sum * sum / len as f64).max(0.0);
            }
        }
    }
    let shown = |g: &usize| count.get(*g).is_some_and(|&n| n >= MIN_UNLOADED);
    let levels = spans.len().min(MAX_LEVELS);
    // The rate (its index) that fits the shown levels but `left_out`.
    let fitted = |left_out: Option<usize>| {
        (0..RELAX_RATES.len())
            .map(|k| {
                let total: f64 = (0..levels)
                    .filter(|g| shown(g) && Some(*g) != left_out)
                    .filter_map(|g| sse.get(k).and_then(|row| row.get(g)))
                    .sum();
                (k, total)
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map_or(0, |(k, _)| k)
    };
    let (mut n, mut none, mut sum, mut sum_sq) = (0.0, 0.0, 0.0, 0.0);
    for g in (0..levels).filter(shown) {
        let k = fitted(Some(g));
        let per = count.get(g).map_or(1.0, |&c| c as f64);
        let square = |k: usize| {
            sse.get(k)
                .and_then(|row| row.get(g))
                .map_or(0.0, |x| x / per)
        };
        let held = square(k);
        n += 1.0;
        none += square(0);
        sum += held;
        sum_sq += held * held;
    }
    if n < 2.0 {
        return 0.0;
    }
    let mean = sum / n;
    let se = libm::sqrt(((sum_sq / n - mean * mean) / (n - 1.0)).max(0.0));
    if mean + se < none / n {
        RELAX_RATES.get(fitted(None)).copied().unwrap_or(0.0)
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::{Spline, folds};

    /// Two sweeps 0 → 500 µL → 0 at 100 µL/s, sampled at 100 Hz, of a
    /// cubic `P_int` plus `offset(branch)` and a small deterministic
    /// jitter standing for noise.
    fn sweeps(truth: Option<Hysteresis<f64>>) -> heapless::Vec<InflationSample, 2000> {
        let mut out = heapless::Vec::new();
        let mut s = 0.0;
        let mut last = 0.0;
        for k in 0..2000 {
            let phase = k % 1000;
            let v = if phase <= 500 {
                phase as f64
            } else {
                (1000 - phase) as f64
            };
            if let Some(h) = truth {
                s = h.next(s, v - last, 0.01);
            }
            last = v;
            let jitter = 0.05 * libm::sin(k as f64 * 1.7);
            let p = 100.0 + 1e-2 * v + 1e-8 * v * v * v;
            let offset = truth.map_or(0.0, |h| h.offset_kpa(s));
            let _ = out.push(InflationSample {
                t_s: k as f64 * 0.01,
                volume_ul: v,
                pressure_kpa: p + offset + jitter,
            });
        }
        out
    }

    fn chosen(inflation: &[InflationSample]) -> Choice {
        let mut fit = SplineFit::new(2, 0.0, 500.0).expect("a fit");
        for s in inflation {
            fit.add(s.volume_ul, s.pressure_kpa);
        }
        let spline: Spline = fit.solve().expect("solved");
        let (fold_of, sweeps) = folds(inflation, 500.0);
        assert_eq!(sweeps, 2);
        choose(inflation, fold_of, sweeps, 500.0, &spline)
    }

    #[test]
    fn a_play_is_found_and_no_hysteresis_is_none() {
        let truth = Hysteresis::play(0.4, 40.0, 0.0);
        let c = chosen(&sweeps(Some(truth)));
        assert_eq!(c.kind, Kind::Play, "{c:?}");
        let m = c.model.expect("a model");
        assert!((m.amplitude_kpa - 0.4).abs() < 0.03, "{m:?}");
        // Narrower than the truth: the mid-curve, fitted to both branches,
        // bends towards the branch near each turn.
        assert!((20.0..=50.0).contains(&m.width_ul), "{m:?}");
        assert!(c.held_out_rms_kpa[1] < 0.5 * c.held_out_rms_kpa[0], "{c:?}");
        let none = chosen(&sweeps(None));
        assert_eq!(none.kind, Kind::None, "{none:?}");
        assert!(none.model.is_none());
    }

    /// Five loading levels at 100–500 µL as the rig records them, 100 Hz:
    /// 0.5 s without load, the tube pressing 1 mm (300 mN) over 2 s and
    /// back, 0.5 s without load. The pressure above `P_int` is the force
    /// over `a` (30 mN/kPa), a level's constant, the truth's branch (the
    /// membrane on its inflating branch at each level's first sample), a
    /// play in the force of `force_play_kpa` over 100 mN (carried from
    /// level to level, never relaxing) and a pseudo-random noise of
    /// 0.1 kPa.
    fn levels(
        truth: &Hysteresis<f64>,
        force_play_kpa: f64,
    ) -> (heapless::Vec<LoadingSample, 2600>, heapless::Vec<Span, 5>) {
        let (mut samples, mut spans) = (heapless::Vec::new(), heapless::Vec::new());
        let (mut seed, mut play_kpa, mut last_mn, mut t_s) = (7u64, 0.0, 0.0, 0.0);
        for g in 0..5 {
            let volume_ul = 100.0 * (g + 1) as f64;
            let first_s = t_s;
            let compression = (0..50)
                .map(|_| 0.0)
                .chain((0..200).map(|k| k as f64 / 200.0))
                .chain((0..=200).rev().map(|k| k as f64 / 200.0))
                .chain((0..50).map(|_| 0.0));
            for c in compression {
                let force_mn = 300.0 * c;
                play_kpa = (play_kpa + 2.0 * force_play_kpa * (force_mn - last_mn) / 100.0)
                    .clamp(-force_play_kpa, force_play_kpa);
                last_mn = force_mn;
                let noise: f64 = (0..4)
                    .map(|_| {
                        seed = seed
                            .wrapping_mul(6_364_136_223_846_793_005)
                            .wrapping_add(1_442_695_040_888_963_407);
                        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
                    })
                    .sum();
                let branch = truth.offset_kpa(truth.next(1.0, 0.0, t_s - first_s));
                let _ = samples.push(LoadingSample {
                    t_s,
                    volume_ul,
                    pressure_kpa: force_mn / 30.0
                        + 0.05 * g as f64
                        + branch
                        + play_kpa
                        + 0.17 * noise,
                    force_mn,
                    compression_mm: c,
                });
                t_s += 0.01;
            }
            let _ = spans.push(Span {
                volume_ul,
                time_s: [first_s, t_s - 0.01],
            });
        }
        (samples, spans)
    }

    fn relax_found(truth: &Hysteresis<f64>, force_play_kpa: f64) -> f64 {
        let (samples, spans) = levels(truth, force_play_kpa);
        let model = Hysteresis {
            relax_per_s: 0.0,
            ..*truth
        };
        let level_of = |s: &LoadingSample| Some((s.volume_ul / 100.0) as usize - 1);
        relaxation(&model, &spans, &samples, level_of, |s| s.pressure_kpa)
    }

    #[test]
    fn a_relaxation_is_found_where_the_load_is_off_not_in_a_loop_under_load() {
        let play = |relax_per_s| Hysteresis::play(0.3, 40.0, relax_per_s);
        // A play in the force lowers the pressure while the force falls,
        // after it rose: under load, as a branch relaxing would.
        assert_eq!(relax_found(&play(0.0), 0.3), 0.0, "a force play");
        let relaxing = relax_found(&play(0.707), 0.0);
        assert!((0.5..=1.0).contains(&relaxing), "{relaxing}");
        let both = relax_found(&play(0.707), 0.3);
        assert!((0.5..=1.0).contains(&both), "{both}");
        assert_eq!(relax_found(&play(0.0), 0.0), 0.0, "a lingering branch");
    }
}

//! Learning an actuator's error model from its characterisation: every
//! deviation from predictions on data the fit did not see (see
//! [`crate::error_model`]).
//!
//! - Each loading level is cut into blocks of about a second
//!   ([`BLOCK_S`]); each block is predicted by the level's lines fitted
//!   without it. Correlated errors (coloured noise, creep, a hysteresis
//!   loop under load) stay whole inside a block, so they count as what they
//!   are; white noise alone would be all that second differences see.
//! - `a` and `k` between levels: each interior level predicted by the
//!   levels around it.
//! - `P_int` at a level: the loading's pressure at rest against the curve
//!   (the loading is not in `P_int`'s fit), and the free sweeps' local
//!   misfit between this level and its neighbours. Of the offset at rest,
//!   the part that a lingering inflating branch explains is shared with
//!   the other actuators (see `lingering_kpa`); the rest is the
//!   actuator's own.
//! - Then split-conformal scaling: one factor per actuator, the least
//!   that brings the held-out blocks' forces within their two-sided 95 %
//!   limits, so that the bound's 95 % is earned on held-out data. It
//!   scales what those blocks test (the pressure's deviation, the offset
//!   at rest, `a`'s sampling error), not what they cannot see (`a` and
//!   `k` between levels, `P_int`'s misfit between them, `k`).

use heapless::Vec;

use super::{
    InflationSample, Level, Line, LineFit, LoadingSample, MAX_LEVELS, Spline, quantile_abs,
};
use crate::{
    curve::Curve,
    error_model::{ErrorLevel, MAX_ERROR_LEVELS},
};

/// The median of `|N(0, 1)|`: a median absolute value over this is a
/// standard deviation, robust to the few kinks a ramp or a turn leaves.
const MEDIAN_ABS_NORMAL: f64 = 0.674_489_750_196_081_7;

/// Leaving a level out doubles the spacing its neighbours interpolate
/// over; PCHIP's error grows at least with its square where its slopes are
/// limited (near extrema and kinks), so an error left out is at most 4×
/// the error in place.
const LEAVE_OUT_GROWTH: f64 = 4.0;

/// Second differences beyond this many robust deviations are kinks of
/// the signal (a ramp turning), not noise.
const KINK_DEVIATIONS: f64 = 5.0;

/// Samples of a level at most this share of its largest compression are
/// the tube at rest at first contact.
const REST_COMPRESSION: f64 = 0.02;

/// The length of a held-out block (s): longer than the correlation of a
/// sensor's noise, shorter than a loading ramp.
pub const BLOCK_S: f64 = 1.0;
/// Fewest blocks a loading level must have: fewer leave too little to
/// hold out.
pub const MIN_BLOCKS: usize = 3;
/// Most blocks of a level (a longer level has longer blocks).
const MAX_BLOCKS: usize = 16;
/// The coverage the conformal factor is set for: each held-out force
/// within `Z_TWO_SIDED` of its deviation this often.
pub const CONFORMAL_COVERAGE: f64 = 0.95;
/// The two-sided normal quantile of [`CONFORMAL_COVERAGE`].
const Z_TWO_SIDED: f64 = 1.959_963_984_540_054;
/// Bins of volume, over the sweeps' range, in which the free-inflation
/// misfit is averaged.
const MISFIT_BINS: usize = 100;
/// How many of its own deviations a bin's mean must exceed to count as a
/// misfit: the largest of a hundred noisy means reaches about three.
const MISFIT_DEVIATIONS: f64 = 3.0;

/// The white noise of a smooth signal from its second differences
/// `x[i−1] − 2x[i] + x[i+1]` (variance 6σ² for white noise, ≈ 0 for a
/// signal that is nearly linear over three samples): their RMS without
/// the few kinks a ramp or a turn leaves, which the median absolute value
/// finds (the RMS alone is twice as precise as the median).
pub(super) fn white_noise_sd<I: Iterator<Item = f64> + Clone>(second_differences: I) -> f64 {
    let robust = quantile_abs(second_differences.clone(), 0.5) / MEDIAN_ABS_NORMAL;
    let cut = KINK_DEVIATIONS * robust;
    let (mut sum, mut n) = (0.0, 0.0);
    for d in second_differences.filter(|d| d.abs() <= cut) {
        sum += d * d;
        n += 1.0;
    }
    if n < 1.0 {
        return 0.0;
    }
    // The cut keeps all but 6e-7 of a normal: no correction needed.
    libm::sqrt(sum / n / 6.0)
}

/// How one level's samples fall into blocks of about [`BLOCK_S`].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Blocks {
    start_s: f64,
    width_s: f64,
    count: usize,
}

impl Blocks {
    /// Blocks over `[first_s, last_s]`, or `None` with fewer than
    /// [`MIN_BLOCKS`] of at least a second (or times out of order).
    fn over(first_s: f64, last_s: f64) -> Option<Self> {
        let span = last_s - first_s;
        let count = libm::round(span / BLOCK_S);
        if !(count >= MIN_BLOCKS as f64) {
            return None;
        }
        let count = (count as usize).min(MAX_BLOCKS);
        Some(Self {
            start_s: first_s,
            width_s: span / count as f64,
            count,
        })
    }

    /// The block of a sample at `t_s`.
    fn of(&self, t_s: f64) -> usize {
        let b = (t_s - self.start_s) / self.width_s;
        if b > 0.0 {
            (b as usize).min(self.count - 1)
        } else {
            0
        }
    }
}

/// The lines of force on external pressure (mN/kPa) and on compression
/// (N/mm) from a level's samples outside block `left_out`.
fn lines_without<'a>(
    samples: impl Iterator<Item = &'a LoadingSample>,
    blocks: &Blocks,
    left_out: usize,
    p_ext: &impl Fn(&LoadingSample) -> f64,
    noise_p2: f64,
) -> Option<(Line, Line)> {
    let (mut a, mut k) = (LineFit::default(), LineFit::default());
    for s in samples.filter(|s| blocks.of(s.t_s) != left_out) {
        a.add(p_ext(s), s.force_mn);
        k.add(s.compression_mm, s.force_mn * 1e-3);
    }
    Some((a.line(noise_p2)?, k.line(0.0)?))
}

/// What one level's held-out blocks show.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct HeldOut {
    /// The pressure's deviation at rest beyond the reference's noise (kPa).
    pub pressure_kpa: f64,
    /// The block jackknife's variance of `a` ((mN/kPa)²).
    pub transmission_variance: f64,
    /// The block jackknife's variance of `k` and the error of `k` its
    /// held-out misfit amounts to ((N/mm)²).
    pub stiffness_variance: f64,
    /// The reference force's white noise (mN).
    pub reference_noise_mn: f64,
}

/// How many blocks of about [`BLOCK_S`] a level over `[first_s, last_s]`
/// is cut into; fewer than [`MIN_BLOCKS`] cannot be held out.
pub(super) fn block_count(first_s: f64, last_s: f64) -> usize {
    Blocks::over(first_s, last_s).map_or(0, |b| b.count)
}

/// Predicts each block of one level (`samples`, in time order, over
/// `time_s`) from the rest: the force's residual, and the jackknife over
/// blocks of `a` and `k`. `a_mn_per_kpa` and `k_spread_mm2` are the full
/// level's. `None` when the level cannot be held out.
pub(super) fn held_out<'a, I>(
    samples: I,
    time_s: [f64; 2],
    p_ext: &impl Fn(&LoadingSample) -> f64,
    noise_p2: f64,
    a_mn_per_kpa: f64,
    k_spread_mm2: f64,
) -> Option<HeldOut>
where
    I: Iterator<Item = &'a LoadingSample> + Clone,
{
    let blocks = &Blocks::over(time_s[0], time_s[1])?;
    let reference_noise_mn = white_noise_sd(
        samples
            .clone()
            .zip(samples.clone().skip(1))
            .zip(samples.clone().skip(2))
            .map(|((x, y), z)| x.force_mn - 2.0 * y.force_mn + z.force_mn),
    );
    let (mut force_sq, mut stiffness_sq, mut n) = (0.0, 0.0, 0.0);
    let mut slopes: Vec<(f64, f64), MAX_BLOCKS> = Vec::new();
    for b in 0..blocks.count {
        let (a, k) = lines_without(samples.clone(), blocks, b, p_ext, noise_p2)?;
        for s in samples.clone().filter(|s| blocks.of(s.t_s) == b) {
            let ef = s.force_mn - a.slope * p_ext(s) - a.intercept;
            let ek = s.force_mn * 1e-3 - k.slope * s.compression_mm - k.intercept;
            force_sq += ef * ef;
            stiffness_sq += ek * ek;
            n += 1.0;
        }
        let _ = slopes.push((a.slope, k.slope));
    }
    if !(n > 0.0) {
        return None;
    }
    let ref2 = reference_noise_mn * reference_noise_mn;
    let pressure2 = (force_sq / n - ref2).max(0.0) / (a_mn_per_kpa * a_mn_per_kpa);
    let k_misfit2 = (stiffness_sq / n - ref2 * 1e-6).max(0.0);
    let [va, vk] = jackknife(&slopes);
    Some(HeldOut {
        pressure_kpa: libm::sqrt(pressure2),
        transmission_variance: va,
        stiffness_variance: vk + k_misfit2 / k_spread_mm2.max(f64::MIN_POSITIVE),
        reference_noise_mn,
    })
}

/// The jackknife variances of the two estimates left out block by block:
/// `(B − 1)/B Σ (xᵦ − x̄)²`.
fn jackknife(estimates: &[(f64, f64)]) -> [f64; 2] {
    let b = estimates.len() as f64;
    if b < 2.0 {
        return [0.0; 2];
    }
    let mean = estimates
        .iter()
        .fold((0.0, 0.0), |m, e| (m.0 + e.0 / b, m.1 + e.1 / b));
    let sq = estimates.iter().fold((0.0, 0.0), |s, e| {
        let d = (e.0 - mean.0, e.1 - mean.1);
        (s.0 + d.0 * d.0, s.1 + d.1 * d.1)
    });
    [(b - 1.0) / b * sq.0, (b - 1.0) / b * sq.1]
}

/// Half the gap between the free-inflation residuals while inflating and
/// while deflating, within `half_width_ul` of `volume_ul`, positive where
/// the inflating branch is above; 0 where either direction has fewer than
/// three samples there.
fn hysteresis_kpa(
    inflation: &[InflationSample],
    spline: &Spline,
    volume_ul: f64,
    half_width_ul: f64,
) -> f64 {
    // (sum, count) while rising and while falling
    let mut sums = [(0.0, 0.0); 2];
    for w in inflation.windows(3) {
        let s = w[1];
        if (s.volume_ul - volume_ul).abs() > half_width_ul {
            continue;
        }
        let dv = w[2].volume_ul - w[0].volume_ul;
        let slot = if dv > 0.0 {
            0
        } else if dv < 0.0 {
            1
        } else {
            continue;
        };
        sums[slot].0 += s.pressure_kpa - spline.eval(s.volume_ul).0;
        sums[slot].1 += 1.0;
    }
    let [(up, n_up), (down, n_down)] = sums;
    if n_up < 3.0 || n_down < 3.0 {
        return 0.0;
    }
    0.5 * (up / n_up - down / n_down)
}

/// The mean of `P_int`'s offset over a level's samples at rest at first
/// contact (compression at most [`REST_COMPRESSION`] of the level's
/// largest): the pressure above the curve less what the reference force
/// explains (`a_mn_per_kpa` the level's). 0 without such samples.
pub(super) fn rest_offset_kpa<'a, I>(
    samples: I,
    p_ext: &impl Fn(&LoadingSample) -> f64,
    a_mn_per_kpa: f64,
) -> f64
where
    I: Iterator<Item = &'a LoadingSample> + Clone,
{
    let most = samples
        .clone()
        .map(|s| s.compression_mm)
        .fold(0.0, f64::max);
    let (mut sum, mut n) = (0.0, 0.0);
    for s in samples.filter(|s| s.compression_mm <= REST_COMPRESSION * most) {
        sum += p_ext(s) - s.force_mn / a_mn_per_kpa;
        n += 1.0;
    }
    if n > 0.0 { sum / n } else { 0.0 }
}

/// The part of a level's offset at rest that the membrane's lingering
/// inflating branch explains, at most the size of the level's whole offset
/// `offset_kpa` (scaled). The level was reached by inflating, as a
/// deployment is, so a branch that lingers leaves `P_int` above the curve
/// at rest (`rest_kpa`, where the tube rests: no loop of the pressing in
/// it) by up to the sweeps' hysteresis `branch_kpa` (signed: the inflating
/// branch above is positive). Only that part is shared with the other
/// actuators; below the curve, or beyond the hysteresis, the offset is the
/// actuator's own (its curve's misfit, its noise, a loop under load).
fn lingering_kpa(offset_kpa: f64, rest_kpa: f64, branch_kpa: f64) -> f64 {
    if rest_kpa > 0.0 && branch_kpa > 0.0 {
        offset_kpa.abs().min(rest_kpa).min(branch_kpa)
    } else {
        0.0
    }
}

/// The free sweeps' residual against `P_int`, averaged per bin of volume:
/// what a curve that smooths over a snap or a kink leaves.
struct Misfit {
    /// Per bin: sum, sum of squares, count.
    bins: [(f64, f64, f64); MISFIT_BINS],
    max_volume_ul: f64,
}

impl Misfit {
    fn new(inflation: &[InflationSample], spline: &Spline, max_volume_ul: f64) -> Self {
        let mut bins = [(0.0, 0.0, 0.0); MISFIT_BINS];
        for s in inflation {
            let r = s.pressure_kpa - spline.eval(s.volume_ul).0;
            if let Some(bin) = bins.get_mut(Self::bin(s.volume_ul, max_volume_ul)) {
                *bin = (bin.0 + r, bin.1 + r * r, bin.2 + 1.0);
            }
        }
        Self {
            bins,
            max_volume_ul,
        }
    }

    fn bin(volume_ul: f64, max_volume_ul: f64) -> usize {
        let at = volume_ul / max_volume_ul * MISFIT_BINS as f64;
        if at > 0.0 {
            (at as usize).min(MISFIT_BINS - 1)
        } else {
            0
        }
    }

    /// The largest bin mean over `[lo, hi]` µL beyond what the bin's own
    /// scatter could put into it, at [`MISFIT_DEVIATIONS`] (kPa): the
    /// largest of many noisy means is not a misfit.
    fn largest(&self, lo: f64, hi: f64) -> f64 {
        let (first, last) = (
            Self::bin(lo, self.max_volume_ul),
            Self::bin(hi, self.max_volume_ul),
        );
        let mut largest: f64 = 0.0;
        for &(sum, sq, n) in self.bins.get(first..=last).unwrap_or(&[]) {
            if n < 2.0 {
                continue;
            }
            let mean = sum / n;
            let scatter = (sq / n - mean * mean).max(0.0) / (n - 1.0);
            let beyond = mean * mean - MISFIT_DEVIATIONS * MISFIT_DEVIATIONS * scatter;
            largest = largest.max(libm::sqrt(beyond.max(0.0)));
        }
        largest
    }
}

/// What interpolating `ys` between the levels `xs` misses: the RMS of each
/// interior level's value against the interpolant through the others,
/// over [`LEAVE_OUT_GROWTH`]; 0 with fewer than three levels (which
/// `fit_actuator` refuses).
fn interpolation_sd(xs: &[f64], ys: &[f64]) -> f64 {
    let n = xs.len();
    if n < 3 {
        return 0.0;
    }
    let mut sum = 0.0;
    for j in 1..n - 1 {
        let others = |v: &[f64]| -> Vec<f64, MAX_LEVELS> {
            v.iter()
                .enumerate()
                .filter(|&(i, _)| i != j)
                .map(|(_, &x)| x)
                .collect()
        };
        if let Ok(curve) = Curve::pchip(&others(xs), &others(ys)) {
            let e = curve.eval(xs[j]) - ys[j];
            sum += e * e;
        }
    }
    libm::sqrt(sum / (n - 2) as f64) / LEAVE_OUT_GROWTH
}

/// One actuator's loading as the conformal step reads it.
pub(super) struct Loading<'a, P, G> {
    /// Every loading sample of the actuator.
    pub samples: &'a [LoadingSample],
    /// The external pressure of a sample (kPa) with no offset removed.
    pub p_ext: P,
    /// The level (index into the sorted levels) of a sample.
    pub level_of: G,
}

/// What scaling the deviations by one factor achieves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conformal {
    /// The factor every force deviation of the actuator is scaled by.
    pub factor: f64,
    /// Share of held-out forces within their two-sided 95 % limits when the
    /// factor is set on the other half of the blocks: what the scaled
    /// model can expect on data it did not see.
    pub expected_coverage: f64,
}

/// The variance (mN²) the unscaled model gives the force of sample `s` at
/// level `l`, and the reference's (mN²).
fn model_variance(l: &Level, p_ext_kpa: f64) -> (f64, f64) {
    let a = l.transmission_mn_per_kpa;
    let p2 =
        l.pressure_noise_kpa * l.pressure_noise_kpa + l.p_int_residual_kpa * l.p_int_residual_kpa;
    let r = l.reference_noise_mn;
    (
        a * a * p2 + p_ext_kpa * p_ext_kpa * l.transmission_variance,
        r * r,
    )
}

/// Per held-out sample: the least factor that puts its force within its
/// two-sided 95 % limit. Each block's force predicted as the step does
/// (`a` times the pressure above `P_int`, no intercept), with `a` from
/// the level's other blocks.
fn least_factors<'a, P, G>(
    loading: &'a Loading<'a, P, G>,
    levels: &'a [Level],
    noise_p2: impl Fn(usize) -> f64 + Clone + 'a,
    keep: impl Fn(usize) -> bool + Clone + 'a,
) -> impl Iterator<Item = f64> + Clone + 'a
where
    P: Fn(&LoadingSample) -> f64,
    G: Fn(&LoadingSample) -> Option<usize>,
{
    levels.iter().enumerate().flat_map(move |(j, level)| {
        let (noise_p2, keep) = (noise_p2.clone(), keep.clone());
        let samples = move || {
            loading
                .samples
                .iter()
                .filter(move |s| (loading.level_of)(s) == Some(j))
        };
        let blocks = Blocks::over(level.time_s[0], level.time_s[1]);
        (0..blocks.map_or(0, |b| b.count))
            .filter(move |&b| keep(b))
            .flat_map(move |b| {
                let fitted = blocks
                    .and_then(|bl| lines_without(samples(), &bl, b, &loading.p_ext, noise_p2(j)));
                samples()
                    .filter(move |s| blocks.is_some_and(|bl| bl.of(s.t_s) == b))
                    .filter_map(move |s| {
                        // Every level's lines fitted in `held_out` already.
                        let (a, _) = fitted?;
                        let p = (loading.p_ext)(s);
                        let e = a.slope * p - s.force_mn;
                        let (model, reference) = model_variance(level, p);
                        let excess = (e * e / (Z_TWO_SIDED * Z_TWO_SIDED) - reference).max(0.0);
                        Some(libm::sqrt(excess / model.max(f64::MIN_POSITIVE)))
                    })
            })
    })
}

/// The split-conformal factor of one actuator from its levels' held-out
/// blocks, and the coverage it can expect (set on even blocks, tried on
/// odd ones, and the other way round).
pub(super) fn conformal<P, G>(loading: &Loading<'_, P, G>, levels: &[Level]) -> Conformal
where
    P: Fn(&LoadingSample) -> f64,
    G: Fn(&LoadingSample) -> Option<usize>,
{
    let noise = |j: usize| {
        levels
            .get(j)
            .map_or(0.0, |l| l.pressure_white_kpa * l.pressure_white_kpa)
    };
    let all = least_factors(loading, levels, noise, |_| true);
    let factor = quantile_abs(all, CONFORMAL_COVERAGE);
    let (mut within, mut n) = (0.0, 0.0);
    for parity in [0, 1] {
        let set = least_factors(loading, levels, noise, move |b| b % 2 == parity);
        let c = quantile_abs(set, CONFORMAL_COVERAGE);
        for f in least_factors(loading, levels, noise, move |b| b % 2 != parity) {
            within += if f <= c { 1.0 } else { 0.0 };
            n += 1.0;
        }
    }
    Conformal {
        factor,
        expected_coverage: if n > 0.0 { within / n } else { 0.0 },
    }
}

/// The error model of one actuator from its loading levels (sorted by
/// volume), its free-inflation sweeps and its conformal factor; at most
/// [`MAX_ERROR_LEVELS`] levels, evenly chosen with the outer two kept
/// when there are more.
pub(super) fn error_model(
    levels: &[Level],
    inflation: &[InflationSample],
    spline: &Spline,
    max_volume_ul: f64,
    factor: f64,
) -> Vec<ErrorLevel<f64>, MAX_ERROR_LEVELS> {
    let xs: Vec<f64, MAX_LEVELS> = levels.iter().map(|l| l.volume_ul).collect();
    let a: Vec<f64, MAX_LEVELS> = levels.iter().map(|l| l.transmission_mn_per_kpa).collect();
    let k: Vec<f64, MAX_LEVELS> = levels.iter().map(|l| l.stiffness_n_per_mm).collect();
    let (a_interp, k_interp) = (interpolation_sd(&xs, &a), interpolation_sd(&xs, &k));
    let n = levels.len();
    let kept = n.min(MAX_ERROR_LEVELS);
    let mut out = Vec::new();
    for g in 0..kept {
        let j = if kept > 1 {
            g * (n - 1) / (kept - 1)
        } else {
            0
        };
        let Some(l) = levels.get(j) else { continue };
        // Hysteresis from the sweeps near this level: halfway to the
        // nearest other level, or 5 % of the range alone.
        let gap = levels
            .iter()
            .filter(|o| o.volume_ul != l.volume_ul)
            .map(|o| (o.volume_ul - l.volume_ul).abs())
            .fold(f64::INFINITY, f64::min);
        let half_width = if gap.is_finite() {
            0.5 * gap
        } else {
            0.05 * max_volume_ul
        };
        let branch = hysteresis_kpa(inflation, spline, l.volume_ul, half_width);
        let offset = factor * l.p_int_residual_kpa;
        let shared = lingering_kpa(offset, l.rest_offset_kpa, branch);
        let own = libm::sqrt((offset * offset - shared * shared).max(0.0));
        // Of the held-out deviation only the white part, what second
        // differences see, averages over rows (the filter narrows it); the
        // rest (coloured noise, creep, a loop under load) persists from row
        // to row and counts with the offset at rest.
        let deviation = factor * l.pressure_noise_kpa;
        let white = (factor * l.pressure_white_kpa).min(deviation);
        let persistent = libm::sqrt((deviation * deviation - white * white).max(0.0));
        let _ = out.push(ErrorLevel {
            volume_ul: l.volume_ul,
            pressure_noise_kpa: white,
            // The misfit between levels is not what held-out loading
            // blocks test: it stays as measured.
            p_int_residual_kpa: libm::hypot(libm::hypot(own, persistent), l.p_int_misfit_kpa),
            hysteresis_kpa: branch.abs(),
            // The force line's misfit is in the held-out deviation.
            force_residual_mn: 0.0,
            transmission_sd_mn_per_kpa: libm::sqrt(
                factor * factor * l.transmission_variance + a_interp * a_interp,
            ),
            stiffness_sd_n_per_mm: libm::sqrt(l.stiffness_variance + k_interp * k_interp),
            shared_offset_kpa: shared,
        });
    }
    out
}

/// Each level's `p_int_misfit_kpa`: the free sweeps' largest local misfit
/// between the level's neighbours (the outer levels as far out as in).
pub(super) fn p_int_misfits(
    levels: &mut [Level],
    inflation: &[InflationSample],
    spline: &Spline,
    max_volume_ul: f64,
) {
    let misfit = Misfit::new(inflation, spline, max_volume_ul);
    let xs: Vec<f64, MAX_LEVELS> = levels.iter().map(|l| l.volume_ul).collect();
    for (j, l) in levels.iter_mut().enumerate() {
        let below = j.checked_sub(1).and_then(|i| xs.get(i)).copied();
        let above = xs.get(j + 1).copied();
        let v = l.volume_ul;
        let (lo, hi) = match (below, above) {
            (Some(b), Some(a)) => (b, a),
            (Some(b), None) => (b, 2.0 * v - b),
            (None, Some(a)) => (2.0 * v - a, a),
            (None, None) => (0.95 * v, 1.05 * v),
        };
        l.p_int_misfit_kpa = misfit.largest(lo, hi);
    }
}

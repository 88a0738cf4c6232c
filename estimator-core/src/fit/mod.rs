//! Building a calibration from characterisation recordings
//! (docs/interfaces.md "Inflation" and "Loading characterisation").
//!
//! Per actuator:
//! - `P_int(V)`: a least-squares cubic spline through the free-inflation
//!   sweeps. The number of segments is chosen by cross-validation across
//!   sweeps (fit on one half, score on the other): the fewest segments whose
//!   held-out error is within one standard error of the best. One segment is
//!   the paper's cubic polynomial, so the paper's model is always a candidate.
//! - `a` and `k` at each loading level: slopes of force against pressure and
//!   against compression (least squares with intercept, so that a small bias
//!   of `P_int` at that level does not tilt the slope).
//! - `a(V)`, `k(V)` across levels: shape-preserving interpolation (PCHIP),
//!   held constant beyond the outer levels rather than extrapolated.
//! - the contact noise floor: the 99th percentile of the free-inflation
//!   residuals (noise and hysteresis), times the largest `a` in range: the
//!   force that a free membrane reads at the 99th percentile.
//! - `a` is the slope of force against a noisy pressure: plain least
//!   squares would flatten it by `σ²/var(P)` (a few % on a soft, noisy
//!   actuator), so the slope is corrected for the level's measured noise
//!   (errors in variables).
//! - the error model, per level ([`crate::error_model`]): the pressure and
//!   reference-force noise from second differences, `P_int`'s residual at
//!   rest from the force fit's intercept, the force fit's residual beyond
//!   noise, the sampling error of `a` and `k` and what interpolating them
//!   between levels misses (each level left out in turn), the stiffness
//!   fit's residual as an error of `k`, the free sweeps' hysteresis, and
//!   the part of the offset at rest that a lingering inflating branch
//!   explains, which every actuator shares (see `errors`).
//!
//! Fitting streams over the samples; it allocates nothing.

mod errors;
mod hysteresis;
mod line;
mod spline;

pub use errors::{BLOCK_S, CONFORMAL_COVERAGE, Conformal, MIN_BLOCKS};
pub use hysteresis::{Choice, Kind, PLAY_WIDTHS, RATE_SHARES, RELAX_RATES};
pub use line::{Line, LineFit};
pub use spline::{Spline, SplineFit};

use heapless::Vec;

use crate::{calibration::Actuator, curve::Curve, hysteresis::Hysteresis};

/// Segment counts tried for `P_int`; 1 is the paper's cubic.
pub const SEGMENT_CANDIDATES: [usize; 8] = [1, 2, 3, 4, 6, 8, 12, 16];
/// The residual quantile that sets the contact noise floor.
pub const NOISE_QUANTILE: f64 = 0.99;
/// Most loading levels per actuator.
pub const MAX_LEVELS: usize = 16;
/// Fewest loading levels an error bound can rest on: each interior level
/// is held out and predicted by its neighbours.
pub const MIN_ERROR_LEVELS: usize = 3;
/// Samples whose volumes differ by less than this share of the largest
/// volume belong to one loading level.
const LEVEL_TOLERANCE: f64 = 0.005;
/// A sweep starts at or below this share of the largest volume.
const SWEEP_LOW: f64 = 0.01;
/// …and must rise above this share before the next one can start.
const SWEEP_HIGH: f64 = 0.5;
/// Bins of the residual histogram behind the noise quantile.
const HISTOGRAM_BINS: usize = 4096;

/// One free-inflation sample of one actuator (§3.1), in time order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InflationSample {
    /// Time (s), NaN where the recording has none: the rate-dependent
    /// hysteresis needs it.
    pub t_s: f64,
    /// Fluid volume (µL).
    pub volume_ul: f64,
    /// Absolute pressure (kPa).
    pub pressure_kpa: f64,
}

/// One loading sample of one actuator (§3.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadingSample {
    /// Time (s): the held-out blocks are cut by it.
    pub t_s: f64,
    /// Fixed fluid volume of this level (µL).
    pub volume_ul: f64,
    /// Absolute pressure (kPa).
    pub pressure_kpa: f64,
    /// Reference force, compressive positive (mN).
    pub force_mn: f64,
    /// Compression from first contact (mm).
    pub compression_mm: f64,
}

/// Why an actuator could not be fitted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FitError {
    /// Too few free-inflation samples, or none above zero volume.
    NoInflation,
    /// A sample that is not finite (index within this actuator's samples).
    NonFinite(usize),
    /// No loading samples.
    NoLoading,
    /// More distinct loading volumes than [`MAX_LEVELS`].
    TooManyLevels,
    /// A loading level without spread in pressure or compression.
    DegenerateLevel {
        /// The level's volume (µL).
        volume_ul: f64,
    },
    /// A level whose force falls as pressure or compression rises.
    NonPositive {
        /// The level's volume (µL).
        volume_ul: f64,
        /// `a` (mN/kPa) or `k` (N/mm) as fitted.
        slope: f64,
    },
    /// The normal equations of `P_int` could not be solved.
    Singular,
    /// Fewer loading levels than an error bound needs (it holds levels out).
    TooFewLevels(usize),
    /// A loading level too short to hold blocks of it out.
    ShortLevel {
        /// The level's volume (µL).
        volume_ul: f64,
        /// How long it was recorded (s).
        seconds: f64,
    },
}

impl core::fmt::Display for FitError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NoInflation => write!(f, "no free-inflation samples above zero volume"),
            Self::NonFinite(i) => write!(f, "sample {} is not a finite number", i + 1),
            Self::NoLoading => write!(f, "no loading samples"),
            Self::TooManyLevels => write!(f, "more than {MAX_LEVELS} loading volumes"),
            Self::DegenerateLevel { volume_ul } => write!(
                f,
                "loading level at {volume_ul} µL has no spread in pressure or compression"
            ),
            Self::NonPositive { volume_ul, slope } => write!(
                f,
                "loading level at {volume_ul} µL: force falls as the actuator is pressed (slope {slope:.4})"
            ),
            Self::Singular => write!(f, "the free-inflation fit is singular"),
            Self::TooFewLevels(n) => write!(
                f,
                "{n} loading level{}: an error bound needs at least {MIN_ERROR_LEVELS}",
                if *n == 1 { "" } else { "s" }
            ),
            Self::ShortLevel { volume_ul, seconds } => write!(
                f,
                "loading level at {volume_ul} µL lasts {seconds:.1} s: an error bound needs \
                 at least {} s of it ({} blocks of {} s to hold out)",
                errors::MIN_BLOCKS as f64 * errors::BLOCK_S,
                errors::MIN_BLOCKS,
                errors::BLOCK_S
            ),
        }
    }
}

/// What a fit found, for the report and the tests.
#[derive(Debug, Clone, PartialEq)]
pub struct FitReport {
    /// Sweeps found in the free-inflation data.
    pub sweeps: usize,
    /// Per candidate segment count: held-out RMS error (kPa).
    pub cross_validation: Vec<(usize, f64), { SEGMENT_CANDIDATES.len() }>,
    /// Segments chosen for `P_int`.
    pub segments: usize,
    /// Per loading level, by volume: what it shows.
    pub levels: Vec<Level, MAX_LEVELS>,
    /// 99th percentile of |free-inflation residual| (kPa).
    pub residual_q99_kpa: f64,
    /// The conformal factor and the coverage it expects.
    pub conformal: Conformal,
    /// The hysteresis model chosen by the held-out sweeps.
    pub hysteresis: Choice,
}

/// What one loading level shows, before the conformal factor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Level {
    /// The level's mean volume (µL).
    pub volume_ul: f64,
    /// Its first and last sample's time (s).
    pub time_s: [f64; 2],
    /// `a` (mN/kPa), corrected for the pressure's noise.
    pub transmission_mn_per_kpa: f64,
    /// Variance of `a` over held-out blocks ((mN/kPa)², block jackknife).
    pub transmission_variance: f64,
    /// `k` (N/mm).
    pub stiffness_n_per_mm: f64,
    /// Variance of `k` ((N/mm)²): block jackknife and its held-out misfit.
    pub stiffness_variance: f64,
    /// White pressure noise (kPa, SD), from second differences: what the
    /// slope of `a` is corrected for.
    pub pressure_white_kpa: f64,
    /// The pressure's deviation in held-out blocks (kPa, SD): noise,
    /// white or not, and what the force's line misses (loops, creep).
    pub pressure_noise_kpa: f64,
    /// `P_int` at rest minus the fitted curve (kPa): the loading's offset
    /// at rest (the loading is not in `P_int`'s fit).
    pub p_int_residual_kpa: f64,
    /// The free sweeps' largest local misfit of `P_int` between this
    /// level's neighbours (kPa): a snap or a kink the curve smooths over,
    /// which no loading level need see.
    pub p_int_misfit_kpa: f64,
    /// The mean of `P_int`'s offset where the tube rests at first contact
    /// (kPa, signed): what lingers of the inflation to the level, before
    /// and after the pressing, without the pressing's own loop.
    pub rest_offset_kpa: f64,
    /// The reference force's white noise (mN), which held-out residuals
    /// carry and the estimate does not.
    pub reference_noise_mn: f64,
}

/// Fits one actuator at angle `phi_deg` and offset `z_mm`.
pub fn fit_actuator(
    phi_deg: f64,
    z_mm: f64,
    inflation: &[InflationSample],
    loading: &[LoadingSample],
) -> Result<(Actuator<f64>, FitReport), FitError> {
    for (i, s) in inflation.iter().enumerate() {
        if !(s.volume_ul.is_finite() && s.pressure_kpa.is_finite()) {
            return Err(FitError::NonFinite(i));
        }
    }
    let max_volume_ul = inflation.iter().map(|s| s.volume_ul).fold(0.0, f64::max);
    if inflation.len() < 8 || !(max_volume_ul > 0.0) {
        return Err(FitError::NoInflation);
    }
    let (spline, sweeps, cross_validation) = fit_internal_pressure(inflation, max_volume_ul)?;
    let (fold_of, _) = folds(inflation, max_volume_ul);
    let hysteresis = hysteresis::choose(inflation, fold_of, sweeps, max_volume_ul, &spline);

    // The fitted pressure at zero volume: unbiased by the samples just above
    // zero that a "near zero" mean would take in.
    let ambient_kpa = spline.eval(0.0).0;
    let p_int_gauge_kpa = spline.to_curve(-ambient_kpa);
    let residual_q99_kpa = quantile_abs(
        inflation
            .iter()
            .map(|s| s.pressure_kpa - spline.eval(s.volume_ul).0),
        NOISE_QUANTILE,
    );

    let (levels, conformal, model) = fit_levels(
        loading,
        ambient_kpa,
        &p_int_gauge_kpa,
        max_volume_ul,
        inflation,
        &spline,
        hysteresis.model,
    )?;
    let xs: Vec<f64, MAX_LEVELS> = levels.iter().map(|l| l.volume_ul).collect();
    let a: Vec<f64, MAX_LEVELS> = levels.iter().map(|l| l.transmission_mn_per_kpa).collect();
    let k: Vec<f64, MAX_LEVELS> = levels.iter().map(|l| l.stiffness_n_per_mm).collect();
    let transmission = Curve::pchip(&xs, &a).map_err(|_| FitError::TooManyLevels)?;
    let stiffness = Curve::pchip(&xs, &k).map_err(|_| FitError::TooManyLevels)?;
    let lo = xs.first().copied().unwrap_or(0.0);
    let hi = xs.last().copied().unwrap_or(0.0);
    let (_, a_max) = transmission.range_over(lo, hi);

    let actuator = Actuator {
        phi_deg,
        z_mm,
        ambient_kpa,
        max_volume_ul: max_volume_ul.max(hi),
        volume_range_ul: [lo, hi],
        noise_floor_mn: residual_q99_kpa * a_max,
        p_int_gauge_kpa,
        transmission_mn_per_kpa: transmission,
        stiffness_n_per_mm: stiffness,
        error_model: errors::error_model(
            &levels,
            inflation,
            &spline,
            max_volume_ul,
            conformal.factor,
        ),
        hysteresis: model.unwrap_or_default(),
    };
    let report = FitReport {
        sweeps,
        cross_validation,
        segments: spline.segments(),
        levels,
        residual_q99_kpa,
        conformal,
        hysteresis,
    };
    Ok((actuator, report))
}

type CrossValidation = Vec<(usize, f64), { SEGMENT_CANDIDATES.len() }>;

/// `P_int` with its segment count chosen by two-fold cross-validation.
fn fit_internal_pressure(
    inflation: &[InflationSample],
    max_volume_ul: f64,
) -> Result<(Spline, usize, CrossValidation), FitError> {
    let (folds, sweeps) = folds(inflation, max_volume_ul);
    let fold_of = |i: usize| folds(i);
    let mut scores: Vec<(usize, f64, f64), { SEGMENT_CANDIDATES.len() }> = Vec::new();
    for &segments in &SEGMENT_CANDIDATES {
        let new = || SplineFit::new(segments, 0.0, max_volume_ul).ok_or(FitError::NoInflation);
        let mut fits = [new()?, new()?];
        for (i, s) in inflation.iter().enumerate() {
            if let Some(fit) = fits.get_mut(fold_of(i)) {
                fit.add(s.volume_ul, s.pressure_kpa);
            }
        }
        let trained = [fits[0].solve(), fits[1].solve()];
        // Held-out squared errors: mean and standard error.
        let (mut n, mut sum, mut sum_sq) = (0.0, 0.0, 0.0);
        for (i, s) in inflation.iter().enumerate() {
            let other = 1 - fold_of(i);
            if let Some(Some(spline)) = trained.get(other) {
                let e = s.pressure_kpa - spline.eval(s.volume_ul).0;
                n += 1.0;
                sum += e * e;
                sum_sq += e * e * e * e;
            }
        }
        if n >= 2.0 {
            let mse = sum / n;
            let se = libm::sqrt((sum_sq / n - mse * mse).max(0.0) / n);
            let _ = scores.push((segments, mse, se));
        }
    }
    let best = scores
        .iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .copied()
        .ok_or(FitError::Singular)?;
    let (segments, _, _) = scores
        .iter()
        .find(|s| s.1 <= best.1 + best.2)
        .copied()
        .unwrap_or(best);
    let mut fit = SplineFit::new(segments, 0.0, max_volume_ul).ok_or(FitError::NoInflation)?;
    for s in inflation {
        fit.add(s.volume_ul, s.pressure_kpa);
    }
    let spline = fit.solve().ok_or(FitError::Singular)?;
    let cv = scores.iter().map(|s| (s.0, libm::sqrt(s.1))).collect();
    Ok((spline, sweeps, cv))
}

/// Assigns each sample to fold 0 or 1: alternate sweeps when there are two
/// or more, else alternate eighths of the recording.
pub(crate) fn folds(
    inflation: &[InflationSample],
    max_volume_ul: f64,
) -> (impl Fn(usize) -> usize, usize) {
    // Sweep k starts where the volume is back at zero after passing half
    // of the maximum; the first sample starts sweep 0.
    let mut starts: Vec<usize, 64> = Vec::new();
    let _ = starts.push(0);
    let mut risen = false;
    for (i, s) in inflation.iter().enumerate() {
        if s.volume_ul > SWEEP_HIGH * max_volume_ul {
            risen = true;
        } else if risen && s.volume_ul <= SWEEP_LOW * max_volume_ul {
            risen = false;
            if starts.push(i).is_err() {
                break;
            }
        }
    }
    // A sweep must contain its rise: drop a trailing start with no rise after it.
    let sweeps = if risen {
        starts.len()
    } else {
        starts.len().max(2) - 1
    };
    let len = inflation.len();
    let fold = move |i: usize| {
        if sweeps >= 2 {
            let k = starts
                .iter()
                .take_while(|&&s| s <= i)
                .count()
                .saturating_sub(1);
            k.min(sweeps - 1) % 2
        } else {
            (i * 8 / len.max(1)) % 2
        }
    };
    (fold, sweeps)
}

/// One loading level while it is fitted.
#[derive(Debug, Clone, Copy, Default)]
struct Group {
    /// Volume of its first sample, which the others must be near (µL).
    first_ul: f64,
    volume_sum_ul: f64,
    /// Its first and last sample's time (s).
    time_s: [f64; 2],
    /// Force (mN) against the pressure above `P_int` (kPa).
    transmission: LineFit,
    /// Force (N) against compression (mm).
    stiffness: LineFit,
}

/// What [`fit_levels`] gives: the levels, the conformal factor and the
/// hysteresis model.
type FittedLevels = (Vec<Level, MAX_LEVELS>, Conformal, Option<Hysteresis<f64>>);

/// Per loading level what it shows, sorted by volume, the actuator's
/// conformal factor, and its hysteresis `model` with a play's relaxation
/// set by the levels. A level was reached by inflating or deflating to it,
/// so its `P_int` is on a branch, relaxing while the level is held: `a`
/// is fitted to the pressure above that branch. The rest of the error
/// model sees the pressure above the mid-curve, as the step does.
fn fit_levels(
    loading: &[LoadingSample],
    ambient_kpa: f64,
    p_int_gauge_kpa: &Curve<f64>,
    max_volume_ul: f64,
    inflation: &[InflationSample],
    spline: &Spline,
    model: Option<Hysteresis<f64>>,
) -> Result<FittedLevels, FitError> {
    if loading.is_empty() {
        return Err(FitError::NoLoading);
    }
    let mut groups: Vec<Group, MAX_LEVELS> = Vec::new();
    let tol = LEVEL_TOLERANCE * max_volume_ul;
    let group_of =
        |groups: &[Group], v: f64| groups.iter().position(|g| (g.first_ul - v).abs() <= tol);
    // Against the pressure above P_int: the intercept is P_int's residual
    // at rest (times a), and does not tilt the slope.
    let p_ext =
        |s: &LoadingSample| s.pressure_kpa - ambient_kpa - p_int_gauge_kpa.eval(s.volume_ul);
    for (i, s) in loading.iter().enumerate() {
        let values = [
            s.t_s,
            s.volume_ul,
            s.pressure_kpa,
            s.force_mn,
            s.compression_mm,
        ];
        if !values.iter().all(|x| x.is_finite()) {
            return Err(FitError::NonFinite(i));
        }
        let index = match group_of(&groups, s.volume_ul) {
            Some(index) => index,
            None => {
                let new = Group {
                    first_ul: s.volume_ul,
                    time_s: [s.t_s; 2],
                    ..Group::default()
                };
                groups.push(new).map_err(|_| FitError::TooManyLevels)?;
                groups.len() - 1
            }
        };
        if let Some(g) = groups.get_mut(index) {
            g.volume_sum_ul += s.volume_ul;
            g.transmission.add(p_ext(s), s.force_mn);
            g.stiffness.add(s.compression_mm, s.force_mn * 1e-3);
            g.time_s[0] = g.time_s[0].min(s.t_s);
            g.time_s[1] = g.time_s[1].max(s.t_s);
        }
    }
    if groups.len() < MIN_ERROR_LEVELS {
        return Err(FitError::TooFewLevels(groups.len()));
    }
    // The levels in the order recorded, and the branch each starts on.
    let spans: Vec<hysteresis::Span, MAX_LEVELS> = groups
        .iter()
        .map(|g| hysteresis::Span {
            volume_ul: g.volume_sum_ul / g.transmission.count() as f64,
            time_s: g.time_s,
        })
        .collect();
    let level_of = |s: &LoadingSample| group_of(&groups, s.volume_ul);
    // A play's relaxation from the levels; a rate branch has none.
    let play = model.filter(|m| m.width_ul > 0.0).map(|m| Hysteresis {
        relax_per_s: hysteresis::relaxation(&m, &spans, loading, level_of, p_ext),
        ..m
    });
    let model = play.or(model);
    let starts = play.map(|m| hysteresis::starts(&m, &spans));
    let mut on_branch = [LineFit::default(); MAX_LEVELS];
    for s in loading {
        let Some(g) = level_of(s) else { continue };
        let offset = match (&play, &starts, spans.get(g)) {
            (Some(m), Some(starts), Some(span)) => starts.get(g).map_or(0.0, |&start| {
                hysteresis::loading_offset_kpa(m, start, span.time_s[0], s.t_s)
            }),
            _ => 0.0,
        };
        if let Some(fit) = on_branch.get_mut(g) {
            fit.add(p_ext(s) - offset, s.force_mn);
        }
    }
    let mut levels: Vec<Level, MAX_LEVELS> = Vec::new();
    for (g, group) in groups.iter().enumerate() {
        let volume_ul = group.volume_sum_ul / group.transmission.count() as f64;
        let samples = loading
            .iter()
            .filter(|s| group_of(&groups, s.volume_ul) == Some(g));
        // Consecutive samples of this level: their second differences are noise.
        let triples = loading
            .windows(3)
            .filter(|w| w.iter().all(|s| group_of(&groups, s.volume_ul) == Some(g)));
        let pressure_white_kpa = errors::white_noise_sd(
            triples.map(|w| w[0].pressure_kpa - 2.0 * w[1].pressure_kpa + w[2].pressure_kpa),
        );
        let noise_p2 = pressure_white_kpa * pressure_white_kpa;
        let branch = on_branch.get(g).and_then(|fit| fit.line(noise_p2));
        let (Some(a), Some(mid), Some(k)) = (
            branch,
            group.transmission.line(noise_p2),
            group.stiffness.line(0.0),
        ) else {
            return Err(FitError::DegenerateLevel { volume_ul });
        };
        for slope in [a.slope, k.slope] {
            if !(slope > 0.0) {
                return Err(FitError::NonPositive { volume_ul, slope });
            }
        }
        let [first_s, last_s] = group.time_s;
        let short = FitError::ShortLevel {
            volume_ul,
            seconds: last_s - first_s,
        };
        if errors::block_count(first_s, last_s) < errors::MIN_BLOCKS {
            return Err(short);
        }
        let rest_offset_kpa = errors::rest_offset_kpa(samples.clone(), &p_ext, a.slope);
        let held = errors::held_out(samples, group.time_s, &p_ext, noise_p2, a.slope, k.spread_x)
            .ok_or(FitError::DegenerateLevel { volume_ul })?;
        let level = Level {
            volume_ul,
            time_s: group.time_s,
            transmission_mn_per_kpa: a.slope,
            transmission_variance: held.transmission_variance,
            stiffness_n_per_mm: k.slope,
            stiffness_variance: held.stiffness_variance,
            pressure_white_kpa,
            pressure_noise_kpa: held.pressure_kpa,
            p_int_residual_kpa: -mid.intercept / mid.slope,
            p_int_misfit_kpa: 0.0,
            rest_offset_kpa,
            reference_noise_mn: held.reference_noise_mn,
        };
        let _ = levels.push(level);
    }
    levels.sort_unstable_by(|x, y| x.volume_ul.total_cmp(&y.volume_ul));
    errors::p_int_misfits(&mut levels, inflation, spline, max_volume_ul);
    let sorted = |s: &LoadingSample| {
        let g = group_of(&groups, s.volume_ul)?;
        let v = groups
            .get(g)
            .map(|g| g.volume_sum_ul / g.transmission.count() as f64)?;
        levels.iter().position(|l| l.volume_ul == v)
    };
    let loading = errors::Loading {
        samples: loading,
        p_ext,
        level_of: sorted,
    };
    let conformal = errors::conformal(&loading, &levels);
    Ok((levels, conformal, model))
}

/// The `q` quantile of `|x|` by a fixed histogram: two passes, no buffer,
/// resolution of 1/4096 of the largest value.
fn quantile_abs<I: Iterator<Item = f64> + Clone>(values: I, q: f64) -> f64 {
    let max = values.clone().map(f64::abs).fold(0.0, f64::max);
    if !(max > 0.0) {
        return 0.0;
    }
    let mut bins = [0u32; HISTOGRAM_BINS];
    let mut n = 0u64;
    for x in values {
        let i = ((x.abs() / max) * HISTOGRAM_BINS as f64) as usize;
        if let Some(b) = bins.get_mut(i.min(HISTOGRAM_BINS - 1)) {
            *b += 1;
        }
        n += 1;
    }
    let target = q * n as f64;
    let mut seen = 0.0;
    for (i, &count) in bins.iter().enumerate() {
        let next = seen + f64::from(count);
        if next >= target && count > 0 {
            let within = (target - seen) / f64::from(count);
            return max * (i as f64 + within) / HISTOGRAM_BINS as f64;
        }
        seen = next;
    }
    max
}

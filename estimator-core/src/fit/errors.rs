//! Learning an actuator's error model from its characterisation: what
//! each loading level and the free-inflation sweeps show of noise,
//! residuals and hysteresis (see [`crate::error_model`]).

use heapless::Vec;

use super::{InflationSample, Level, MAX_LEVELS, Spline, quantile_abs};
use crate::{
    curve::Curve,
    error_model::{ErrorLevel, MAX_ERROR_LEVELS},
};

/// The median of `|N(0, 1)|`: a median absolute value over this is a
/// standard deviation, robust to the few kinks a ramp or a turn leaves.
const MEDIAN_ABS_NORMAL: f64 = 0.674_489_750_196_081_7;

/// Leaving a level out doubles the spacing its neighbours interpolate
/// over; a cubic interpolant's error grows with the cube of the spacing at
/// least, so an error left out is at most 8× the error in place.
const LEAVE_OUT_GROWTH: f64 = 8.0;

/// Second differences beyond this many robust deviations are kinks of
/// the signal (a ramp turning), not noise.
const KINK_DEVIATIONS: f64 = 5.0;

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

/// Half the gap between the free-inflation residuals while inflating and
/// while deflating, within `half_width_ul` of `volume_ul`; 0 where either
/// direction has fewer than three samples there.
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
    (0.5 * (up / n_up - down / n_down)).abs()
}

/// What interpolating `ys` between the levels `xs` misses: the RMS of each
/// interior level's value against the interpolant through the others,
/// over [`LEAVE_OUT_GROWTH`]. 0 with fewer than three levels (nothing to
/// leave out).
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

/// The error model of one actuator from its loading levels (sorted by
/// volume) and its free-inflation sweeps; at most [`MAX_ERROR_LEVELS`]
/// levels, evenly chosen with the outer two kept when there are more.
pub(super) fn error_model(
    levels: &[Level],
    inflation: &[InflationSample],
    spline: &Spline,
    max_volume_ul: f64,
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
        let _ = out.push(ErrorLevel {
            volume_ul: l.volume_ul,
            pressure_noise_kpa: l.pressure_noise_kpa,
            p_int_residual_kpa: l.p_int_residual_kpa,
            hysteresis_kpa: hysteresis_kpa(inflation, spline, l.volume_ul, half_width),
            force_residual_mn: l.force_residual_mn,
            transmission_sd_mn_per_kpa: libm::sqrt(l.transmission_variance + a_interp * a_interp),
            stiffness_sd_n_per_mm: libm::sqrt(l.stiffness_variance + k_interp * k_interp),
        });
    }
    out
}

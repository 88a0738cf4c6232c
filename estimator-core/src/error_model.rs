//! What the characterisation shows of an actuator's errors, per loading
//! level: the numbers the step carries through eqs. 4–9 to the bounds.
//!
//! Each level is one row of measurements `calibrate` took at that volume
//! (see [`crate::fit`]); between levels each is interpolated linearly,
//! beyond the outer levels it is held. A calibration without
//! levels (written before error models existed) still estimates, but its
//! bounds are unknown: the step flags `no_error_model` and the alarm rises.

use serde::{Deserialize, Serialize};

use crate::Real;

/// Most levels an actuator's error model holds (more loading levels are
/// thinned to this many by `calibrate`).
pub const MAX_ERROR_LEVELS: usize = 6;

/// The errors measured at one loading level, each a standard deviation
/// (`p_int_residual_kpa` is signed in older files: only its size counts).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Real")]
pub struct ErrorLevel<T: Real> {
    /// The level's volume (µL).
    pub volume_ul: T,
    /// White pressure-sensor noise (kPa), from the level's second
    /// differences: the part of the pressure's error that averages over
    /// rows ([`crate::filter`]).
    pub pressure_noise_kpa: T,
    /// The size of `P_int`'s error at rest that is the actuator's own
    /// (kPa): the loading's offset at rest beyond `shared_offset_kpa`, the
    /// held-out deviation that is not white (coloured noise, creep, a loop
    /// under load: it persists from row to row), and the curve's misfit
    /// between levels. Independent of the other actuators' in the bounds.
    pub p_int_residual_kpa: T,
    /// Half the gap between inflating and deflating free-inflation pressure
    /// near this volume (kPa): how far `P_int` reads off while the volume
    /// moves. In the bounds while the volume moved within the last
    /// [`crate::motion::MOVED_READINGS`] readings.
    pub hysteresis_kpa: T,
    /// The force fit's residual beyond what pressure and reference-force
    /// noise explain (mN): how far force departs from a line in pressure.
    pub force_residual_mn: T,
    /// Uncertainty of `a` here (mN/kPa): the level's fit and the
    /// interpolation between levels.
    pub transmission_sd_mn_per_kpa: T,
    /// Uncertainty of `k` here (N/mm): the level's fit, its residual and
    /// the interpolation between levels.
    pub stiffness_sd_n_per_mm: T,
    /// The part of `P_int`'s offset at rest that is the membrane's
    /// lingering inflating branch (kPa, ≥ 0, above the curve): what of the
    /// loading's offset at rest, reached by inflating as a deployment is,
    /// the sweeps' hysteresis explains. Every actuator last inflated shows
    /// it with the same sign, so the step counts the part all of them share
    /// as one shared offset ([`crate::bound`]). 0 in files from before it:
    /// the offset is then all the actuator's own, as it was.
    #[serde(default = "zero")]
    pub shared_offset_kpa: T,
}

fn zero<T: Real>() -> T {
    T::zero()
}

/// What an actuator's step needs of its errors at one volume.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Errors<T: Real> {
    /// Variance of the pressure at rest: noise and `P_int`'s offset, its
    /// own and its shared part (kPa²).
    pub pressure_kpa2: T,
    /// The shared part of `P_int`'s offset at rest (kPa, a deviation):
    /// within `pressure_kpa2`, which the step may count as shared.
    pub shared_kpa: T,
    /// The white noise's part of `pressure_kpa2` (kPa²).
    pub noise_kpa2: T,
    /// Variance `P_int` gains while the volume moves: the hysteresis (kPa²).
    pub hysteresis_kpa2: T,
    /// Variance of the force beyond its line in pressure (mN²).
    pub force_mn2: T,
    /// Variance of `a` ((mN/kPa)²).
    pub transmission: T,
    /// Variance of `k` ((N/mm)²).
    pub stiffness: T,
}

impl<T: Real> ErrorLevel<T> {
    /// Converts to another scalar type.
    pub fn cast<U: Real>(&self) -> ErrorLevel<U> {
        let c = |x: T| U::of(x.to_f64());
        ErrorLevel {
            volume_ul: c(self.volume_ul),
            pressure_noise_kpa: c(self.pressure_noise_kpa),
            p_int_residual_kpa: c(self.p_int_residual_kpa),
            hysteresis_kpa: c(self.hysteresis_kpa),
            force_residual_mn: c(self.force_residual_mn),
            transmission_sd_mn_per_kpa: c(self.transmission_sd_mn_per_kpa),
            stiffness_sd_n_per_mm: c(self.stiffness_sd_n_per_mm),
            shared_offset_kpa: c(self.shared_offset_kpa),
        }
    }
}

/// Why an error model is not usable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorModelError {
    /// A value that is not finite, or a deviation below zero.
    Value,
    /// Level volumes that are not strictly increasing.
    Unordered,
    /// Every deviation zero: a bound that would be the point estimate,
    /// which no measurement supports.
    AllZero,
}

/// Checks the levels: finite, deviations ≥ 0, volumes increasing, not
/// all zero. No levels at all is valid (the bounds are then unknown, not
/// wrong).
pub fn validate<T: Real>(levels: &[ErrorLevel<T>]) -> Result<(), ErrorModelError> {
    for l in levels {
        let deviations = [
            l.pressure_noise_kpa,
            l.hysteresis_kpa,
            l.force_residual_mn,
            l.transmission_sd_mn_per_kpa,
            l.stiffness_sd_n_per_mm,
            l.shared_offset_kpa,
        ];
        let finite = l.volume_ul.is_finite() && l.p_int_residual_kpa.is_finite();
        if !(finite && deviations.iter().all(|&d| d.is_finite() && d >= T::zero())) {
            return Err(ErrorModelError::Value);
        }
    }
    if levels
        .windows(2)
        .any(|w| !(w[0].volume_ul < w[1].volume_ul))
    {
        return Err(ErrorModelError::Unordered);
    }
    let zero = |l: &ErrorLevel<T>| {
        [
            l.pressure_noise_kpa,
            l.p_int_residual_kpa,
            l.force_residual_mn,
            l.transmission_sd_mn_per_kpa,
            l.stiffness_sd_n_per_mm,
            l.shared_offset_kpa,
        ]
        .iter()
        .all(|&d| d == T::zero())
    };
    if !levels.is_empty() && levels.iter().all(zero) {
        return Err(ErrorModelError::AllZero);
    }
    Ok(())
}

/// The errors at `volume_ul`: each deviation linear between levels, held
/// beyond the outer ones, then squared; `None` without levels. A NaN
/// volume gives NaN.
///
/// A linear scan, as [`crate::Curve::eval`] does: at most six levels, on
/// the step's hot path.
#[inline]
pub fn errors_at<T: Real>(levels: &[ErrorLevel<T>], volume_ul: T) -> Option<Errors<T>> {
    let mut iter = levels.iter();
    let first = iter.next()?;
    let (mut below, mut above, mut t) = (first, first, T::zero());
    if volume_ul > first.volume_ul {
        for next in iter {
            if volume_ul < next.volume_ul {
                above = next;
                t = (volume_ul - below.volume_ul) / (next.volume_ul - below.volume_ul);
                break;
            }
            (below, above) = (next, next);
        }
    } else if !(volume_ul <= first.volume_ul) {
        t = T::nan();
    }
    let mix = |f: fn(&ErrorLevel<T>) -> T| f(below) + t * (f(above) - f(below));
    let sq = |x: T| x * x;
    let shared_kpa = mix(|l| l.shared_offset_kpa);
    let noise_kpa2 = sq(mix(|l| l.pressure_noise_kpa));
    Some(Errors {
        pressure_kpa2: noise_kpa2 + sq(mix(|l| l.p_int_residual_kpa)) + sq(shared_kpa),
        shared_kpa,
        noise_kpa2,
        hysteresis_kpa2: sq(mix(|l| l.hysteresis_kpa)),
        force_mn2: sq(mix(|l| l.force_residual_mn)),
        transmission: sq(mix(|l| l.transmission_sd_mn_per_kpa)),
        stiffness: sq(mix(|l| l.stiffness_sd_n_per_mm)),
    })
}

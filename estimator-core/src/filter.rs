//! The rows' history (docs/interfaces.md "The filter"): a filter over the
//! step's per-row estimates, run in order after the step and before the
//! alarm latch, the same on the device, in `estimate` and on the M7.
//!
//! Per quantity (each actuator's force, the wrench, the deflection) a
//! constant-velocity Kalman filter; the tip vector is the filtered
//! deflection's. The quantities are near-linear maps of the forces, so one
//! gain pair serves them all and keeps them consistent (the filtered
//! wrench is `H` of the filtered forces): it is the Kalman gain of the tip,
//! whose measurement noise is the row's white-noise part of the tip's
//! covariance ([`crate::estimate::NoiseParts`]) and whose process noise is
//! the motion a robot can make ([`process_noise`]). The systematic part of
//! the errors (offsets, `a`, `k`) does not average out and is never
//! shrunk.
//!
//! Safety first: the filter passes the row's own estimate through, and
//! starts again from it, on any status flag (a fault is never smoothed),
//! a change of the contact set, a volume that moved, a bound that is not
//! one end's, a gap in time, a row whose own tip is outside the admissible
//! radius (its own bound then raises the alarm in its cycle, however small
//! the step that took it there), and wherever a quantity's new value is
//! beyond [`GATE_Z`] deviations of the filter's prediction (a step of the
//! tip is never smoothed away).
//!
//! The bound is the tip's covariance after the filter: the systematic part
//! as the row has it plus the noise part times the filter's variance
//! factor, the filtered position's variance over the row's (its gain).
//! That factor is white noise's: the noise part is the calibration's white
//! noise (from second differences, which see little of a coloured noise;
//! what they miss is in the held-out offset at rest, systematic here).

use serde::{Deserialize, Serialize};

use crate::{
    Deflection, Estimate, MAX_ACTUATORS, Real, Settings, Wrench,
    bound::{self, TIP_BOUND_Z},
    estimate::tip_vector_mm,
};

/// Deviations of the prediction beyond which a new value is a change,
/// not noise: the filter then takes it as it is. Noise alone crosses it in
/// 0.27 % of a quantity's rows.
pub const GATE_Z: f64 = 3.0;

/// The fastest the robot moves, as a sinusoid (Hz): "a few Hz at most"
/// for a robot positioned by hand or by its actuators' syringes.
pub const MOTION_HZ: f64 = 2.0;

/// Longest time between rows the filter carries its state across (s):
/// beyond, a resumed recording or a stalled device, it starts again.
pub const MAX_GAP_S: f64 = 0.1;

/// Quantities filtered: the forces, the wrench and the deflection.
const QUANTITIES: usize = MAX_ACTUATORS + 8;

/// The two-sided spectral density `q` of the tip's acceleration (mm²/s³),
/// the model's white noise. Its motion, white acceleration integrated
/// twice, has a displacement spectrum `q / (2πf)⁴`, so `2q / (3 (2π)⁴ f³)`
/// of its variance lies above `f`. The robot moves at [`MOTION_HZ`] at
/// most: above it, its motion is taken to be no more than the smallest
/// motion that matters to the alarm, the clear margin `m` (RMS), so
/// `q = 1.5 (2π)⁴ f³ m²`. A robot that moves slower is filtered less than
/// it could be; a faster move is a jump the gate passes through; the
/// bound does not depend on `q`.
pub fn process_noise<T: Real>(settings: &Settings<T>) -> T {
    let w = core::f64::consts::TAU;
    let m = settings.clear_margin_mm;
    m * m * T::of(1.5 * w * w * w * w * MOTION_HZ * MOTION_HZ * MOTION_HZ)
}

/// The velocity's variance when the filter starts (mm²/s²): a motion over
/// the admissible radius (`σ = r/2`) at up to [`MOTION_HZ`], its power
/// spread evenly over the band, `σ² (2πf)² / 3`.
fn velocity_prior<T: Real>(settings: &Settings<T>) -> T {
    let w = core::f64::consts::TAU * MOTION_HZ;
    let sd = settings.admissible_radius_mm * T::of(0.5);
    sd * sd * T::of(w * w / 3.0)
}

/// The filter's state across rows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Real")]
pub struct Filter<T: Real> {
    /// Each quantity's filtered value: forces, wrench, deflection.
    value: [T; QUANTITIES],
    /// Each quantity's rate of change (per s).
    rate: [T; QUANTITIES],
    /// The tip's covariance of (position, velocity) per axis:
    /// `[pp mm², pv mm²/s, vv mm²/s²]`.
    covariance: [T; 3],
    /// The contact set the state was built on.
    contact: u8,
    /// Whether there is a state to carry on from.
    primed: bool,
}

impl<T: Real> Default for Filter<T> {
    fn default() -> Self {
        Self {
            value: [T::zero(); QUANTITIES],
            rate: [T::zero(); QUANTITIES],
            covariance: [T::zero(); 3],
            contact: 0,
            primed: false,
        }
    }
}

/// A row's quantities in the filter's order.
fn quantities<T: Real>(e: &Estimate<T>) -> [T; QUANTITIES] {
    let mut q = [T::zero(); QUANTITIES];
    let (forces, rest) = q.split_at_mut(MAX_ACTUATORS);
    forces.copy_from_slice(&e.forces_mn);
    let w = &e.wrench;
    let d = &e.deflection;
    let tail = [
        w.fx_mn, w.fy_mn, w.tx_nmm, w.ty_nmm, d.dx_mm, d.dy_mm, d.thx_rad, d.thy_rad,
    ];
    rest.copy_from_slice(&tail);
    q
}

/// The deflection's place in [`quantities`].
const DEFLECTION_AT: usize = MAX_ACTUATORS + 4;

impl<T: Real> Filter<T> {
    /// Forgets the state: the next row passes through.
    pub fn reset(&mut self) {
        self.primed = false;
    }

    /// The same state in another precision (the M7's reference).
    pub fn cast<U: Real>(&self) -> Filter<U> {
        let c = |x: &T| U::of(x.to_f64());
        Filter {
            value: self.value.each_ref().map(c),
            rate: self.rate.each_ref().map(c),
            covariance: self.covariance.each_ref().map(c),
            contact: self.contact,
            primed: self.primed,
        }
    }

    /// Filters the step's estimate `e` of a row `elapsed_us` after the
    /// last one, in place; the alarm latch takes it after. The time is in
    /// whole microseconds, as the device's clock and its recordings have
    /// it, so that a replay computes the very same gains.
    pub fn apply(&mut self, settings: &Settings<T>, elapsed_us: u32, e: &mut Estimate<T>) {
        let dt_s = T::of(f64::from(elapsed_us) * 1e-6);
        let y = quantities(e);
        let Some(noise) = e.noise.as_ref().filter(|_| {
            settings.filter
                && self.primed
                && e.status.is_empty()
                && e.moving == 0
                && e.contact == self.contact
                && e.tip_mm <= settings.admissible_radius_mm
                && dt_s > T::zero()
                && dt_s <= T::of(MAX_GAP_S)
        }) else {
            return self.restart(settings, e, &y);
        };
        let [xx, xy, yy] = noise.tip_noise_mm2;
        // The tip's noise per axis: the gain's measurement noise.
        let r = (xx + yy) * T::of(0.5);
        if !(r > T::zero()) {
            return self.restart(settings, e, &y);
        }
        let q = process_noise(settings);
        let [pp, pv, vv] = self.covariance;
        let dt2 = dt_s * dt_s;
        let pp = pp + T::of(2.0) * dt_s * pv + dt2 * vv + q * dt2 * dt_s * T::of(1.0 / 3.0);
        let pv = pv + dt_s * vv + q * dt2 * T::of(0.5);
        let vv = vv + q * dt_s;
        let s = pp + r;
        let (k_value, k_rate) = (pp / s, pv / s);
        // The innovations' variance over the noise's: the same for all.
        let spread = s / r;
        let gate2 = T::of(GATE_Z * GATE_Z) * spread;
        let mut predicted = [T::zero(); QUANTITIES];
        let mut innovation = [T::zero(); QUANTITIES];
        for (((p, i), (&x, &v)), &y) in predicted
            .iter_mut()
            .zip(innovation.iter_mut())
            .zip(self.value.iter().zip(&self.rate))
            .zip(&y)
        {
            *p = x + v * dt_s;
            *i = y - *p;
        }
        let force_jump = innovation
            .iter()
            .zip(&noise.forces_mn2)
            .any(|(&i, &n)| n > T::zero() && i * i > gate2 * n);
        // The tip's innovation against the noise along it.
        let [tx, ty] = tip_vector_mm(&deflection_vector(&y), settings.lever_mm);
        let [px, py] = tip_vector_mm(&deflection_vector(&predicted), settings.lever_mm);
        let (dx, dy) = (tx - px, ty - py);
        let d2 = dx * dx + dy * dy;
        let along = dx * dx * xx + T::of(2.0) * dx * dy * xy + dy * dy * yy;
        if force_jump || d2 * d2 > gate2 * along {
            return self.restart(settings, e, &y);
        }
        for (((x, v), &p), &i) in self
            .value
            .iter_mut()
            .zip(self.rate.iter_mut())
            .zip(&predicted)
            .zip(&innovation)
        {
            *x = p + k_value * i;
            *v += k_rate * i;
        }
        self.covariance = [pp * r / s, pv * r / s, vv - k_rate * pv];
        // The filtered position's variance over the row's: what white
        // noise keeps through the filter.
        let factor = k_value;
        self.write(
            settings,
            e,
            noise.tip_systematic_mm2,
            noise.tip_noise_mm2,
            factor,
        );
    }

    /// Takes the row as it is and starts again from it.
    fn restart(&mut self, settings: &Settings<T>, e: &Estimate<T>, y: &[T; QUANTITIES]) {
        self.value = *y;
        self.rate = [T::zero(); QUANTITIES];
        self.contact = e.contact;
        self.primed = false;
        if let Some(noise) = &e.noise {
            let [xx, _, yy] = noise.tip_noise_mm2;
            let r = (xx + yy) * T::of(0.5);
            self.covariance = [r, T::zero(), velocity_prior(settings)];
            self.primed = e.status.is_empty() && r > T::zero();
        }
    }

    /// The filtered values into `e`, with the bound of the filtered tip.
    fn write(
        &self,
        settings: &Settings<T>,
        e: &mut Estimate<T>,
        systematic: [T; 3],
        own: [T; 3],
        factor: T,
    ) {
        let x = &self.value;
        let (forces, rest) = x.split_at(MAX_ACTUATORS);
        e.forces_mn.copy_from_slice(forces);
        let at = |i: usize| rest.get(i).copied().unwrap_or(T::nan());
        e.wrench = Wrench::of([at(0), at(1), at(2), at(3)]);
        e.deflection = Deflection::of([at(4), at(5), at(6), at(7)]);
        let t = tip_vector_mm(&deflection_vector(x), settings.lever_mm);
        e.tip_mm = (t[0] * t[0] + t[1] * t[1]).root();
        let cov = [
            systematic[0] + factor * own[0],
            systematic[1] + factor * own[1],
            systematic[2] + factor * own[2],
        ];
        let tip = bound::tip_spread(t, cov);
        e.tip_bound_mm = tip.bound(T::of(TIP_BOUND_Z));
        e.alarm_bound_mm = tip.bound(settings.alarm_z);
        e.alarm = !e.status.is_empty() || !(e.alarm_bound_mm <= settings.admissible_radius_mm);
    }
}

/// Whole microseconds from `from` to `to` (s), as the device's clock
/// counts them between cycles and its recordings keep them (`t_s` to the
/// microsecond): 0 (the filter starts again) for the first row, a time
/// that goes back, or one unreadable.
pub fn elapsed_us(from: Option<f64>, to: f64) -> u32 {
    let us = from.map_or(0.0, |from| libm::round((to - from) * 1e6));
    if us >= 0.0 && us <= f64::from(u32::MAX) {
        us as u32
    } else {
        0
    }
}

/// The deflection of quantities `q`, as the step's `u`.
fn deflection_vector<T: Real>(q: &[T; QUANTITIES]) -> nalgebra::Vector4<T> {
    let at = |i: usize| q.get(DEFLECTION_AT + i).copied().unwrap_or(T::nan());
    nalgebra::Vector4::new(at(0), at(1), at(2), at(3))
}

//! A membrane's hysteresis: how far its `P_int` reads off the mid-curve
//! the calibration fits, by the branch it is on (learnt from the
//! free-inflation sweeps by [`crate::fit`]).
//!
//! The branch `s ∈ [−1, 1]` (+1 inflating, −1 deflating) of a play, a
//! Prandtl–Ishlinskii operator over the volume's travel: it follows the
//! travel, across the loop in `width_ul`, and at rest relaxes towards the
//! mid-curve at `relax_per_s` (0: it lingers). Or, rate-dependent, the
//! branch is `tanh(dV/dt / rate_ul_s)`: only while the volume moves. The
//! offset is `amplitude_kpa · s` either way. A relaxing branch within
//! [`SETTLED`] of the mid-curve is on it (0): so it settles exactly, in
//! finite time, as a play's travel settles it exactly at a clamp.
//!
//! The step does not know the branch at first: [`Branch`] keeps, per
//! actuator, an interval `[s_lo, s_hi]` that holds it, `[−1, 1]` at first,
//! both ends moved by [`Hysteresis::next_interval`]. That operator is
//! monotone and never widens the interval, so any interval holding the
//! branch keeps holding it, and once it is one point (a clamp, the
//! relaxation's settling, a rate branch at once) it is the branch, whatever
//! it started from.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::{Calibration, MAX_ACTUATORS, Real};

/// Where a relaxing branch is taken to be on the mid-curve: `|s|` below
/// this (its offset a thousandth of the amplitude, far below any noise).
pub const SETTLED: f64 = 1.0 / 1024.0;

/// One actuator's hysteresis model; all zero (the default) is none: the
/// mid-curve alone.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(bound = "T: Real")]
pub struct Hysteresis<T: Real> {
    /// The inflating branch's offset above the mid-curve (kPa, ≥ 0); the
    /// deflating branch is as far below.
    pub amplitude_kpa: T,
    /// A play: the travel from one branch to the other (µL); 0 for a
    /// rate-dependent branch.
    pub width_ul: T,
    /// A play's relaxation towards the mid-curve at rest (1/s); 0: it
    /// lingers.
    pub relax_per_s: T,
    /// A rate-dependent branch: the rate at which it reaches 76 % of the
    /// amplitude (µL/s); 0 for a play.
    pub rate_ul_s: T,
    /// The model's held-out RMS error (kPa): what `calibrate` measured of
    /// `P_int` off mid-curve and branch on the sweep it did not fit. The
    /// step's pressure variance while the volume moves, once the branch is
    /// known; 0 in files from before it (the error model's hysteresis is
    /// then used, as without a model).
    #[serde(default = "zero")]
    pub held_out_kpa: T,
}

fn zero<T: Real>() -> T {
    T::zero()
}

impl Hysteresis<f64> {
    /// A play of `amplitude_kpa` across `width_ul`, relaxing at rest at
    /// `relax_per_s`, its held-out error not measured.
    pub const fn play(amplitude_kpa: f64, width_ul: f64, relax_per_s: f64) -> Self {
        Self {
            amplitude_kpa,
            width_ul,
            relax_per_s,
            rate_ul_s: 0.0,
            held_out_kpa: 0.0,
        }
    }

    /// A rate-dependent branch of `amplitude_kpa` at `rate_ul_s`, its
    /// held-out error not measured.
    pub const fn rate(amplitude_kpa: f64, rate_ul_s: f64) -> Self {
        Self {
            amplitude_kpa,
            width_ul: 0.0,
            relax_per_s: 0.0,
            rate_ul_s,
            held_out_kpa: 0.0,
        }
    }
}

/// Why a hysteresis model is invalid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InvalidHysteresis;

impl<T: Real> Hysteresis<T> {
    /// The model, or `None` for none (neither a play nor a rate branch).
    pub fn model(&self) -> Option<Self> {
        let z = T::zero();
        (self.width_ul != z || self.rate_ul_s != z).then_some(*self)
    }

    /// The branch after the volume moved by `dv_ul` in `dt_s` from
    /// branch `s`.
    pub fn next(&self, s: T, dv_ul: T, dt_s: T) -> T {
        let [next, _] = self.next_interval([s, s], dv_ul, dt_s);
        next
    }

    /// Both ends of an interval of branches moved as [`Self::next`] moves
    /// one (the model's equation, once): monotone and non-expansive.
    pub fn next_interval(&self, [lo, hi]: [T; 2], dv_ul: T, dt_s: T) -> [T; 2] {
        let (zero, one) = (T::zero(), T::one());
        if self.rate_ul_s > zero {
            // At rest 0, whatever the time between readings.
            let s = if dv_ul == zero {
                zero
            } else {
                (dv_ul / (dt_s * self.rate_ul_s)).hyperbolic_tangent()
            };
            [s, s]
        } else if dv_ul == zero {
            if self.relax_per_s > zero {
                let decay = (-(self.relax_per_s * dt_s)).exponential();
                let settled = T::of(SETTLED);
                let settle = |s: T| {
                    let s = s * decay;
                    if s < settled && s > -settled { zero } else { s }
                };
                [settle(lo), settle(hi)]
            } else {
                [lo, hi]
            }
        } else {
            let travel = (one + one) * dv_ul / self.width_ul;
            [
                (lo + travel).clamp(-one, one),
                (hi + travel).clamp(-one, one),
            ]
        }
    }

    /// `P_int`'s offset from the mid-curve on branch `s` (kPa).
    pub fn offset_kpa(&self, s: T) -> T {
        self.amplitude_kpa * s
    }

    /// All zero (none), or finite and non-negative and either a play
    /// (`width_ul > 0`, `rate_ul_s = 0`) or rate-dependent (`rate_ul_s > 0`,
    /// `width_ul = 0`, `relax_per_s = 0`).
    pub fn validate(&self) -> Result<(), InvalidHysteresis> {
        let z = T::zero();
        let values = [
            self.amplitude_kpa,
            self.width_ul,
            self.relax_per_s,
            self.rate_ul_s,
            self.held_out_kpa,
        ];
        let finite = values.iter().all(|x| x.is_finite() && *x >= z);
        let play = self.width_ul > z && self.rate_ul_s == z;
        let rate = self.rate_ul_s > z && self.width_ul == z && self.relax_per_s == z;
        if finite && (play || rate) || values.iter().all(|x| *x == z) {
            Ok(())
        } else {
            Err(InvalidHysteresis)
        }
    }

    /// Converts to another scalar type.
    pub fn cast<U: Real>(&self) -> Hysteresis<U> {
        let c = |x: T| U::of(x.to_f64());
        Hysteresis {
            amplitude_kpa: c(self.amplitude_kpa),
            width_ul: c(self.width_ul),
            relax_per_s: c(self.relax_per_s),
            rate_ul_s: c(self.rate_ul_s),
            held_out_kpa: c(self.held_out_kpa),
        }
    }
}

/// Per actuator, the interval `[s_lo, s_hi]` its branch is known to lie in
/// (see the module's doc): `[−1, 1]` at first and wherever a volume went
/// missing; `[0, 0]` for an actuator without a model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Real")]
pub struct Branch<T: Real> {
    lo: [T; MAX_ACTUATORS],
    hi: [T; MAX_ACTUATORS],
}

impl<T: Real> Default for Branch<T> {
    fn default() -> Self {
        Self {
            lo: [-T::one(); MAX_ACTUATORS],
            hi: [T::one(); MAX_ACTUATORS],
        }
    }
}

impl<T: Real> Branch<T> {
    /// Takes the next reading's volumes, `elapsed_us` after the reading
    /// whose volumes were `last_ul` (NaN: none). A volume missing now or
    /// then, or a rate branch moved in no time, leaves its branch unknown.
    pub fn update(
        &mut self,
        calibration: &Calibration<T>,
        last_ul: &[T; MAX_ACTUATORS],
        volumes_ul: &[T; MAX_ACTUATORS],
        elapsed_us: u32,
    ) {
        let (zero, one) = (T::zero(), T::one());
        let dt_s = T::of_u32(elapsed_us) * T::of(1e-6);
        let ends = self.lo.iter_mut().zip(self.hi.iter_mut());
        let volumes = last_ul.iter().zip(volumes_ul);
        for ((a, (lo, hi)), (&last, &v)) in calibration.actuators.iter().zip(ends).zip(volumes) {
            let Some(m) = a.hysteresis.model() else {
                (*lo, *hi) = (zero, zero);
                continue;
            };
            let dv_ul = v - last;
            if !dv_ul.is_finite() || (m.rate_ul_s > zero && dv_ul != zero && !(dt_s > zero)) {
                (*lo, *hi) = (-one, one);
                continue;
            }
            [*lo, *hi] = m.next_interval([*lo, *hi], dv_ul, dt_s);
        }
    }

    /// Actuator `i`'s interval `[s_lo, s_hi]`.
    pub fn interval(&self, i: usize) -> [T; 2] {
        match (self.lo.get(i), self.hi.get(i)) {
            (Some(&lo), Some(&hi)) => [lo, hi],
            _ => [-T::one(), T::one()],
        }
    }

    /// Converts to another scalar type.
    pub fn cast<U: Real>(&self) -> Branch<U> {
        let c = |x: &T| U::of(x.to_f64());
        Branch {
            lo: self.lo.each_ref().map(c),
            hi: self.hi.each_ref().map(c),
        }
    }

    /// Every one of the first `n` actuators' branches known (one point).
    pub fn settled(&self, n: usize) -> bool {
        self.lo
            .iter()
            .zip(&self.hi)
            .take(n)
            .all(|(lo, hi)| lo == hi)
    }
}

/// `h` as [`crate::Actuator`] writes it: to a binary format (the device's
/// postcard blob, positional) always; to a human-readable one (the TOML
/// file) only where it is a model, so that a file without one has no
/// table, as files from before hysteresis models.
pub fn serialize_for_format<T: Real, S: Serializer>(
    h: &Hysteresis<T>,
    serializer: S,
) -> Result<S::Ok, S::Error> {
    if serializer.is_human_readable() {
        h.model().serialize(serializer)
    } else {
        h.serialize(serializer)
    }
}

/// Reads what [`serialize_for_format`] writes: a human-readable format's
/// absent (none) or present model, a binary one's four numbers.
pub fn deserialize_for_format<'de, T: Real, D: Deserializer<'de>>(
    deserializer: D,
) -> Result<Hysteresis<T>, D::Error> {
    if deserializer.is_human_readable() {
        Ok(Option::<Hysteresis<T>>::deserialize(deserializer)?.unwrap_or_default())
    } else {
        Hysteresis::deserialize(deserializer)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn play(relax_per_s: f64) -> Hysteresis<f64> {
        Hysteresis::play(0.3, 40.0, relax_per_s)
    }

    #[test]
    fn a_play_crosses_its_loop_in_its_width_and_relaxes_at_rest() {
        let p = play(1.0);
        let mut s = -1.0;
        for _ in 0..10 {
            s = p.next(s, 2.0, 0.01);
        }
        assert!((s - 0.0).abs() < 1e-12, "half way after 20 of 40 µL: {s}");
        for _ in 0..20 {
            s = p.next(s, 2.0, 0.01);
        }
        assert_eq!(s, 1.0);
        assert_eq!(p.offset_kpa(s), 0.3);
        let rested = p.next(s, 0.0, 1.0);
        assert!((rested - (-1.0f64).exp()).abs() < 1e-12);
        assert_eq!(play(0.0).next(s, 0.0, 1.0), 1.0, "a lingering play stays");
    }

    #[test]
    fn a_rate_branch_follows_the_speed_only() {
        let r = Hysteresis::rate(0.2, 60.0);
        assert!((r.next(1.0, 0.6, 0.01) - 1.0f64.tanh()).abs() < 1e-12);
        assert_eq!(r.next(1.0, 0.0, 0.01), 0.0);
        assert!(r.validate().is_ok());
    }

    #[test]
    fn validation_refuses_a_mixed_or_negative_model() {
        assert!(play(0.5).validate().is_ok());
        let mixed = Hysteresis {
            rate_ul_s: 1.0,
            ..play(0.0)
        };
        assert!(mixed.validate().is_err());
        let negative = Hysteresis {
            amplitude_kpa: -0.1,
            ..play(0.0)
        };
        assert!(negative.validate().is_err());
        let nan = Hysteresis {
            relax_per_s: f64::NAN,
            ..play(0.0)
        };
        assert!(nan.validate().is_err());
        let none = Hysteresis::<f64>::default();
        assert!(none.validate().is_ok());
        assert!(none.model().is_none());
        assert_eq!(play(0.5).model(), Some(play(0.5)));
    }
}

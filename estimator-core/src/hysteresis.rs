//! A membrane's hysteresis: how far its `P_int` reads off the mid-curve
//! the calibration fits, by the branch it is on (learnt from the
//! free-inflation sweeps by [`crate::fit`]).
//!
//! The branch `s ∈ [−1, 1]` (+1 inflating, −1 deflating) of a play, a
//! Prandtl–Ishlinskii operator over the volume's travel: it follows the
//! travel, across the loop in `width_ul`, and at rest relaxes towards the
//! mid-curve at `relax_per_s` (0: it lingers). Or, rate-dependent, the
//! branch is `tanh(dV/dt / rate_ul_s)`: only while the volume moves. The
//! offset is `amplitude_kpa · s` either way.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::Real;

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
        let one = T::one();
        if self.rate_ul_s > T::zero() {
            let rate = dv_ul / (dt_s * self.rate_ul_s);
            T::of(libm::tanh(rate.to_f64()))
        } else if dv_ul == T::zero() {
            if self.relax_per_s > T::zero() {
                s * T::of(libm::exp(-(self.relax_per_s * dt_s).to_f64()))
            } else {
                s
            }
        } else {
            (s + (one + one) * dv_ul / self.width_ul).clamp(-one, one)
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
        }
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
        Hysteresis {
            amplitude_kpa: 0.3,
            width_ul: 40.0,
            relax_per_s,
            rate_ul_s: 0.0,
        }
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
        let r = Hysteresis {
            amplitude_kpa: 0.2,
            width_ul: 0.0,
            relax_per_s: 0.0,
            rate_ul_s: 60.0,
        };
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

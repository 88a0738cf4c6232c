//! The scalar the estimator computes in.
//!
//! The device runs `f32` (single-precision FPU operations, half the memory);
//! the host can run the very same code in `f64` as a reference.

use nalgebra::RealField;
use serde::{Serialize, de::DeserializeOwned};

/// A floating-point scalar: `f32` on the device, `f64` as the reference.
pub trait Real: RealField + Copy + Default + Serialize + DeserializeOwned + 'static {
    /// Converts from `f64`, rounding to nearest.
    fn of(x: f64) -> Self;
    /// Widens to `f64`.
    fn to_f64(self) -> f64;
    /// Not-a-number: the value of every quantity that could not be computed.
    fn nan() -> Self;
}

impl Real for f32 {
    fn of(x: f64) -> Self {
        x as f32
    }
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn nan() -> Self {
        f32::NAN
    }
}

impl Real for f64 {
    fn of(x: f64) -> Self {
        x
    }
    fn to_f64(self) -> f64 {
        self
    }
    fn nan() -> Self {
        f64::NAN
    }
}

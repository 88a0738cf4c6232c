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
    /// Converts from `u32`, rounding to nearest (one instruction in
    /// `f32`, where `of` would go through `f64` in software).
    fn of_u32(x: u32) -> Self;
    /// Widens to `f64`.
    fn to_f64(self) -> f64;
    /// Not-a-number: the value of every quantity that could not be computed.
    fn nan() -> Self;
    /// The square root, correctly rounded as IEEE 754 requires: the FPU's
    /// own instruction where the device has one, else libm's. Both round
    /// correctly, so the bits are the same on the host and the device; on
    /// the Cortex-M7 the instruction is one of libm's sixty.
    fn root(self) -> Self;
    /// `eˣ` in this precision (libm's, the same bits on the host and the
    /// device): `f32` never takes the `f64` path, which the Cortex-M7's
    /// single-precision FPU runs in software, hundreds of instructions.
    fn exponential(self) -> Self;
    /// `tanh x` in this precision, as [`Real::exponential`] (in `f32`
    /// to a few units in the last place of 1, not of `tanh x`).
    fn hyperbolic_tangent(self) -> Self;
}

impl Real for f32 {
    #[inline]
    fn of(x: f64) -> Self {
        x as f32
    }
    #[inline]
    fn of_u32(x: u32) -> Self {
        x as f32
    }
    #[inline]
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    #[inline]
    fn nan() -> Self {
        f32::NAN
    }
    #[inline]
    fn root(self) -> Self {
        sqrt_f32(self)
    }
    fn exponential(self) -> Self {
        libm::expf(self)
    }
    fn hyperbolic_tangent(self) -> Self {
        // `1 − 2 / (e²ˣ + 1)`: through `expf`, which the step links anyway
        // (`tanhf` would bring `expm1f`, some 600 bytes of flash); within
        // a few ulp of 1 in absolute terms, and ±1 at the extremes.
        let e = libm::expf(self + self);
        1.0 - 2.0 / (e + 1.0)
    }
}

/// `VSQRT.F32`: every hard-float ARM target has an FPU that has it.
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
#[inline]
fn sqrt_f32(x: f32) -> f32 {
    let root: f32;
    // SAFETY: one FPU instruction from one register to another; it touches
    // no memory, no stack and no flags.
    unsafe {
        core::arch::asm!(
            "vsqrt.f32 {root}, {x}",
            root = lateout(sreg) root,
            x = in(sreg) x,
            options(pure, nomem, nostack, preserves_flags)
        );
    }
    root
}

#[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
#[inline]
fn sqrt_f32(x: f32) -> f32 {
    libm::sqrtf(x)
}

impl Real for f64 {
    #[inline]
    fn of(x: f64) -> Self {
        x
    }
    #[inline]
    fn of_u32(x: u32) -> Self {
        f64::from(x)
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline]
    fn nan() -> Self {
        f64::NAN
    }
    #[inline]
    fn root(self) -> Self {
        libm::sqrt(self)
    }
    fn exponential(self) -> Self {
        libm::exp(self)
    }
    fn hyperbolic_tangent(self) -> Self {
        libm::tanh(self)
    }
}

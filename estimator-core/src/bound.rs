//! Error bounds (INTERFACES.md §5.1): the calibration's measured errors
//! carried to first order through eqs. 4–9, analytically, every step.
//!
//! Per actuator `i` the force has a variance `σfᵢ²` (noise, `P_int`'s
//! offset at rest, `a`, the force fit's residual; see [`force_variance`])
//! and the stiffness a variance `σkᵢ²`. With `u = K⁻¹ H f` and
//! `K = H diag(k) Hᵀ`, `δu = K⁻¹ H (δf − δk ∘ q)`, `q = Hᵀ u`. Each
//! actuator has its own sensor and its own fits, so most of its error is
//! its own; but a membrane's lingering inflating branch is an offset at
//! rest that every actuator last inflated shows with the same sign: of
//! `σfᵢ²` a part `cᵢ²` is one shared offset (`cᵢ` signed alike, mN; see
//! [`ActuatorError::shared_mn`]), the rest independent. So
//!
//! ```text
//! Σu = Σᵢ sᵢ gᵢ gᵢᵀ + v vᵀ,   gᵢ = K⁻¹ hᵢ,   sᵢ = σfᵢ² − cᵢ² + qᵢ² σkᵢ²,
//! v = Σᵢ cᵢ gᵢ
//! ```
//!
//! On a symmetric robot the shared offset largely cancels in `H f`, which
//! `v` carries and independent terms would not (they would widen the bound
//! by what cancels).
//!
//! The tip vector `t = T u` has `Σt = T Σu Tᵀ`. The bound on `|t|` at
//! `z` standard deviations (see [`TipSpread::bound`]) spreads the error along `t`
//! (one-sided) and across it (which can only lengthen `t`).

use nalgebra::Vector4;

use crate::{Real, ldlt::Ldlt4};

/// The one-sided 95 % normal quantile: `tip_bound_mm`'s confidence.
pub const TIP_BOUND_Z: f64 = 1.644_853_626_951_472_2;

/// The variance (mN²) of an actuator's force, from that of `f_raw`.
///
/// In contact the force is `f_raw`, its variance `f_raw`'s. Out of contact
/// the force is set to 0 but the membrane may still press lightly: the
/// true force is about `max(0, f_raw + e)`, `e ~ N(0, σ²)`, whose mean
/// square about 0 is `f₊² + σ² h(f/σ)`, with `h` rising from 0 (far below
/// zero: surely free) through ½ (at zero) to 1 (far above: a light contact
/// under the threshold, missed). Taken as `h = 1` above zero and
/// `h = max(0, 1 − y/4)`, `y = f²/σ²`, below: continuous, never below the
/// exact value but from −2σ down, where that is under 1 % of σ², and no
/// division (on the device every instruction of the step counts). A force
/// declared in contact just above the threshold may also be a free
/// membrane reading noise; the threshold (the noise floor) makes that
/// rare, and no term is added for it.
#[inline]
pub fn force_variance<T: Real>(contact: bool, f_raw_mn: T, raw_variance: T) -> T {
    if contact {
        return raw_variance;
    }
    let f2 = f_raw_mn * f_raw_mn;
    if f_raw_mn > T::zero() {
        return f2 + raw_variance;
    }
    let below = raw_variance - f2 * T::of(0.25);
    if below > T::zero() { below } else { T::zero() }
}

/// What one actuator brings to the bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorError<T: Real> {
    /// Variance of its force (mN²).
    pub force_mn2: T,
    /// The part of `force_mn2` that is the pressure sensor's white noise,
    /// which averages out over rows (mN²; [`crate::filter`]).
    pub noise_mn2: T,
    /// Variance of its stiffness ((N/mm)²).
    pub stiffness: T,
    /// The part of its force's deviation that is an offset shared with the
    /// other actuators, with the same sign (mN; `shared_mn² ≤ force_mn2`).
    pub shared_mn: T,
}

impl<T: Real> ActuatorError<T> {
    /// The variance of its force's own part (mN²), never below 0.
    #[inline]
    fn own_mn2(&self) -> T {
        let own = self.force_mn2 - self.shared_mn * self.shared_mn;
        if own > T::zero() { own } else { T::zero() }
    }
}

/// Variances of `w = H f`: `[fx mN², fy mN², tx (mN·mm)², ty (mN·mm)²]`.
#[inline]
pub fn wrench_variance<T: Real>(rows: &[Vector4<T>], errors: &[ActuatorError<T>]) -> Vector4<T> {
    let (mut v, mut shared) = (Vector4::zeros(), Vector4::zeros());
    for (h, e) in rows.iter().zip(errors) {
        v += h.component_mul(h) * e.own_mn2();
        shared += h * e.shared_mn;
    }
    v + shared.component_mul(&shared)
}

/// Variances carried from the actuators to the deflection and the tip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread<T: Real> {
    /// Variances of `u` (mm², rad²).
    pub deflection: Vector4<T>,
    /// The tip vector's covariance `[xx, xy, yy]` (mm²).
    pub tip: [T; 3],
    /// The part of `tip` from the forces' white noise (mm²).
    pub tip_noise: [T; 3],
}

/// Carries the actuators' errors through `u = K⁻¹ H f` at the solved `u`;
/// `in_k` has bit `i` set where actuator `i + 1`'s stiffness is in `K`
/// (only those bring their stiffness's error).
#[inline(always)]
pub fn spread<T: Real>(
    rows: &[Vector4<T>],
    ldlt: &Ldlt4<T>,
    u: &Vector4<T>,
    errors: &[ActuatorError<T>],
    in_k: u8,
    lever_mm: T,
) -> Spread<T> {
    let (milli, micro) = (T::of(1e-3), T::of(1e-6));
    let mut deflection = Vector4::zeros();
    let mut tip = [T::zero(); 3];
    // The tip's projections, for the noise's part after the loop (kept
    // apart, the loop's accumulators fit the M7's registers).
    let mut projected = [(T::zero(), T::zero()); crate::MAX_ACTUATORS];
    // The shared offset's deflection, `v = Σᵢ cᵢ gᵢ` (N in, mm and rad out).
    let mut shared = Vector4::zeros();
    for (i, ((h, e), t)) in rows.iter().zip(errors).zip(&mut projected).enumerate() {
        // N²: the force's own error and the stiffness's through δK u.
        let mut s = e.own_mn2() * micro;
        if in_k & (1 << i) != 0 {
            let q = h.dot(u);
            s += e.stiffness * q * q;
        }
        let g = ldlt.solve(h);
        deflection += g.component_mul(&g) * s;
        let (tx, ty) = (g[0] + lever_mm * g[3], g[1] - lever_mm * g[2]);
        tip[0] += s * tx * tx;
        tip[1] += s * tx * ty;
        tip[2] += s * ty * ty;
        *t = (tx, ty);
        shared += g * (e.shared_mn * milli);
    }
    let mut tip_noise = [T::zero(); 3];
    for (e, &(tx, ty)) in errors.iter().zip(&projected) {
        let n = e.noise_mn2 * micro;
        tip_noise[0] += n * tx * tx;
        tip_noise[1] += n * tx * ty;
        tip_noise[2] += n * ty * ty;
    }
    // The shared offset, one rank-one term: `v vᵀ`, and `T v (T v)ᵀ`.
    deflection += shared.component_mul(&shared);
    let (tx, ty) = (
        shared[0] + lever_mm * shared[3],
        shared[1] - lever_mm * shared[2],
    );
    tip[0] += tx * tx;
    tip[1] += tx * ty;
    tip[2] += ty * ty;
    Spread {
        deflection,
        tip,
        tip_noise,
    }
}

/// The tip's bounds for the tip vector `t` with covariance `[xx, xy, yy]`
/// (see [`TipSpread::bound`]).
#[inline]
pub fn tip_spread<T: Real>(t: [T; 2], cov: [T; 3]) -> TipSpread<T> {
    let [along, across] = tip_deviations(t, cov);
    TipSpread {
        base_mm: (t[0] * t[0] + t[1] * t[1] + across).root(),
        along_mm: along.root(),
    }
}

/// What a bound on `|t|` at any confidence takes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipSpread<T: Real> {
    /// `√(|t|² + σ⊥²)` (mm).
    pub base_mm: T,
    /// `σ∥` (mm).
    pub along_mm: T,
}

impl<T: Real> TipSpread<T> {
    /// The bound at `z` standard deviations: `√(|t|² + σ⊥²) + z σ∥`, with
    /// `σ∥` the deviation along `t` and `σ⊥` across it. Along `t` the
    /// error moves `|t|` one-for-one; across it, it lengthens `|t|` to
    /// `√(|t|² + e⊥²)` on average, which also gives the right spread near
    /// `t = 0`, where `|t|` cannot go below zero.
    #[inline]
    pub fn bound(&self, z: T) -> T {
        self.base_mm + z * self.along_mm
    }
}

/// Variances along and across the tip vector `t` whose covariance is
/// `[xx, xy, yy]`: `[σ∥², σ⊥²]` (the major and minor axes when `t = 0`).
#[inline]
pub fn tip_deviations<T: Real>(t: [T; 2], [xx, xy, yy]: [T; 3]) -> [T; 2] {
    let r2 = t[0] * t[0] + t[1] * t[1];
    let trace = xx + yy;
    let along = if r2 > T::zero() {
        (t[0] * t[0] * xx + T::of(2.0) * t[0] * t[1] * xy + t[1] * t[1] * yy) / r2
    } else {
        let half = (xx - yy) * T::of(0.5);
        trace * T::of(0.5) + (half * half + xy * xy).root()
    };
    // Rounding must not make a variance negative; NaN stays NaN.
    let clamp = |x: T| if x < T::zero() { T::zero() } else { x };
    [clamp(along), clamp(trace - along)]
}

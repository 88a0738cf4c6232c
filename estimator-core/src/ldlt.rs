//! `K = L D Lᵀ` for the 4×4 task-space stiffness, solved without square roots.
//!
//! Cholesky would need four `sqrt` calls per step, and stable Rust has no
//! hardware square root in `core`: on the Cortex-M7 libm's software `sqrt`
//! costs about a third of the whole step. nalgebra's `UDU` has no solve, so
//! these few lines are ours.

use nalgebra::{Matrix4, Vector4};

use crate::Real;

/// A factorisation `A = L D Lᵀ` of a symmetric positive definite 4×4 matrix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ldlt4<T: Real> {
    /// Unit lower-triangular factor (the diagonal is implied).
    l: Matrix4<T>,
    d: Vector4<T>,
}

impl<T: Real> Ldlt4<T> {
    /// Factors `a`; `None` unless every pivot is finite and positive relative
    /// to its diagonal entry, i.e. unless `a` is numerically positive definite.
    pub fn factor(a: &Matrix4<T>) -> Option<Self> {
        let tol = T::default_epsilon() * T::of(16.0);
        let mut l = Matrix4::zeros();
        let mut d = Vector4::zeros();
        for j in 0..4 {
            let ajj = a[(j, j)];
            let mut dj = ajj;
            for k in 0..j {
                dj -= l[(j, k)] * l[(j, k)] * d[k];
            }
            // Written so that NaN fails too.
            if !(ajj.is_finite() && dj.is_finite() && dj > tol * ajj) {
                return None;
            }
            d[j] = dj;
            for i in (j + 1)..4 {
                let mut s = a[(i, j)];
                for k in 0..j {
                    s -= l[(i, k)] * l[(j, k)] * d[k];
                }
                l[(i, j)] = s / dj;
            }
        }
        Some(Self { l, d })
    }

    /// Solves `A x = b`.
    #[inline]
    pub fn solve(&self, b: &Vector4<T>) -> Vector4<T> {
        let mut x = *b;
        for i in 0..4 {
            for k in 0..i {
                x[i] = x[i] - self.l[(i, k)] * x[k];
            }
        }
        for i in 0..4 {
            x[i] /= self.d[i];
        }
        for i in (0..4).rev() {
            for k in (i + 1)..4 {
                x[i] = x[i] - self.l[(k, i)] * x[k];
            }
        }
        x
    }

    /// The diagonal of `A⁻¹`: `(A⁻¹)ᵢᵢ = Σⱼ (L⁻¹)ⱼᵢ² / dⱼ`.
    #[inline(always)]
    pub fn inverse_diagonal(&self) -> Vector4<T> {
        // M = L⁻¹, unit lower triangular, by forward substitution.
        let mut m = Matrix4::identity();
        for i in 1..4 {
            for c in 0..i {
                let mut s = T::zero();
                for k in c..i {
                    s -= self.l[(i, k)] * m[(k, c)];
                }
                m[(i, c)] = s;
            }
        }
        let mut out = Vector4::zeros();
        for i in 0..4 {
            for j in i..4 {
                out[i] += m[(j, i)] * m[(j, i)] / self.d[j];
            }
        }
        out
    }

    /// An upper bound on the 2-norm condition number of `A` after symmetric
    /// diagonal scaling to unit diagonal (so that it does not depend on mixing
    /// mm and rad): `n · Σᵢ aᵢᵢ (A⁻¹)ᵢᵢ ≥ λmax/λmin` of the scaled matrix.
    /// Equal to 16 for a diagonal matrix, at most 16× the true condition number.
    /// Inlined: called apart, the step copies each factorisation it checks.
    #[inline(always)]
    pub fn condition_bound(&self, a: &Matrix4<T>) -> T {
        let inv = self.inverse_diagonal();
        let trace: T = (0..4).fold(T::zero(), |s, i| s + a[(i, i)] * inv[i]);
        T::of(4.0) * trace
    }
}

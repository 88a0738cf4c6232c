//! The actuation matrix `H` (paper eqs. 1–3, 6, 8) from each actuator's angle
//! and axial offset, so that another robot is another geometry, not other code.

use heapless::Vec;
use nalgebra::{Matrix4, Vector4};

use crate::{MAX_ACTUATORS, Real, ldlt::Ldlt4};

/// Actuator angles of the paper's robot, in degrees (docs/interfaces.md "Frames and signs").
pub const PAPER_PHI_DEG: [f64; 6] = [90.0, 210.0, 330.0, 270.0, 30.0, 150.0];
/// Actuator axial offsets of the paper's robot, `±r` with `r = 3.5 mm`.
pub const PAPER_Z_MM: [f64; 6] = [3.5, 3.5, 3.5, -3.5, -3.5, -3.5];

/// Why a geometry cannot be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GeometryError {
    /// No actuators, more than [`MAX_ACTUATORS`], or angle and offset lists of unequal length.
    Count,
    /// An angle or offset that is NaN or infinite (actuator index, 0-based).
    NonFinite(usize),
}

/// The rows of `Hᵀ`: row `i` is `[cos φᵢ, sin φᵢ, −zᵢ sin φᵢ, zᵢ cos φᵢ]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Geometry<T: Real> {
    rows: Vec<Vector4<T>, MAX_ACTUATORS>,
}

impl<T: Real> Geometry<T> {
    /// The paper's six-actuator robot.
    pub fn paper() -> Self {
        let phi = PAPER_PHI_DEG.map(T::of);
        let z = PAPER_Z_MM.map(T::of);
        match Self::new(&phi, &z) {
            Ok(g) => g,
            // The constants above are finite and six long.
            Err(_) => unreachable!(),
        }
    }

    /// Builds `H` from actuator angles (degrees, in the x-y plane) and axial
    /// offsets (mm, positive distal).
    pub fn new(phi_deg: &[T], z_mm: &[T]) -> Result<Self, GeometryError> {
        if phi_deg.is_empty() || phi_deg.len() != z_mm.len() || phi_deg.len() > MAX_ACTUATORS {
            return Err(GeometryError::Count);
        }
        let mut rows = Vec::new();
        for (i, (&phi, &z)) in phi_deg.iter().zip(z_mm).enumerate() {
            if !phi.is_finite() || !z.is_finite() {
                return Err(GeometryError::NonFinite(i));
            }
            let (s, c) = (phi * T::pi() / T::of(180.0)).sin_cos();
            // Capacity was checked above.
            let _ = rows.push(Vector4::new(c, s, -z * s, z * c));
        }
        Ok(Self { rows })
    }

    /// Number of actuators.
    #[inline]
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Always false: a geometry has at least one actuator.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// Row `i` of `Hᵀ` (column `i` of `H`), 0-based.
    pub fn row(&self, i: usize) -> Option<Vector4<T>> {
        self.rows.get(i).copied()
    }

    /// The rows of `Hᵀ`.
    #[inline]
    pub fn rows(&self) -> &[Vector4<T>] {
        &self.rows
    }

    /// `w = H f` (eq. 5): forces in mN give `[fx mN, fy mN, tx mN·mm, ty mN·mm]`.
    #[inline]
    pub fn wrench(&self, forces: &[T]) -> Vector4<T> {
        self.rows
            .iter()
            .zip(forces)
            .fold(Vector4::zeros(), |w, (h, &f)| w + h * f)
    }

    /// `K = H diag(k) Hᵀ` (eq. 8). Symmetric: the lower triangle is summed
    /// and mirrored, which saves the step a third of this work.
    pub fn stiffness(&self, k: &[T]) -> Matrix4<T> {
        let mut m = Matrix4::zeros();
        for (h, &ki) in self.rows.iter().zip(k) {
            let kh = h * ki;
            for c in 0..4 {
                for r in c..4 {
                    m[(r, c)] += kh[r] * h[c];
                }
            }
        }
        m.fill_upper_triangle_with_lower_triangle();
        m
    }

    /// `q = Hᵀ u` (eq. 2): each actuator's displacement along its axis.
    pub fn actuator_displacements(&self, u: &Vector4<T>) -> Vec<T, MAX_ACTUATORS> {
        self.rows.iter().map(|h| h.dot(u)).collect()
    }

    /// `f = H⁺ w` (eq. 6), the minimum-norm actuator forces that carry `w`,
    /// as `Hᵀ (H Hᵀ)⁻¹ w`; `None` when `H` does not have full row rank.
    pub fn min_norm_forces(&self, w: &Vector4<T>) -> Option<Vec<T, MAX_ACTUATORS>> {
        let ones = [T::one(); MAX_ACTUATORS];
        let gram = Ldlt4::factor(&self.stiffness(&ones))?;
        let y = gram.solve(w);
        Some(self.actuator_displacements(&y))
    }
}

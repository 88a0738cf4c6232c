//! A function of volume: a piecewise cubic Hermite curve, held constant
//! beyond its end knots.
//!
//! One representation serves every model the calibration needs: the paper's
//! cubic polynomial (two knots), a least-squares spline (many knots), a
//! shape-preserving interpolant through measured levels. Values and slopes
//! at knots are what a person reading the file can check.

use heapless::Vec;
use serde::{Deserialize, Serialize};

use crate::Real;

/// Most segments a curve may have.
pub const MAX_SEGMENTS: usize = 16;
/// Most knots a curve may have.
pub const MAX_KNOTS: usize = MAX_SEGMENTS + 1;

/// Why a curve is not usable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CurveError {
    /// No knots, or knot, value and slope lists of different lengths.
    Shape,
    /// A knot, value or slope that is NaN or infinite.
    NonFinite,
    /// Knots that are not strictly increasing.
    Unordered,
}

/// `y(x)`, cubic between knots with the given values and slopes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Real")]
pub struct Curve<T: Real> {
    /// Knot positions (µL), strictly increasing.
    pub knots: Vec<T, MAX_KNOTS>,
    /// Values at the knots.
    pub values: Vec<T, MAX_KNOTS>,
    /// Slopes dy/dx at the knots.
    pub slopes: Vec<T, MAX_KNOTS>,
}

impl<T: Real> Curve<T> {
    /// A curve equal to `value` everywhere.
    pub fn constant(at: T, value: T) -> Self {
        let one = |x: T| Vec::from_iter(core::iter::once(x));
        Self {
            knots: one(at),
            values: one(value),
            slopes: one(T::zero()),
        }
    }

    /// Checks the invariants that [`Curve::eval`] relies on for meaning.
    pub fn validate(&self) -> Result<(), CurveError> {
        let n = self.knots.len();
        if n == 0 || self.values.len() != n || self.slopes.len() != n {
            return Err(CurveError::Shape);
        }
        let all = self.knots.iter().chain(&self.values).chain(&self.slopes);
        if !all.into_iter().all(|x| x.is_finite()) {
            return Err(CurveError::NonFinite);
        }
        if self.knots.windows(2).any(|w| !(w[0] < w[1])) {
            return Err(CurveError::Unordered);
        }
        Ok(())
    }

    /// `y(x)`; the end values beyond the end knots; NaN for a NaN `x` or an
    /// empty curve. Never panics.
    ///
    /// A linear scan: curves have at most 17 knots, and walking the three
    /// lists together needs no bounds checks (this is the step's hot path).
    #[inline]
    pub fn eval(&self, x: T) -> T {
        let mut knots = self.knots.iter().zip(self.values.iter().zip(&self.slopes));
        let Some((&xa, (&ya, &ma))) = knots.next() else {
            return T::nan();
        };
        if !(x > xa) {
            // Either at or before the first knot, or NaN.
            return if x <= xa { ya } else { T::nan() };
        }
        let (mut xa, mut ya, mut ma) = (xa, ya, ma);
        for (&xb, (&yb, &mb)) in knots {
            if x < xb {
                return hermite(xa, xb, ya, yb, ma, mb, x);
            }
            (xa, ya, ma) = (xb, yb, mb);
        }
        ya
    }

    /// The smallest and largest value over `[lo, hi]`, sampled at the knots
    /// and 16 points per segment (a check, not a hot path).
    pub fn range_over(&self, lo: T, hi: T) -> (T, T) {
        let mut min = self.eval(lo);
        let mut max = min;
        let mut visit = |x: T| {
            if x >= lo && x <= hi {
                let y = self.eval(x);
                min = min.min(y);
                max = max.max(y);
            }
        };
        visit(hi);
        for w in self.knots.windows(2) {
            for s in 0..16 {
                visit(w[0] + (w[1] - w[0]) * T::of(f64::from(s) / 16.0));
            }
        }
        if let Some(&last) = self.knots.last() {
            visit(last);
        }
        (min, max)
    }

    /// Shape-preserving (Fritsch–Carlson, PCHIP) interpolation through
    /// points with strictly increasing `x`: no overshoot between measured
    /// levels, exact at them. One point gives a constant.
    pub fn pchip(x: &[T], y: &[T]) -> Result<Self, CurveError> {
        let n = x.len();
        if n == 0 || n != y.len() || n > MAX_KNOTS {
            return Err(CurveError::Shape);
        }
        let mut slopes: Vec<T, MAX_KNOTS> = Vec::new();
        let secant = |i: usize| (y[i + 1] - y[i]) / (x[i + 1] - x[i]);
        for i in 0..n {
            let m = if n == 1 {
                T::zero()
            } else if i == 0 || i == n - 1 {
                // One-sided three-point end slope, limited to keep monotone.
                end_slope(x, y, i == 0)
            } else {
                let (d0, d1) = (secant(i - 1), secant(i));
                if d0 * d1 <= T::zero() {
                    T::zero()
                } else {
                    let (h0, h1) = (x[i] - x[i - 1], x[i + 1] - x[i]);
                    let (w0, w1) = (T::of(2.0) * h1 + h0, h1 + T::of(2.0) * h0);
                    (w0 + w1) / (w0 / d0 + w1 / d1)
                }
            };
            let _ = slopes.push(m);
        }
        let curve = Self {
            knots: Vec::from_slice(x).map_err(|_| CurveError::Shape)?,
            values: Vec::from_slice(y).map_err(|_| CurveError::Shape)?,
            slopes,
        };
        curve.validate()?;
        Ok(curve)
    }

    /// Converts to another scalar type.
    pub fn cast<U: Real>(&self) -> Curve<U> {
        let conv = |v: &Vec<T, MAX_KNOTS>| v.iter().map(|x| U::of(x.to_f64())).collect();
        Curve {
            knots: conv(&self.knots),
            values: conv(&self.values),
            slopes: conv(&self.slopes),
        }
    }
}

/// Cubic Hermite interpolation on `[xa, xb]`.
#[inline]
fn hermite<T: Real>(xa: T, xb: T, ya: T, yb: T, ma: T, mb: T, x: T) -> T {
    let h = xb - xa;
    let t = (x - xa) / h;
    // y = ya + t (h ma) + t² (3Δ − 2 h ma − h mb) + t³ (h ma + h mb − 2Δ)
    let dy = yb - ya;
    let (hma, hmb) = (h * ma, h * mb);
    let c2 = T::of(3.0) * dy - T::of(2.0) * hma - hmb;
    let c3 = hma + hmb - T::of(2.0) * dy;
    ya + t * (hma + t * (c2 + t * c3))
}

/// The PCHIP end slope (SciPy's rule): three-point estimate, zeroed if its
/// sign differs from the first secant, capped at three times it.
fn end_slope<T: Real>(x: &[T], y: &[T], start: bool) -> T {
    let n = x.len();
    let secant = |a: usize, b: usize| (y[b] - y[a]) / (x[b] - x[a]);
    if n == 2 {
        return secant(0, 1);
    }
    let (i0, i1, i2) = if start {
        (0, 1, 2)
    } else {
        (n - 1, n - 2, n - 3)
    };
    let (d0, d1) = (secant(i0, i1), secant(i1, i2));
    let (h0, h1) = ((x[i1] - x[i0]).abs(), (x[i2] - x[i1]).abs());
    let m = ((T::of(2.0) * h0 + h1) * d0 - h0 * d1) / (h0 + h1);
    if m * d0 <= T::zero() {
        T::zero()
    } else if d0 * d1 <= T::zero() && m.abs() > T::of(3.0) * d0.abs() {
        T::of(3.0) * d0
    } else {
        m
    }
}

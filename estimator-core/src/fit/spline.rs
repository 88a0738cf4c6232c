//! Least-squares cubic splines on uniform knots, by normal equations
//! accumulated one sample at a time (no sample buffer, no heap).

use nalgebra::{SMatrix, SVector};

use crate::curve::{Curve, MAX_SEGMENTS};

/// Most basis functions: a cubic B-spline on `s` segments has `s + 3`.
const MAX_BASIS: usize = MAX_SEGMENTS + 3;

/// The uniform cubic B-spline basis on the segment holding `x`: the index of
/// the first of the four non-zero functions, and their values.
fn basis(x0: f64, h: f64, segments: usize, x: f64) -> (usize, [f64; 4]) {
    let u = ((x - x0) / h).clamp(0.0, segments as f64);
    let j = (libm::floor(u) as usize).min(segments - 1);
    let t = u - j as f64;
    let s = 1.0 - t;
    let b = [
        s * s * s / 6.0,
        (3.0 * t * t * t - 6.0 * t * t + 4.0) / 6.0,
        (-3.0 * t * t * t + 3.0 * t * t + 3.0 * t + 1.0) / 6.0,
        t * t * t / 6.0,
    ];
    (j, b)
}

/// Normal equations of a least-squares cubic spline with `segments` equal
/// segments on `[x0, x1]`.
#[derive(Debug, Clone)]
pub struct SplineFit {
    segments: usize,
    x0: f64,
    h: f64,
    ata: SMatrix<f64, MAX_BASIS, MAX_BASIS>,
    aty: SVector<f64, MAX_BASIS>,
}

/// A fitted spline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spline {
    segments: usize,
    x0: f64,
    h: f64,
    coefficients: SVector<f64, MAX_BASIS>,
}

impl SplineFit {
    /// An empty fit; `None` unless `1 <= segments <= MAX_SEGMENTS` and `x0 < x1`.
    pub fn new(segments: usize, x0: f64, x1: f64) -> Option<Self> {
        let ok = (1..=MAX_SEGMENTS).contains(&segments) && x0.is_finite() && x1.is_finite();
        (ok && x0 < x1).then(|| Self {
            segments,
            x0,
            h: (x1 - x0) / segments as f64,
            ata: SMatrix::zeros(),
            aty: SVector::zeros(),
        })
    }

    /// Adds the sample `(x, y)` (x is clamped into the domain).
    pub fn add(&mut self, x: f64, y: f64) {
        let (j, b) = basis(self.x0, self.h, self.segments, x);
        for (r, &br) in b.iter().enumerate() {
            for (c, &bc) in b.iter().enumerate() {
                self.ata[(j + r, j + c)] += br * bc;
            }
            self.aty[j + r] += br * y;
        }
    }

    /// Solves for the coefficients. A tiny ridge keeps knots without data
    /// (a sweep that skips a range) solvable; `None` if it still fails.
    pub fn solve(&self) -> Option<Spline> {
        let m = self.segments + 3;
        let mut a = self.ata;
        let scale = (0..m).map(|i| a[(i, i)]).fold(0.0, f64::max).max(1.0);
        for i in 0..MAX_BASIS {
            a[(i, i)] += if i < m { 1e-12 * scale } else { 1.0 };
        }
        let coefficients = a.cholesky()?.solve(&self.aty);
        coefficients
            .iter()
            .all(|c| c.is_finite())
            .then_some(Spline {
                segments: self.segments,
                x0: self.x0,
                h: self.h,
                coefficients,
            })
    }
}

impl Spline {
    /// Number of segments.
    pub fn segments(&self) -> usize {
        self.segments
    }

    /// Value and slope at `x` (clamped into the domain).
    pub fn eval(&self, x: f64) -> (f64, f64) {
        let (j, b) = basis(self.x0, self.h, self.segments, x);
        let u = ((x - self.x0) / self.h).clamp(0.0, self.segments as f64);
        let t = u - j as f64;
        let s = 1.0 - t;
        let db = [
            -s * s / 2.0,
            (3.0 * t * t - 4.0 * t) / 2.0,
            (-3.0 * t * t + 2.0 * t + 1.0) / 2.0,
            t * t / 2.0,
        ];
        let c = |r: usize| self.coefficients[j + r];
        let value = (0..4).map(|r| c(r) * b[r]).sum();
        let slope = (0..4).map(|r| c(r) * db[r]).sum::<f64>() / self.h;
        (value, slope)
    }

    /// The same function as a Hermite [`Curve`], shifted by `offset`: exact,
    /// since a cubic spline is a cubic between its knots.
    pub fn to_curve(&self, offset: f64) -> Curve<f64> {
        let mut curve = Curve {
            knots: heapless::Vec::new(),
            values: heapless::Vec::new(),
            slopes: heapless::Vec::new(),
        };
        for i in 0..=self.segments {
            let x = self.x0 + self.h * i as f64;
            let (y, m) = self.eval(x);
            // At most MAX_SEGMENTS + 1 = MAX_KNOTS pushes.
            let _ = curve.knots.push(x);
            let _ = curve.values.push(y + offset);
            let _ = curve.slopes.push(m);
        }
        curve
    }
}

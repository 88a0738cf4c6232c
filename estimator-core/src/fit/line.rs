//! Straight-line least squares, accumulated one sample at a time, with
//! what the error model needs of it: intercept, residual and the slope's
//! variance, and the slope when `x` itself is noisy.

/// Sums for `y = slope·x + intercept`, taken about the first sample so that
/// large offsets (absolute pressures near 100 kPa) cancel before squaring.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LineFit {
    origin: Option<(f64, f64)>,
    n: f64,
    sx: f64,
    sy: f64,
    sxx: f64,
    sxy: f64,
    syy: f64,
}

/// A fitted line and how well the data determine it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    /// dy/dx.
    pub slope: f64,
    /// y at x = 0.
    pub intercept: f64,
    /// Variance of `slope` from the scatter (the sampling error).
    pub slope_variance: f64,
    /// Variance of `y − slope·x − intercept` per sample.
    pub residual_variance: f64,
    /// Variance of the (noise-free) `x` about its mean, per sample.
    pub spread_x: f64,
}

/// The most the errors-in-variables correction may raise a slope: beyond,
/// `x`'s noise is most of its spread and no line is determined.
const MAX_CORRECTION: f64 = 4.0;

impl LineFit {
    /// Adds the sample `(x, y)`.
    pub fn add(&mut self, x: f64, y: f64) {
        let (x0, y0) = *self.origin.get_or_insert((x, y));
        let (dx, dy) = (x - x0, y - y0);
        self.n += 1.0;
        self.sx += dx;
        self.sy += dy;
        self.sxx += dx * dx;
        self.sxy += dx * dy;
        self.syy += dy * dy;
    }

    /// Samples added.
    pub fn count(&self) -> usize {
        self.n as usize
    }

    /// The slope, or `None` with fewer than three samples or no spread in `x`.
    pub fn slope(&self) -> Option<f64> {
        self.line(0.0).map(|l| l.slope)
    }

    /// The line when `x` carries white noise of variance `x_noise_variance`
    /// and `y` white noise of its own: the method-of-moments slope
    /// `Sxy / (Sxx − n σx²)`, which undoes the flattening that noise in `x`
    /// gives plain least squares, with its large-sample variance (Fuller,
    /// *Measurement Error Models*, 1987, §1.2). 0 is plain least squares.
    /// `None` with fewer than three samples or no spread in `x`.
    pub fn line(&self, x_noise_variance: f64) -> Option<Line> {
        let n = self.n;
        let sxx = self.sxx - self.sx * self.sx / n;
        let sxy = self.sxy - self.sx * self.sy / n;
        let syy = self.syy - self.sy * self.sy / n;
        let scale = self.sxx.max(f64::MIN_POSITIVE);
        if !(n >= 3.0 && sxx > 1e-12 * scale) {
            return None;
        }
        let measured = sxx / (n - 1.0);
        let sigma_uu = x_noise_variance.max(0.0);
        let spread_x = (measured - sigma_uu).max(measured / MAX_CORRECTION);
        let slope = sxy / ((n - 1.0) * spread_x);
        let (x0, y0) = self.origin.unwrap_or((0.0, 0.0));
        let (mean_x, mean_y) = (x0 + self.sx / n, y0 + self.sy / n);
        let residual_variance =
            ((syy - 2.0 * slope * sxy + slope * slope * sxx) / (n - 2.0)).max(0.0);
        let svv = residual_variance;
        let slope_variance = (svv / spread_x
            + (sigma_uu * svv + slope * slope * sigma_uu * sigma_uu) / (spread_x * spread_x))
            / (n - 1.0);
        Some(Line {
            slope,
            intercept: mean_y - slope * mean_x,
            slope_variance,
            residual_variance,
            spread_x,
        })
    }
}

//! Straight-line least squares, accumulated one sample at a time.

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
}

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
    }

    /// Samples added.
    pub fn count(&self) -> usize {
        self.n as usize
    }

    /// The slope, or `None` with fewer than three samples or no spread in `x`.
    pub fn slope(&self) -> Option<f64> {
        let var = self.sxx - self.sx * self.sx / self.n;
        let scale = self.sxx.max(f64::MIN_POSITIVE);
        let ok = self.n >= 3.0 && var > 1e-12 * scale;
        ok.then(|| (self.sxy - self.sx * self.sy / self.n) / var)
    }
}

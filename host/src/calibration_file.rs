//! Calibration files on disk: the `calibration-file` crate, with the path
//! named in every error.

use std::path::Path;

use estimator_core::{Calibration, Estimator};

use crate::error::{Error, Result};

pub use calfile::assign_id;

/// Writes `calibration` to `path` as TOML.
pub fn write(path: &Path, calibration: &Calibration<f64>) -> Result<()> {
    let text = calfile::to_toml(calibration)
        .map_err(|e| Error::input(path, None, None, format!("cannot write calibration: {e}")))?;
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}

/// Reads and validates the calibration at `path`.
pub fn read(path: &Path) -> Result<Estimator<f64>> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let text = std::str::from_utf8(&bytes)
        .map_err(|_| Error::input(path, None, None, "not a calibration file: not text"))?;
    calfile::parse(text).map_err(|e| Error::input(path, e.line, e.column, e.message))
}

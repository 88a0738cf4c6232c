//! Calibration files on disk: the `calibration-file` crate, with the path
//! named in every error.

use std::path::Path;

use estimator_core::{Calibration, Estimator};

use crate::{
    error::{Error, Result},
    input::Source,
};

/// The largest calibration file read: one of 8 actuators with full curves
/// is under 10 KiB of TOML; comments and other tools' fields may add some.
pub const MAX_FILE_BYTES: usize = 1 << 20;

pub use calfile::assign_id;

/// Writes `calibration` to `path` as TOML.
pub fn write(path: &Path, calibration: &Calibration<f64>) -> Result<()> {
    let text = calfile::to_toml(calibration)
        .map_err(|e| Error::input(path, None, None, format!("cannot write calibration: {e}")))?;
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}

/// Reads and validates the calibration at `path` (plain or gzip, at most
/// [`MAX_FILE_BYTES`]).
pub fn read(path: &Path) -> Result<Estimator<f64>> {
    let text = read_text(path, "a calibration file")?;
    calfile::parse(&text).map_err(|e| Error::input(path, e.line, e.column, e.message))
}

/// A small text file (a calibration, a geometry) whole, at most
/// [`MAX_FILE_BYTES`]; `what` names the kind of file in errors.
pub fn read_text(path: &Path, what: &str) -> Result<String> {
    let bytes = Source::open(path)?.read_at_most(MAX_FILE_BYTES, what)?;
    String::from_utf8(bytes)
        .map_err(|_| Error::input(path, None, None, format!("not {what}: not text")))
}

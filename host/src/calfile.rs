//! The calibration file: TOML for people, the core's model inside.
//!
//! ```toml
//! format = "otosense-calibration/1"
//! id = 2864434397
//! sensor_range_kpa = [0.0, 172.369]
//!
//! [[actuator]]            # actuator 1
//! phi_deg = 90.0
//! ...
//! [actuator.p_int_gauge_kpa]
//! knots = [...]           # µL
//! values = [...]          # kPa above ambient
//! slopes = [...]          # kPa/µL
//! ```

use std::path::Path;

use estimator_core::{
    Actuator, Calibration, Estimator, MAX_ACTUATORS, calibration::CALIBRATION_VERSION,
};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The first line of every calibration file.
pub const FORMAT: &str = "otosense-calibration/1";

#[derive(Serialize)]
struct FileOut<'a> {
    format: &'a str,
    id: u32,
    sensor_range_kpa: [f64; 2],
    actuator: &'a [Actuator<f64>],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileIn {
    format: String,
    id: u32,
    sensor_range_kpa: [f64; 2],
    actuator: Vec<toml::Spanned<Actuator<f64>>>,
}

/// Gives `calibration` its id: a CRC-32 of its content, so that two
/// different calibrations are told apart on the device and in logs.
pub fn assign_id(calibration: &mut Calibration<f64>) {
    calibration.id = 0;
    let bytes = postcard::to_stdvec(&*calibration).unwrap_or_default();
    calibration.id = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC).checksum(&bytes);
}

/// Writes `calibration` to `path` as TOML.
pub fn write(path: &Path, calibration: &Calibration<f64>) -> Result<()> {
    let file = FileOut {
        format: FORMAT,
        id: calibration.id,
        sensor_range_kpa: calibration.sensor_range_kpa,
        actuator: &calibration.actuators,
    };
    let text = toml::to_string(&file)
        .map_err(|e| Error::input(path, None, None, format!("cannot write calibration: {e}")))?;
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}

/// Reads and validates the calibration at `path`.
pub fn read(path: &Path) -> Result<Estimator<f64>> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let text = std::str::from_utf8(&bytes)
        .map_err(|_| Error::input(path, None, None, "not a calibration file: not text"))?;
    parse(path, text)
}

/// Parses and validates calibration text read from `path`.
pub fn parse(path: &Path, text: &str) -> Result<Estimator<f64>> {
    let at = |offset: usize| {
        let before = &text[..offset.min(text.len())];
        let line = before.matches('\n').count() as u64 + 1;
        let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) as u64 + 1;
        (Some(line), Some(column))
    };
    let file: FileIn = toml::from_str(text).map_err(|e| {
        let (line, column) = e.span().map_or((None, None), |s| at(s.start));
        let message = e.message().lines().next().unwrap_or("invalid").to_string();
        Error::input(
            path,
            line,
            column,
            format!("not a valid calibration: {message}"),
        )
    })?;
    if file.format != FORMAT {
        return Err(Error::input(
            path,
            Some(1),
            None,
            format!("format is '{}', this program reads '{FORMAT}'", file.format),
        ));
    }
    if let Some(extra) = file.actuator.get(MAX_ACTUATORS) {
        let (line, column) = at(extra.span().start);
        return Err(Error::input(
            path,
            line,
            column,
            format!("more than {MAX_ACTUATORS} actuators"),
        ));
    }
    let spans: Vec<_> = file.actuator.iter().map(|a| a.span().start).collect();
    let calibration = Calibration {
        version: CALIBRATION_VERSION,
        id: file.id,
        sensor_range_kpa: file.sensor_range_kpa,
        actuators: file.actuator.into_iter().map(|a| a.into_inner()).collect(),
    };
    Estimator::new(calibration).map_err(|e| {
        use estimator_core::CalibrationError as E;
        let actuator = match e {
            E::Curve { actuator, .. }
            | E::Value { actuator, .. }
            | E::NotPositive { actuator, .. } => Some(actuator),
            E::Geometry(estimator_core::geometry::GeometryError::NonFinite(i)) => Some(i + 1),
            _ => None,
        };
        let (line, column) = actuator
            .and_then(|a| spans.get(a - 1))
            .map_or((None, None), |&s| at(s));
        Error::input(path, line, column, format!("invalid calibration: {e}"))
    })
}

//! The calibration file: TOML for people, `estimator-core`'s model inside.
//! Shared by the host tool and by the build scripts that compile a default
//! calibration into the firmware and the Cortex-M7 test binary.
//!
//! ```toml
//! format = "otosense-calibration/1"
//! id = 2280375528
//! sensor_range_kpa = [0.0, 172.369]
//!
//! [[actuator]]            # actuator 1
//! phi_deg = 90.0
//! z_mm = 3.5
//! ambient_kpa = 101.23
//! max_volume_ul = 760.0
//! volume_range_ul = [285.0, 665.0]
//! noise_floor_mn = 27.5
//!
//! [actuator.p_int_gauge_kpa]
//! knots = [0.0, 190.0, 380.0, 570.0, 760.0]   # µL
//! values = [...]                               # kPa above ambient
//! slopes = [...]                               # kPa/µL
//! # likewise transmission_mn_per_kpa (mN/kPa) and stiffness_n_per_mm (N/mm)
//!
//! [[actuator.error_model]]  # one per loading level, at most 6; none in a
//! volume_ul = 285.0         # file from before them (its bounds unknown)
//! pressure_noise_kpa = 0.10
//! p_int_residual_kpa = -0.03
//! hysteresis_kpa = 0.30
//! force_residual_mn = 0.0
//! transmission_sd_mn_per_kpa = 0.25
//! stiffness_sd_n_per_mm = 0.0005
//! shared_offset_kpa = 0.02  # optional: 0 in files from before it
//!
//! [actuator.hysteresis]     # optional: none where the sweeps show none,
//! amplitude_kpa = 0.29      # and in files from before it
//! width_ul = 29.0           # a play; or 0 and rate_ul_s > 0
//! relax_per_s = 0.71
//! rate_ul_s = 0.0
//! ```
//!
//! The device's blob is the postcard of [`Calibration`] (version
//! [`CALIBRATION_VERSION`]), the hysteresis models in it; the `id` is a
//! CRC of that blob with `id` 0 ([`assign_id`]).

pub use estimator_core;
use estimator_core::{
    Actuator, Calibration, CalibrationError, Estimator, MAX_ACTUATORS,
    calibration::CALIBRATION_VERSION, geometry::GeometryError,
};
use serde::{Deserialize, Serialize};

/// The `format` value of every calibration file.
pub const FORMAT: &str = "otosense-calibration/1";

/// Why a calibration file was refused, with its place where known.
#[derive(Debug, Clone, PartialEq)]
pub struct ParseError {
    /// 1-based line.
    pub line: Option<u64>,
    /// 1-based character column.
    pub column: Option<u64>,
    /// What is wrong.
    pub message: String,
}

impl std::fmt::Display for ParseError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.line, self.column) {
            (Some(l), Some(c)) => write!(f, "{l}:{c}: {}", self.message),
            (Some(l), None) => write!(f, "{l}: {}", self.message),
            _ => f.write_str(&self.message),
        }
    }
}

impl std::error::Error for ParseError {}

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

/// Gives `calibration` its id: a CRC-32 of its content (its blob with `id`
/// 0, the hysteresis models in it), so that two different calibrations
/// are told apart on the device and in logs.
pub fn assign_id(calibration: &mut Calibration<f64>) {
    calibration.id = 0;
    let bytes = postcard::to_stdvec(&*calibration).unwrap_or_default();
    calibration.id = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC).checksum(&bytes);
}

/// The file's text for `calibration`.
pub fn to_toml(calibration: &Calibration<f64>) -> Result<String, toml::ser::Error> {
    toml::to_string(&FileOut {
        format: FORMAT,
        id: calibration.id,
        sensor_range_kpa: calibration.sensor_range_kpa,
        actuator: &calibration.actuators,
    })
}

/// Parses and validates a calibration file's text.
pub fn parse(text: &str) -> Result<Estimator<f64>, ParseError> {
    let at = |offset: usize| {
        let before = text.get(..offset.min(text.len())).unwrap_or("");
        let line = before.matches('\n').count() as u64 + 1;
        let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) as u64 + 1;
        (Some(line), Some(column))
    };
    let error = |(line, column), message: String| ParseError {
        line,
        column,
        message,
    };
    let invalid = |e: toml::de::Error| {
        let place = e.span().map_or((None, None), |s| at(s.start));
        let message = e.message().lines().next().unwrap_or("invalid").to_string();
        error(place, format!("not a valid calibration: {message}"))
    };
    let file: FileIn = toml::from_str(text).map_err(invalid)?;
    if file.format != FORMAT {
        let message = format!("format is '{}', this program reads '{FORMAT}'", file.format);
        return Err(error((Some(1), None), message));
    }
    if let Some(extra) = file.actuator.get(MAX_ACTUATORS) {
        return Err(error(
            at(extra.span().start),
            format!("more than {MAX_ACTUATORS} actuators"),
        ));
    }
    let spans: Vec<usize> = file.actuator.iter().map(|a| a.span().start).collect();
    let calibration = Calibration {
        version: CALIBRATION_VERSION,
        id: file.id,
        sensor_range_kpa: file.sensor_range_kpa,
        actuators: file
            .actuator
            .into_iter()
            .map(toml::Spanned::into_inner)
            .collect(),
    };
    Estimator::new(calibration).map_err(|e| {
        let actuator = match e {
            CalibrationError::Curve { actuator, .. }
            | CalibrationError::Value { actuator, .. }
            | CalibrationError::NotPositive { actuator, .. } => Some(actuator),
            CalibrationError::Geometry(GeometryError::NonFinite(i)) => Some(i + 1),
            _ => None,
        };
        let place = actuator
            .and_then(|a| spans.get(a.wrapping_sub(1)))
            .map_or((None, None), |&s| at(s));
        let value = match e {
            CalibrationError::NotPositive { min, .. } => format!(" (falls to {min})"),
            _ => String::new(),
        };
        error(place, format!("invalid calibration: {e}{value}"))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: &str = include_str!("../../data/sample/calibration.toml");

    #[test]
    fn the_hysteresis_reads_back_and_a_file_without_it_has_none() {
        let estimator = parse(SAMPLE).unwrap();
        let calibration = estimator.calibration();
        assert!(
            calibration
                .actuators
                .iter()
                .all(|a| a.hysteresis.model().is_some())
        );
        assert_eq!(to_toml(calibration).unwrap(), SAMPLE);
        let mut without = String::new();
        let mut skipping = false;
        for line in SAMPLE.lines() {
            if line.starts_with('[') {
                skipping = line == "[actuator.hysteresis]";
            }
            if !skipping {
                without.push_str(line);
                without.push('\n');
            }
        }
        let old = parse(&without).unwrap();
        assert!(
            old.calibration()
                .actuators
                .iter()
                .all(|a| a.hysteresis.model().is_none())
        );
        // Written back, it has no hysteresis tables, as before them (the
        // last one's blank line before it gone too).
        let written = to_toml(old.calibration()).unwrap();
        assert_eq!(written, format!("{}\n", without.trim_end()));
        // The id covers the models: without them it is another.
        let mut a = calibration.clone();
        let mut b = old.calibration().clone();
        assign_id(&mut a);
        assign_id(&mut b);
        assert_ne!(a.id, b.id);
    }

    #[test]
    fn a_malformed_or_invalid_hysteresis_is_refused_at_its_place() {
        let bad = SAMPLE.replacen("amplitude_kpa = ", "amplitude_kpa = \"x\" # ", 1);
        let e = parse(&bad).unwrap_err();
        // One line, at the malformed value, in the one parse of the file.
        let line = SAMPLE
            .lines()
            .position(|l| l.starts_with("amplitude_kpa = "))
            .map(|i| i as u64 + 1);
        assert_eq!(e.line, line, "{e}");
        assert!(e.message.contains("not a valid calibration"), "{e}");
        assert!(!e.to_string().contains('\n'), "{e}");
        let mixed = SAMPLE.replacen("width_ul = 0.0", "width_ul = 10.0", 1);
        let e = parse(&mixed).unwrap_err();
        assert!(e.message.contains("hysteresis"), "{e}");
    }
}

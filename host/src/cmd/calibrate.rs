//! `otosense calibrate`: characterisation recordings in (§3.1–3.2), a
//! calibration file out.

use std::{collections::BTreeMap, path::Path, time::Instant};

use estimator_core::{
    Calibration, Estimator, MAX_ACTUATORS,
    calibration::{CALIBRATION_VERSION, MPRLS0025PA_RANGE_KPA},
    fit::{BLOCK_S, CONFORMAL_COVERAGE, FitError, FitReport, LoadingSample, fit_actuator},
    geometry::{PAPER_PHI_DEG, PAPER_Z_MM},
    hysteresis::Hysteresis,
};
use serde::Deserialize;

use crate::{
    calibration_file,
    error::{Error, Result},
    progress::Progress,
    table::Table,
};

pub(crate) mod inflation;

/// A robot's geometry file: `phi_deg = [...]`, `z_mm = [...]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GeometryFile {
    phi_deg: Vec<f64>,
    z_mm: Vec<f64>,
}

/// Reads `--geometry`, or gives the paper's robot.
fn geometry(path: Option<&Path>, n: usize, inflation: &Path) -> Result<(Vec<f64>, Vec<f64>)> {
    let Some(path) = path else {
        if n != PAPER_PHI_DEG.len() {
            let message = format!(
                "{n} actuators, but the default geometry (the paper's robot) has 6: give --geometry"
            );
            return Err(Error::input(inflation, None, None, message));
        }
        return Ok((PAPER_PHI_DEG.to_vec(), PAPER_Z_MM.to_vec()));
    };
    let text = calibration_file::read_text(path, "a geometry file")?;
    let g: GeometryFile = toml::from_str(&text).map_err(|e| {
        let line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].matches('\n').count() as u64 + 1);
        Error::input(
            path,
            line,
            None,
            format!("not a geometry file: {}", e.message()),
        )
    })?;
    if g.phi_deg.len() != n || g.z_mm.len() != n {
        let message = format!(
            "phi_deg has {} and z_mm {} entries, the recordings have {n} actuators",
            g.phi_deg.len(),
            g.z_mm.len()
        );
        return Err(Error::input(path, None, None, message));
    }
    Ok((g.phi_deg, g.z_mm))
}

/// Reads a characterisation file's rows grouped by its `actuator` column.
fn by_actuator<S>(
    table: &Table,
    columns: &[&str],
    make: impl Fn(&[f64]) -> S,
) -> Result<BTreeMap<usize, Vec<S>>> {
    let actuator = table.header.require("actuator")?;
    let fields: Vec<usize> = columns
        .iter()
        .map(|c| table.header.require(c))
        .collect::<Result<_>>()?;
    let mut groups: BTreeMap<usize, Vec<S>> = BTreeMap::new();
    let mut values = vec![0.0; fields.len()];
    for row in 0..table.len() {
        let id = table.number(row, actuator)?;
        if !(id >= 1.0 && id <= MAX_ACTUATORS as f64 && id.fract() == 0.0) {
            let line = table.line(row);
            let message =
                format!("actuator must be a whole number from 1 to {MAX_ACTUATORS}, is {id}");
            return Err(Error::input(
                &table.path,
                line,
                Some(actuator as u64 + 1),
                message,
            ));
        }
        for (v, &f) in values.iter_mut().zip(&fields) {
            *v = table.number(row, f)?;
        }
        groups.entry(id as usize).or_default().push(make(&values));
    }
    Ok(groups)
}

/// Runs `calibrate`; returns the calibration and each actuator's fit report.
pub fn run(
    inflation: &Path,
    loading: &Path,
    geometry_path: Option<&Path>,
    output: &Path,
) -> Result<(Calibration<f64>, Vec<FitReport>)> {
    let started = Instant::now();
    let inflation_table = Table::read(inflation)?;
    let loading_table = Table::read(loading)?;
    let (calibration, reports) = fit(&inflation_table, &loading_table, geometry_path)?;
    calibration_file::write(output, &calibration)?;
    let n = calibration.actuators.len();
    let floors: Vec<String> = calibration
        .actuators
        .iter()
        .map(|a| format!("{:.0}", a.noise_floor_mn))
        .collect();
    let segments: Vec<String> = reports.iter().map(|r| r.segments.to_string()).collect();
    eprintln!(
        "calibrate: {n} actuators from {} + {} rows, P_int segments [{}], noise floor [{}] mN, id {:08x}, {:.2} s",
        inflation_table.len(),
        loading_table.len(),
        segments.join(" "),
        floors.join(" "),
        calibration.id,
        started.elapsed().as_secs_f64()
    );
    let factors: Vec<String> = reports
        .iter()
        .map(|r| format!("{:.2}", r.conformal.factor))
        .collect();
    eprintln!(
        "calibrate: error model from held-out blocks of {} s, scaled per actuator by [{}]; expects {:.1} % of held-out forces within their {:.0} % limits",
        BLOCK_S,
        factors.join(" "),
        100.0 * expected_coverage(&reports),
        100.0 * CONFORMAL_COVERAGE,
    );
    eprintln!(
        "calibrate: hysteresis by held-out sweep (RMS none/play/rate kPa) [{}]",
        reports
            .iter()
            .zip(&calibration.actuators)
            .map(|(r, a)| hysteresis_summary(r, a.hysteresis.model()))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok((calibration, reports))
}

/// Fits the calibration to the characterisation tables (file or columns)
/// and checks it; returns it with each actuator's fit report.
pub fn fit(
    inflation_table: &Table,
    loading_table: &Table,
    geometry_path: Option<&Path>,
) -> Result<(Calibration<f64>, Vec<FitReport>)> {
    let (inflation, loading) = (&inflation_table.path, &loading_table.path);
    let sweeps = inflation::samples(inflation_table)?;
    let loads = by_actuator(
        loading_table,
        &[
            "volume_ul",
            "pressure_kpa",
            "force_mn",
            "compression_mm",
            "t_s",
        ],
        |v| LoadingSample {
            volume_ul: v[0],
            pressure_kpa: v[1],
            force_mn: v[2],
            compression_mm: v[3],
            t_s: v[4],
        },
    )?;
    let n = sweeps.keys().max().copied().unwrap_or(0);
    let (phi, z) = geometry(geometry_path, n, inflation)?;
    let progress = Progress::new("calibrate", n as u64);
    let mut calibration = Calibration {
        version: CALIBRATION_VERSION,
        id: 0,
        sensor_range_kpa: MPRLS0025PA_RANGE_KPA,
        actuators: heapless::Vec::new(),
    };
    let mut reports = Vec::new();
    for i in 1..=n {
        let missing = |path: &Path, what: &str| {
            Error::input(
                path,
                None,
                None,
                format!("no {what} samples for actuator {i}"),
            )
        };
        let sweep = sweeps
            .get(&i)
            .ok_or_else(|| missing(inflation, "free-inflation"))?;
        let load = loads.get(&i).ok_or_else(|| missing(loading, "loading"))?;
        let (actuator, report) = fit_actuator(phi[i - 1], z[i - 1], sweep, load).map_err(|e| {
            // What the loading recording lacks is said of it, with what to record.
            let (path, what) = match e {
                FitError::NoInflation | FitError::Singular | FitError::NonFinite(_) => {
                    (inflation, "cannot fit")
                }
                FitError::TooFewLevels(_) | FitError::ShortLevel { .. } => (loading, "record more"),
                _ => (loading, "cannot fit"),
            };
            Error::input(path, None, None, format!("actuator {i}: {e}; {what}"))
        })?;
        // n ≤ MAX_ACTUATORS: by_actuator refused larger numbers.
        let _ = calibration.actuators.push(actuator);
        reports.push(report);
        progress.inc();
    }
    progress.finish();
    if let Some(extra) = loads.keys().find(|&&k| k > n) {
        let message = format!("actuator {extra} has loading but no free-inflation samples");
        return Err(Error::input(loading, None, None, message));
    }
    calibration_file::assign_id(&mut calibration);
    Estimator::new(calibration.clone()).map_err(|e| {
        Error::input(
            inflation,
            None,
            None,
            format!("the fitted calibration is invalid: {e}"),
        )
    })?;
    Ok((calibration, reports))
}

/// One actuator's hysteresis model and the held-out RMS that chose it.
fn hysteresis_summary(report: &FitReport, model: Option<Hysteresis<f64>>) -> String {
    let h = &report.hysteresis;
    let rms: Vec<String> = h
        .held_out_rms_kpa
        .iter()
        .map(|r| {
            if r.is_finite() {
                format!("{r:.3}")
            } else {
                "-".into()
            }
        })
        .collect();
    let model = match model {
        Some(m) if m.rate_ul_s > 0.0 => {
            format!("rate {:.2} kPa at {:.0} µL/s", m.amplitude_kpa, m.rate_ul_s)
        }
        Some(m) => format!(
            "play {:.2} kPa over {:.0} µL, relax {:.2}/s",
            m.amplitude_kpa, m.width_ul, m.relax_per_s
        ),
        None => "none".into(),
    };
    format!("{model} ({})", rms.join("/"))
}

/// The coverage the actuators' held-out forces expect, all actuators
/// together (each weighs the same).
pub fn expected_coverage(reports: &[FitReport]) -> f64 {
    let n = reports.len().max(1) as f64;
    reports
        .iter()
        .map(|r| r.conformal.expected_coverage)
        .sum::<f64>()
        / n
}

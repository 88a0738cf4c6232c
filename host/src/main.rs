//! `otosense`: see `otosense --help`.

use std::{path::PathBuf, process::ExitCode};

use clap::{Parser, Subcommand};
use estimator_core::Geometry;
use otosense::{
    calfile,
    cmd::{calibrate, estimate, evaluate},
    error::Result,
};

/// Intrinsic force sensing for a fluid-driven soft robot: from actuator
/// volumes (µL) and pressures (kPa) to contact, forces (mN), wrench (mN,
/// N·mm), deflection (mm, deg) and needle-tip deflection (mm).
#[derive(Parser)]
#[command(
    name = "otosense",
    version,
    after_help = "Exit codes: 0 done, 2 usage, 3 bad input (the message names file, line and \
                  column), 4 a file could not be read or written, 5 device or external tool."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Fit a calibration from free-inflation and loading recordings.
    Calibrate {
        /// Free inflation: t_s, actuator, volume_ul, pressure_kpa.
        #[arg(long, value_name = "FILE")]
        inflation: PathBuf,
        /// Loading: t_s, actuator, volume_ul, pressure_kpa, force_mn, compression_mm.
        #[arg(long, value_name = "FILE")]
        loading: PathBuf,
        /// Robot geometry (TOML: phi_deg = [...], z_mm = [...]); default: the paper's robot.
        #[arg(long, value_name = "FILE")]
        geometry: Option<PathBuf>,
        /// Where to write the calibration (TOML).
        #[arg(short = 'o', value_name = "CALIBRATION")]
        output: PathBuf,
    },
    /// Estimate every row of a trial: t_s, v1_ul.., p1_kpa.. (empty cell = missing reading).
    Estimate {
        /// Calibration written by `calibrate`.
        #[arg(long, value_name = "CALIBRATION")]
        calibration: PathBuf,
        /// The trial (CSV, or gzip-compressed CSV).
        #[arg(long, value_name = "TRIAL")]
        input: PathBuf,
        /// Where to write the estimates (CSV).
        #[arg(short = 'o', value_name = "ESTIMATES")]
        output: PathBuf,
        /// Contact threshold for every actuator in mN (default: each one's
        /// calibrated noise floor; 0 is the paper's rule).
        #[arg(long, value_name = "X")]
        contact_threshold_mn: Option<f64>,
        /// Ambient pressure from the trial's zero-volume start (auto), or as calibrated (off).
        #[arg(long, value_enum, default_value_t = estimate::Zero::Auto)]
        zero: estimate::Zero,
    },
    /// Compare estimates with a trial's reference columns: MAE ± SD per quantity.
    Evaluate {
        /// Estimates written by `estimate`.
        #[arg(long, value_name = "ESTIMATES")]
        estimates: PathBuf,
        /// The trial with reference columns (f1_mn.., fx_mn.., dx_mm..).
        #[arg(long, value_name = "TRIAL")]
        reference: PathBuf,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        /// Calibration whose geometry splits a reference wrench into actuator
        /// forces (eq. 6) when the reference has none; default: the paper's robot.
        #[arg(long, value_name = "CALIBRATION")]
        calibration: Option<PathBuf>,
    },
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Calibrate {
            inflation,
            loading,
            geometry,
            output,
        } => calibrate::run(&inflation, &loading, geometry.as_deref(), &output).map(drop),
        Command::Estimate {
            calibration,
            input,
            output,
            contact_threshold_mn,
            zero,
        } => estimate::run(&calibration, &input, &output, contact_threshold_mn, zero).map(drop),
        Command::Evaluate {
            estimates,
            reference,
            json,
            calibration,
        } => {
            let started = std::time::Instant::now();
            let geometry = match calibration {
                Some(path) => calfile::read(&path)?.geometry().clone(),
                None => Geometry::paper(),
            };
            let e = evaluate::evaluate(&estimates, &reference, &geometry)?;
            if json {
                println!("{}", serde_json::to_string(&e).unwrap_or_default());
            } else {
                print!("{}", evaluate::render(&e));
            }
            eprintln!(
                "evaluate: {} rows, {} quantities, {:.2} s",
                e.rows,
                e.quantities.len(),
                started.elapsed().as_secs_f64()
            );
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("otosense: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

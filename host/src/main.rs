//! `otosense`: see `otosense --help`.

use std::{path::PathBuf, process::ExitCode, time::Duration};

use clap::{CommandFactory, Parser, Subcommand, error::ErrorKind};
use estimator_core::Geometry;
use otosense::{
    calfile,
    cmd::{calibrate, demo, estimate, evaluate, flash, monitor, plot, settings, sim, upload},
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

    // At the rig: the device's link, its calibration and firmware, and figures.
    /// Live dashboard of the device's stream; optionally log it (CSV, MCAP).
    #[command(
        after_help = "Keys: q or Esc quits. Ctrl-C stops cleanly too: the files are \
                            flushed and finished. An unplugged device is looked for again every \
                            0.5 s. Without a terminal on stdout, status lines are printed."
    )]
    Monitor {
        /// Serial port or pseudo-terminal; default: the Teensy, found by USB id 16C0:0483.
        #[arg(long, value_name = "PATH")]
        port: Option<String>,
        #[command(flatten)]
        watch: WatchArgs,
        /// Baud rate (the Teensy's USB serial ignores it).
        #[arg(long, value_name = "B", default_value_t = 115_200)]
        baud: u32,
    },
    /// The device's calibration.
    Calibration {
        #[command(subcommand)]
        command: CalibrationCommand,
    },
    /// Change the device's contact threshold and alarm, and wait for its answer.
    #[command(
        allow_negative_numbers = true,
        after_help = "Settings not given take their defaults, not the device's current values. \
                      They last until the device restarts; the defaults are compiled in."
    )]
    Settings {
        /// Contact threshold for every actuator, mN; default: each actuator's calibrated noise floor.
        #[arg(long, value_name = "MN")]
        contact_threshold_mn: Option<f32>,
        /// Needle tip's distance beyond the robot's centre, mm.
        #[arg(long, value_name = "MM", default_value_t = estimator_core::estimate::DEFAULT_LEVER_MM as f32)]
        lever_mm: f32,
        /// Tip deflection above which the alarm is raised, mm.
        #[arg(long, value_name = "MM", default_value_t = estimator_core::estimate::DEFAULT_ADMISSIBLE_RADIUS_MM as f32)]
        admissible_radius_mm: f32,
        /// The alarm clears only this far inside the admissible radius, mm.
        #[arg(long, value_name = "MM", default_value_t = firmware::alarm::AlarmConfig::DEFAULT.clear_margin_mm)]
        clear_margin_mm: f32,
        /// Serial port or pseudo-terminal; default: the Teensy, found by USB id.
        #[arg(long, value_name = "PATH")]
        port: Option<String>,
        /// Baud rate (the Teensy's USB serial ignores it).
        #[arg(long, value_name = "B", default_value_t = 115_200)]
        baud: u32,
    },
    /// Load firmware onto the Teensy 4.0 (built from this workspace if no HEX is given).
    Flash {
        /// Intel HEX file; default: build the firmware and convert it.
        #[arg(value_name = "HEX")]
        hex: Option<PathBuf>,
        /// Seconds to wait for the Teensy's bootloader (press the button on the board).
        #[arg(long, value_name = "S", value_parser = seconds, default_value = "30")]
        wait: Duration,
    },
    /// The virtual rig: the firmware's device loop on a simulated robot, streaming on a
    /// pseudo-terminal whose path is the first line printed (open it with `monitor --port`).
    Sim {
        #[command(flatten)]
        rig: RigArgs,
        /// Stop after S seconds; default: run until Ctrl-C.
        #[arg(long, value_name = "S", value_parser = seconds)]
        duration: Option<Duration>,
        /// Write the ground truth of every frame sent (CSV, by seq).
        #[arg(long, value_name = "FILE")]
        truth: Option<PathBuf>,
    },
    /// The whole system with no hardware: the virtual rig and the live monitor together.
    Demo {
        #[command(flatten)]
        rig: RigArgs,
        #[command(flatten)]
        watch: WatchArgs,
    },
    /// Plot estimates (against a trial's reference) over time, alarms shaded, as PNG.
    Plot {
        /// Estimates written by `estimate` or `monitor --log`.
        #[arg(value_name = "ESTIMATES")]
        estimates: PathBuf,
        /// The trial with reference columns.
        #[arg(long, value_name = "TRIAL")]
        reference: Option<PathBuf>,
        /// Where to write the figure (PNG).
        #[arg(short = 'o', value_name = "FIG.png")]
        output: PathBuf,
        /// Figure size in pixels, WIDTHxHEIGHT; default: 1600 wide, 300 per row of panels.
        #[arg(long, value_name = "WxH", value_parser = pixels)]
        size: Option<(u32, u32)>,
    },
}

/// What the monitor shows and records.
#[derive(clap::Args)]
struct WatchArgs {
    /// Record the estimates CSV (with seq and raw volumes and pressures; t_s = device time).
    #[arg(long, value_name = "FILE")]
    log: Option<PathBuf>,
    /// Record every message in an MCAP file (Foxglove, ROS 2 tools).
    #[arg(long, value_name = "FILE")]
    mcap: Option<PathBuf>,
    /// Print one status line a second instead of the dashboard.
    #[arg(long)]
    headless: bool,
    /// Stop after S seconds; default: until q, Esc or Ctrl-C.
    #[arg(long, value_name = "S", value_parser = seconds)]
    duration: Option<Duration>,
}

impl WatchArgs {
    fn options(self, port: Option<String>, baud: u32) -> monitor::Options {
        monitor::Options {
            port,
            log: self.log,
            mcap: self.mcap,
            headless: self.headless,
            duration: self.duration,
            baud,
        }
    }
}

/// The virtual rig's robot and what it does.
#[derive(clap::Args)]
struct RigArgs {
    /// The robot's model, and the device's calibration; default: the sample robot.
    #[arg(long, value_name = "CALIBRATION")]
    calibration: Option<PathBuf>,
    /// Amplitude of the lumen's translation of the robot (mm).
    #[arg(long, value_name = "MM", default_value_t = virtual_rig::Script::default().translation_mm)]
    translation_mm: f64,
    /// Amplitude of its tilt (degrees); above about 5° the tip leaves the 1.45 mm target now and then.
    #[arg(long, value_name = "DEG", default_value_t = virtual_rig::Script::default().rotation_deg)]
    rotation_deg: f64,
    /// Pressure sensor noise, standard deviation (kPa).
    #[arg(long, value_name = "KPA", default_value_t = virtual_rig::Script::default().noise_kpa)]
    noise_kpa: f64,
    /// Every sensor's offset since calibration, as a change of weather (kPa).
    #[arg(long, value_name = "KPA", default_value_t = 0.0)]
    offset_kpa: f64,
    /// Seed of the noise and the motion.
    #[arg(long, value_name = "N", default_value_t = 1)]
    seed: u64,
    /// Inject a fault: AT_S:WHAT[:UNTIL_S], WHAT = sensorN-missing | sensorN-busy |
    /// sensorN-error | pump-silent | pump-refuse (repeatable).
    #[arg(long = "fault", value_name = "SPEC")]
    faults: Vec<sim::FaultPlan>,
}

/// The sample robot, compiled in so that the rig runs from anywhere.
const SAMPLE_CALIBRATION: &str = include_str!("../../data/sample/calibration.toml");

impl RigArgs {
    fn options(
        self,
        duration: Option<Duration>,
        truth: Option<PathBuf>,
    ) -> Result<sim::SimOptions> {
        let calibration = match &self.calibration {
            Some(path) => sim::load(path)?,
            None => ::calfile::parse(SAMPLE_CALIBRATION)
                .map_err(|e| {
                    otosense::error::Error::Device(format!("the built-in calibration: {e}"))
                })?
                .calibration()
                .clone(),
        };
        Ok(sim::SimOptions {
            calibration,
            script: virtual_rig::Script {
                translation_mm: self.translation_mm,
                rotation_deg: self.rotation_deg,
                noise_kpa: self.noise_kpa,
                offset_kpa: self.offset_kpa,
                seed: self.seed,
                ..virtual_rig::Script::default()
            },
            faults: self.faults,
            duration_s: duration.map(|d| d.as_secs_f64()),
            truth,
        })
    }
}

#[derive(Subcommand)]
enum CalibrationCommand {
    /// Send a calibration to the device and wait for it to be accepted.
    Upload {
        /// Calibration written by `calibrate`.
        #[arg(value_name = "CAL")]
        calibration: PathBuf,
        /// Serial port or pseudo-terminal; default: the Teensy, found by USB id.
        #[arg(long, value_name = "PATH")]
        port: Option<String>,
        /// Baud rate (the Teensy's USB serial ignores it).
        #[arg(long, value_name = "B", default_value_t = 115_200)]
        baud: u32,
    },
}

/// Ends with clap's usage error for `subcommand`: flags that parse one by one
/// but not together.
fn usage_error(subcommand: &str, message: String) -> ! {
    let mut cli = Cli::command();
    cli.build();
    let mut command = cli.find_subcommand(subcommand).cloned().unwrap_or(cli);
    command.error(ErrorKind::ValueValidation, message).exit()
}

/// A positive number of seconds.
fn seconds(text: &str) -> std::result::Result<Duration, String> {
    let s: f64 = text
        .parse()
        .map_err(|_| format!("'{text}' is not a number"))?;
    Duration::try_from_secs_f64(s)
        .ok()
        .filter(|d| !d.is_zero())
        .ok_or_else(|| format!("'{text}' is not a positive number of seconds"))
}

/// `WIDTHxHEIGHT` in pixels, each 200 to 10000.
fn pixels(text: &str) -> std::result::Result<(u32, u32), String> {
    let bad = || format!("'{text}' is not WIDTHxHEIGHT with each 200 to 10000, e.g. 1600x1200");
    let (w, h) = text.split_once('x').ok_or_else(bad)?;
    let side = |s: &str| s.parse::<u32>().ok().filter(|v| (200..=10_000).contains(v));
    Ok((side(w).ok_or_else(bad)?, side(h).ok_or_else(bad)?))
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

        // At the rig.
        Command::Monitor { port, watch, baud } => monitor::run(&watch.options(port, baud)),
        Command::Calibration {
            command:
                CalibrationCommand::Upload {
                    calibration,
                    port,
                    baud,
                },
        } => upload::run(&calibration, port.as_deref(), baud),
        Command::Settings {
            contact_threshold_mn,
            lever_mm,
            admissible_radius_mm,
            clear_margin_mm,
            port,
            baud,
        } => {
            let wanted = protocol::Settings {
                contact_threshold_mn,
                lever_mm,
                admissible_radius_mm,
                alarm_clear_margin_mm: clear_margin_mm,
            };
            if let Some(why) = settings::check(&wanted) {
                usage_error(
                    "settings",
                    format!("the device would refuse these settings: {why}"),
                );
            }
            settings::run(&wanted, port.as_deref(), baud)
        }
        Command::Flash { hex, wait } => flash::run(hex.as_deref(), wait),

        // Without hardware.
        Command::Sim {
            rig,
            duration,
            truth,
        } => sim::run(&rig.options(duration, truth)?),
        // The demo's monitor gets the rig's pty; the baud is ignored there.
        Command::Demo { rig, watch } => {
            demo::run(rig.options(None, None)?, watch.options(None, 115_200))
        }
        Command::Plot {
            estimates,
            reference,
            output,
            size,
        } => plot::run(&estimates, reference.as_deref(), &output, size),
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

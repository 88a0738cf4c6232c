//! `otosense sim`: the virtual rig on a pseudo-terminal, in real time.
//!
//! The firmware's own device loop runs against the simulated robot and
//! parts; its first line of output is the pseudo-terminal's path, which
//! `otosense monitor --port` opens like the Teensy's serial port.

use std::{
    io::Write as _,
    path::Path,
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
    },
    time::{Duration, Instant},
};

use estimator_core::{Calibration, Settings};
use virtual_rig::{Fault, Rig, Script};

use crate::{
    calibration_file,
    error::{Error, Result},
    pty::PtyPort,
};

/// A fault to inject at a time, and optionally to remove later.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultPlan {
    /// When to inject (s since start).
    pub at_s: f64,
    /// When to remove (s), if ever.
    pub until_s: Option<f64>,
    /// What (docs/faults.md).
    pub fault: Fault,
    /// Which sensor or actuator, 0-based, where the kind is numbered.
    pub index: usize,
}

impl std::str::FromStr for FaultPlan {
    type Err = String;

    /// `AT:WHAT[:UNTIL]`, e.g. `10:sensor3-missing:12` or `5:pump-silent`.
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let usage = || {
            let kinds: Vec<&str> = Fault::ALL.iter().map(|f| f.name()).collect();
            format!(
                "'{s}': expected AT_S:WHAT[:UNTIL_S], WHAT one of {} (device-reset: no UNTIL_S)",
                kinds.join(", ")
            )
        };
        let mut parts = s.split(':');
        let at_s = parts
            .next()
            .and_then(|x| x.parse::<f64>().ok())
            .filter(|x| x.is_finite())
            .ok_or_else(usage)?;
        let (fault, index) = parts.next().and_then(Fault::parse).ok_or_else(usage)?;
        let until_s = match parts.next() {
            Some(u) => Some(
                u.parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite() && *x > at_s)
                    .ok_or_else(usage)?,
            ),
            None => None,
        };
        if parts.next().is_some() || (fault == Fault::DeviceReset && until_s.is_some()) {
            return Err(usage());
        }
        Ok(Self {
            at_s,
            until_s,
            fault,
            index,
        })
    }
}

/// What the virtual rig runs.
#[derive(Debug, Clone)]
pub struct SimOptions {
    /// The robot's true model and the device's calibration.
    pub calibration: Calibration<f64>,
    /// Where it came from, for errors.
    pub calibration_path: std::path::PathBuf,
    /// What the robot does.
    pub script: Script,
    /// The device's settings at boot (its compiled-in ones).
    pub settings: Settings<f32>,
    /// Faults to inject.
    pub faults: Vec<FaultPlan>,
    /// Stop after this long (s); `None` runs until stopped.
    pub duration_s: Option<f64>,
    /// Where to write the ground truth of every frame sent, if anywhere.
    pub truth: Option<std::path::PathBuf>,
}

/// Loads the calibration the rig simulates (the robot's truth and the
/// device's default calibration both).
pub fn load(calibration: &Path) -> Result<Calibration<f64>> {
    Ok(calibration_file::read(calibration)?.calibration().clone())
}

/// Runs the rig on `pty` until `stop` is set or the duration ends; returns
/// the cycles run.
pub fn run_on(options: &SimOptions, mut pty: PtyPort, stop: &AtomicBool) -> Result<u64> {
    macro_rules! dispatch {
        ($($n:literal),*) => {
            match options.calibration.actuators.len() {
                $($n => run_rig::<$n>(options, &mut pty, stop),)*
                n => Err(Error::input(&options.calibration_path, None, None, format!("the virtual rig simulates 1 to 8 actuators, the calibration has {n}"))),
            }
        };
    }
    dispatch!(1, 2, 3, 4, 5, 6, 7, 8)
}

/// The ground truth of each frame sent, as CSV: what the monitor's log
/// should be compared with.
struct TruthLog {
    out: std::io::BufWriter<std::fs::File>,
    path: std::path::PathBuf,
}

impl TruthLog {
    fn create(path: &Path, n: usize) -> Result<Self> {
        let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
        let mut log = Self {
            out: std::io::BufWriter::new(file),
            path: path.to_path_buf(),
        };
        let mut header = String::from("seq,t_s");
        for i in 1..=n {
            header += &format!(",f{i}_mn");
        }
        header += ",fx_mn,fy_mn,tx_nmm,ty_nmm,dx_mm,dy_mm,thx_deg,thy_deg,tip_mm\n";
        log.write(header.as_bytes())?;
        Ok(log)
    }

    fn write(&mut self, bytes: &[u8]) -> Result<()> {
        self.out
            .write_all(bytes)
            .and_then(|()| self.out.flush())
            .map_err(|e| Error::io(&self.path, e))
    }

    fn row(
        &mut self,
        seq: u32,
        t_us: u64,
        truth: &virtual_rig::TruthSample,
        n: usize,
        lever_mm: f64,
    ) -> Result<()> {
        let mut line = format!("{seq},{}", t_us as f64 * 1e-6);
        let [dx, dy, thx, thy] = truth.deflection;
        let tail = [
            dx,
            dy,
            thx.to_degrees(),
            thy.to_degrees(),
            truth.tip_mm(lever_mm),
        ];
        let cells = truth.forces_mn[..n]
            .iter()
            .chain(&truth.wrench)
            .chain(&tail);
        for x in cells {
            line += &format!(",{x:.6}");
        }
        line.push('\n');
        self.write(line.as_bytes())
    }
}

fn run_rig<const N: usize>(
    options: &SimOptions,
    pty: &mut PtyPort,
    stop: &AtomicBool,
) -> Result<u64> {
    let mut rig: Rig<N> = Rig::new(
        options.calibration.clone(),
        &options.calibration,
        options.script,
        |config| config.settings = options.settings,
    )
    .map_err(|e| Error::input(&options.calibration_path, None, None, e))?;
    // A free-inflation run ends when its sweeps do.
    let duration_s = match (options.duration_s, options.script.free_inflation_s(N)) {
        (Some(d), Some(f)) => Some(d.min(f + 1.0)),
        (d, f) => d.or(f.map(|f| f + 1.0)),
    };
    let mut truth = options
        .truth
        .as_deref()
        .map(|p| TruthLog::create(p, N))
        .transpose()?;
    let start = Instant::now();
    let mut cycles = 0u64;
    let mut applied = vec![(false, false); options.faults.len()];
    while !stop.load(Ordering::Relaxed) {
        let t = start.elapsed();
        let t_s = t.as_secs_f64();
        if duration_s.is_some_and(|d| t_s >= d) {
            break;
        }
        for (plan, state) in options.faults.iter().zip(applied.iter_mut()) {
            if !state.0 && t_s >= plan.at_s {
                plan.fault.apply(&mut rig, plan.index, true);
                state.0 = true;
            }
            if !state.1 && plan.until_s.is_some_and(|u| t_s >= u) {
                plan.fault.apply(&mut rig, plan.index, false);
                state.1 = true;
            }
        }
        rig.time()
            .set_us(u64::try_from(t.as_micros()).unwrap_or(u64::MAX));
        if let Some(cycle) = rig.poll(pty) {
            cycles += 1;
            if let (Some(log), true) = (truth.as_mut(), cycle.sent) {
                let lever_mm = f64::from(rig.device().config().settings.lever_mm);
                log.row(cycle.seq, cycle.t_us, &rig.truth(cycle.t_us), N, lever_mm)?;
            }
        } else {
            // Nothing due: a conversion takes 5 ms, so 0.1 ms is plenty.
            std::thread::sleep(Duration::from_micros(100));
        }
    }
    Ok(cycles)
}

/// `otosense sim`: prints the pseudo-terminal's path, then runs.
pub fn run(options: &SimOptions) -> Result<()> {
    let pty = PtyPort::open()?;
    println!("{}", pty.path().display());
    let _ = std::io::stdout().flush();
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
        .map_err(|e| Error::Device(format!("cannot catch Ctrl-C: {e}")))?;
    let started = Instant::now();
    let cycles = run_on(options, pty, &stop)?;
    let seconds = started.elapsed().as_secs_f64();
    eprintln!(
        "sim: {cycles} cycles in {seconds:.1} s ({:.0} per second)",
        cycles as f64 / seconds.max(1e-9)
    );
    Ok(())
}

//! Computes the test vectors on the host, from the repository's own sample
//! calibration and recordings, with the very crates the host tool uses: the
//! binary checks the M7's results against these, so there is one source of
//! truth and nothing to keep in step by hand. Also links for QEMU's
//! mps2-an500 (`memory.x`).

#[allow(dead_code)]
#[path = "src/vectors.rs"]
mod vectors;

use estimator_core::hysteresis::Branch;
use std::{error::Error, fs, io::Read, path::Path};

use estimator_core::{
    Actuator, Calibration, ContactState, Curve, Estimator, Filter, History, MAX_ACTUATORS, Preload,
    Reading, Settings, Status, calibration::CALIBRATION_VERSION, filter,
};
use heapless::String;
use vectors::{CalibrationVector, Outcome, StepVector, Validation, frame};

type Result<T> = std::result::Result<T, Box<dyn Error>>;

include!("../data/sample/trials.rs");

/// Rows of each trial the step vectors take.
const ROWS_PER_TRIAL: usize = 32;
/// Actuators of the soft calibration whose stiffness falls past the range.
const SOFT: usize = 3;
/// Every actuator's volume moving.
const ALL_MOVING: u8 = 0x3f;

fn main() -> Result<()> {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Path::new(&std::env::var("OUT_DIR")?).to_path_buf();
    link(manifest, &out)?;

    let sample = manifest.join("../data/sample");
    let calibration_path = sample.join("calibration.toml");
    println!("cargo:rerun-if-changed={}", calibration_path.display());
    let text = fs::read_to_string(&calibration_path)?;
    let estimator = calfile::parse(&text).map_err(|e| format!("calibration.toml: {e}"))?;
    let sample_cal = estimator.calibration().clone();
    if sample_cal.actuators.len() != 6 {
        return Err("the vectors are written for the sample's six actuators".into());
    }
    let soft = soft_calibration(&sample_cal)?;

    // The blob a host upload carries: the device's calibration, postcard.
    fs::write(
        out.join("calibration.postcard"),
        postcard::to_stdvec(&sample_cal.cast::<f32>())?,
    )?;

    // The first three are the calibrations the step vectors estimate with.
    let mut no_model = sample_cal.clone();
    no_model
        .actuators
        .iter_mut()
        .for_each(|a| a.error_model.clear());
    let mut calibrations = vec![
        ("sample", sample_cal.clone()),
        ("soft actuator 1", soft.clone()),
        ("no error model", no_model),
    ];
    calibrations.extend(invalid_calibrations(&sample_cal));
    let mut bytes = Vec::new();
    for (label, c) in &calibrations {
        let device = c.cast::<f32>();
        let expected = Validation::of(&device.validate());
        write(
            &mut bytes,
            &CalibrationVector {
                label: label_of(label)?,
                calibration: device,
                expected,
            },
        )?;
    }
    fs::write(out.join("calibrations.postcard"), &bytes)?;

    let mut cases = Vec::new();
    let device = Estimator::new(sample_cal.cast::<f32>())
        .map_err(|e| format!("f32 sample calibration refused: {e}"))?;
    let rows = trial_rows(&sample, &device)?;
    // Vector 0 is the typical reading the instruction count reports: the
    // middle of trans_1, every actuator inflated and the robot deflected.
    let typical = rows
        .iter()
        .find(|row| row.label == "trans_1 row 1002")
        .cloned()
        .ok_or("trans_1 has no row 1002")?;
    let first = Case::new(0, None, typical.label.clone(), typical.reading);
    cases.push(
        first
            .with(typical.preload.clone(), typical.contact)
            .filtered(&typical),
    );
    for (i, row) in rows.into_iter().enumerate() {
        // Every fifth row with the paper's threshold of 0 mN, the rest with
        // the noise floors; every third with the volumes moving.
        let threshold = (i % 5 == 4).then_some(0.0);
        let case = Case::new(0, threshold, row.label.clone(), row.reading);
        let mut case = case.with(row.preload.clone(), row.contact).filtered(&row);
        if i % 3 == 1 {
            case.moving = ALL_MOVING;
        }
        cases.push(case);
    }
    cases.extend(edge_cases(&typical.reading, &soft)?);
    cases.extend(contact_loss_cases(&typical.reading, &sample_cal, &device)?);

    let mut bytes = Vec::new();
    for (seq, case) in cases.iter().enumerate() {
        let cal64 = &calibrations[usize::from(case.calibration)].1;
        write(&mut bytes, &case.vector(seq as u32, cal64)?)?;
    }
    fs::write(out.join("steps.postcard"), &bytes)?;
    Ok(())
}

/// Puts `memory.x` on the linker's path and links with cortex-m-rt's script,
/// for the device target only.
fn link(manifest: &Path, out: &Path) -> Result<()> {
    println!(
        "cargo:rerun-if-changed={}",
        manifest.join("memory.x").display()
    );
    if std::env::var("CARGO_CFG_TARGET_OS")? != "none" {
        return Ok(());
    }
    fs::copy(manifest.join("memory.x"), out.join("memory.x"))?;
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rustc-link-arg-bins=--nmagic");
    println!("cargo:rustc-link-arg-bins=-Tlink.x");
    Ok(())
}

fn write<T: serde::Serialize>(bytes: &mut Vec<u8>, value: &T) -> Result<()> {
    bytes.extend(postcard::to_stdvec(value)?);
    Ok(())
}

fn label_of(text: &str) -> Result<String<{ vectors::LABEL_MAX }>> {
    String::try_from(text).map_err(|_| format!("label too long: {text}").into())
}

/// A reading to estimate, with the settings and calibration to use.
struct Case {
    calibration: u8,
    threshold_mn: Option<f32>,
    moving: u8,
    label: std::string::String,
    reading: Reading<f32>,
    /// The preloads learnt before this reading.
    preload: Preload<f32>,
    /// The contact history before this reading.
    contact: ContactState,
    /// The filter's state before this reading.
    filter: Filter<f32>,
    /// Microseconds since the reading before.
    elapsed_us: u32,
    /// The branches the step sees; `None`: the volumes stood still since
    /// the reading before.
    branch: Option<Branch<f32>>,
    /// The exact status and (if given) alarm an edge case must come out with.
    must: Option<(Status, Option<bool>)>,
}

impl Case {
    fn new(
        calibration: u8,
        threshold_mn: Option<f32>,
        label: impl Into<std::string::String>,
        reading: Reading<f32>,
    ) -> Self {
        Self {
            calibration,
            threshold_mn,
            moving: 0,
            label: label.into(),
            reading,
            preload: Preload::default(),
            contact: ContactState::default(),
            filter: Filter::default(),
            elapsed_us: SAMPLE_PERIOD_US,
            branch: None,
            must: None,
        }
    }

    fn with(self, preload: Preload<f32>, contact: ContactState) -> Self {
        Self {
            preload,
            contact,
            ..self
        }
    }

    /// With the filter's state the trial's rows before left.
    fn filtered(self, row: &TrialRow) -> Self {
        Self {
            filter: row.filter.clone(),
            elapsed_us: row.elapsed_us,
            branch: Some(row.branch),
            ..self
        }
    }

    fn must(self, status: Status, alarm: bool) -> Self {
        Self {
            must: Some((status, Some(alarm))),
            ..self
        }
    }

    /// A case whose status is known but whose alarm is the tip's.
    fn must_status(self, status: Status) -> Self {
        Self {
            must: Some((status, None)),
            ..self
        }
    }

    /// Estimates on the host, in f32 as the device does and in f64 as the
    /// reference (the same calibration and reading, widened), and frames
    /// the f32 estimate.
    fn vector(&self, seq: u32, cal64: &Calibration<f64>) -> Result<StepVector> {
        // The reference computes in f64 on the numbers the device holds.
        let cal32 = cal64.cast::<f32>();
        let branch = self.branch.unwrap_or_else(|| {
            let (mut b, v) = (Branch::default(), &self.reading.volumes_ul);
            b.update(&cal32, v, v, self.elapsed_us);
            b
        });
        let reference = Estimator::<f64>::new(cal32.cast())
            .map_err(|e| format!("{}: calibration refused: {e}", self.label))?;
        let device = Estimator::<f32>::new(cal32)
            .map_err(|e| format!("{}: f32 calibration refused: {e}", self.label))?;
        let settings = Settings::<f32> {
            contact_threshold_mn: self.threshold_mn,
            ..Settings::default()
        };
        let settings64 = Settings::<f64> {
            contact_threshold_mn: self.threshold_mn.map(f64::from),
            ..Settings::default()
        };
        let reading64 = Reading {
            volumes_ul: self.reading.volumes_ul.map(f64::from),
            pressures_kpa: self.reading.pressures_kpa.map(f64::from),
        };
        let mut after = self.preload.clone();
        let mut contact_after = self.contact;
        let mut host = device.step(
            &settings,
            &self.reading,
            self.moving,
            &branch,
            &mut after,
            &mut contact_after,
        );
        let mut filter_after = self.filter.clone();
        filter_after.apply(&settings, self.elapsed_us, &mut host);
        if let Some((status, alarm)) = self.must
            && (host.status != status || alarm.is_some_and(|a| a != host.alarm))
        {
            let (got, must) = ((host.status, host.alarm), (status, alarm));
            let label = &self.label;
            return Err(
                format!("{label}: (status, alarm) {got:?}, the case is for {must:?}").into(),
            );
        }
        let mut buf = [0u8; protocol::MAX_DEVICE_FRAME_LEN];
        let message = frame(seq, &self.reading, &host, device.len());
        let encoded = protocol::encode(&message, &mut buf).map_err(|_| "frame too long")?;
        Ok(StepVector {
            label: label_of(&self.label)?,
            calibration: self.calibration,
            threshold_mn: self.threshold_mn,
            moving: self.moving,
            volumes_ul: self.reading.volumes_ul,
            pressures_kpa: self.reading.pressures_kpa,
            host: Outcome::of(&host),
            reference: Outcome::of(&{
                let mut e = reference.step(
                    &settings64,
                    &reading64,
                    self.moving,
                    &branch.cast(),
                    &mut self.preload.cast(),
                    &mut { self.contact },
                );
                self.filter
                    .cast::<f64>()
                    .apply(&settings64, self.elapsed_us, &mut e);
                e
            }),
            preload: self.preload.clone(),
            preload_after: after,
            contact: self.contact,
            contact_after,
            filter: self.filter.clone(),
            elapsed_us: self.elapsed_us,
            branch,
            filter_after,
            frame: heapless::Vec::from_slice(encoded).map_err(|_| "frame too long")?,
        })
    }
}

/// The trials the step vectors are drawn from, in this order: every
/// translation and rotation of the sample, then one contact depth (the
/// others take the same paths through the step) and the drift trial, which
/// repeats that depth with the sensors off their calibrated ambient.
fn vector_trials() -> Result<Vec<&'static str>> {
    let depth = DRIFT_TRIAL
        .strip_prefix("drift_")
        .ok_or("the drift trial is not named drift_<depth>")?;
    let contact = TRIALS
        .into_iter()
        .find(|t| t.strip_prefix("contact_") == Some(depth))
        .ok_or_else(|| format!("no contact trial at the depth of {DRIFT_TRIAL}"))?;
    let moved = TRIALS.into_iter().filter(|t| !t.starts_with("contact_"));
    Ok(moved.chain([contact, DRIFT_TRIAL]).collect())
}

/// The sample trials' period (µs): the time the edge cases take.
const SAMPLE_PERIOD_US: u32 = 10_000;

/// A trial row: its label, its reading, and the state the rows before it
/// left (the preloads learnt, the contact history, the filter) with the
/// time since the last.
#[derive(Clone)]
struct TrialRow {
    label: std::string::String,
    reading: Reading<f32>,
    preload: Preload<f32>,
    contact: ContactState,
    filter: Filter<f32>,
    elapsed_us: u32,
    /// The branches the step sees at this reading (taken in with it).
    branch: Branch<f32>,
}

/// Evenly spaced rows of each trial, as the host parses them (f64, then f32),
/// each with the preloads learnt by the rows before it (the whole trial
/// stepped through `estimator` as the device steps it).
fn trial_rows(sample: &Path, estimator: &Estimator<f32>) -> Result<Vec<TrialRow>> {
    let mut rows = Vec::new();
    for name in vector_trials()? {
        let path = sample.join(format!("{name}.csv.gz"));
        println!("cargo:rerun-if-changed={}", path.display());
        let mut text = std::string::String::new();
        flate2::read::GzDecoder::new(fs::File::open(&path)?).read_to_string(&mut text)?;
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().ok_or("empty trial")?.split(',').collect();
        let column = |name: std::string::String| {
            header
                .iter()
                .position(|h| *h == name)
                .ok_or(format!("{}: no column {name}", path.display()))
        };
        let t = column("t_s".into())?;
        let mut v = [0; 6];
        let mut p = [0; 6];
        for i in 0..6 {
            v[i] = column(format!("v{}_ul", i + 1))?;
            p[i] = column(format!("p{}_kpa", i + 1))?;
        }
        let body: Vec<&str> = lines.collect();
        let stride = (body.len() / ROWS_PER_TRIAL).max(1);
        let picked =
            |i: usize| i == 1000 || (i.is_multiple_of(stride) && i / stride < ROWS_PER_TRIAL);
        let mut history = History::default();
        let (mut filter, mut last_t_s) = (Filter::default(), None);
        for (index, line) in body.iter().enumerate() {
            let cells: Vec<&str> = line.split(',').collect();
            let cell = |c: usize| -> Result<f32> {
                match cells.get(c).map(|s| s.trim()) {
                    None | Some("") => Ok(f32::NAN),
                    Some(s) => Ok(s.parse::<f64>()? as f32),
                }
            };
            let mut reading = Reading::default();
            for i in 0..6 {
                reading.volumes_ul[i] = cell(v[i])?;
                reading.pressures_kpa[i] = cell(p[i])?;
            }
            let t_s: f64 = cells.get(t).ok_or("no t_s")?.trim().parse()?;
            let elapsed_us = filter::elapsed_us(last_t_s, t_s);
            last_t_s = Some(t_s);
            let before = (
                history.preload().clone(),
                *history.contact(),
                filter.clone(),
            );
            let mut e = history.step(estimator, &Settings::default(), &reading, elapsed_us);
            filter.apply(&Settings::default(), elapsed_us, &mut e);
            if !picked(index) {
                continue;
            }
            rows.push(TrialRow {
                // Line numbers as a person counts them, header = 1.
                label: format!("{name} row {}", index + 2),
                reading,
                preload: before.0,
                contact: before.1,
                filter: before.2,
                elapsed_us,
                branch: *history.branch(),
            });
        }
    }
    Ok(rows)
}

/// The sample calibration with the stiffness of actuators 1–3 (one ring)
/// falling past their characterised range to below zero at full volume:
/// valid (positive over the range), but as that ring inflates beyond the
/// range only the other ring holds the robot, and three actuators cannot
/// resist four wrench components: `K` nears singular, then is indefinite.
fn soft_calibration(sample: &Calibration<f64>) -> Result<Calibration<f64>> {
    let mut soft = sample.clone();
    for a in soft.actuators.iter_mut().take(SOFT) {
        let k = &mut a.stiffness_n_per_mm;
        k.knots.push(a.max_volume_ul).map_err(|_| "knots full")?;
        k.values.push(-0.2).map_err(|_| "knots full")?;
        k.slopes.push(0.0).map_err(|_| "knots full")?;
    }
    Ok(soft)
}

/// The volume past the range where `a`'s stiffness falls to `k_n_per_mm`
/// (bisection; a soft actuator's falls monotonically to below zero).
fn soft_volume(a: &Actuator<f64>, k_n_per_mm: f64) -> Result<f32> {
    let k = |v: f64| a.stiffness_n_per_mm.eval(v);
    let (mut lo, mut hi) = (a.volume_range_ul[1], a.max_volume_ul);
    if !(k(lo) > k_n_per_mm && k(hi) < k_n_per_mm) {
        return Err("soft stiffness does not fall to the target".into());
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if k(mid) > k_n_per_mm {
            lo = mid
        } else {
            hi = mid
        }
    }
    Ok(lo as f32)
}

/// Calibrations that validation must refuse, one per rule.
fn invalid_calibrations(sample: &Calibration<f64>) -> Vec<(&'static str, Calibration<f64>)> {
    let with = |f: &dyn Fn(&mut Calibration<f64>)| {
        let mut c = sample.clone();
        f(&mut c);
        c
    };
    vec![
        (
            "a later version",
            with(&|c| c.version = CALIBRATION_VERSION + 1),
        ),
        ("no actuators", with(&|c| c.actuators.clear())),
        (
            "sensor range reversed",
            with(&|c| c.sensor_range_kpa = [172.0, 0.0]),
        ),
        ("ambient 0", with(&|c| c.actuators[1].ambient_kpa = 0.0)),
        (
            "volume range beyond max",
            with(&|c| c.actuators[2].volume_range_ul[1] = 800.0),
        ),
        (
            "negative noise floor",
            with(&|c| c.actuators[3].noise_floor_mn = -1.0),
        ),
        (
            "NaN knot",
            with(&|c| c.actuators[4].p_int_gauge_kpa.knots[2] = f64::NAN),
        ),
        (
            "unordered knots",
            with(&|c| c.actuators[5].transmission_mn_per_kpa.knots.swap(1, 2)),
        ),
        (
            "short slopes",
            with(&|c| {
                c.actuators[0].stiffness_n_per_mm.slopes.pop();
            }),
        ),
        (
            "negative transmission",
            with(&|c| c.actuators[2].transmission_mn_per_kpa = Curve::constant(400.0, -3.0)),
        ),
        ("NaN angle", with(&|c| c.actuators[3].phi_deg = f64::NAN)),
        (
            "negative noise",
            with(&|c| c.actuators[1].error_model[2].pressure_noise_kpa = -0.1),
        ),
        (
            "error levels unordered",
            with(&|c| c.actuators[4].error_model.swap(0, 3)),
        ),
        (
            "all angles equal",
            with(&|c| c.actuators.iter_mut().for_each(|a| a.phi_deg = 90.0)),
        ),
    ]
}

/// Readings at and beyond every edge the step guards, built on the typical
/// reading, each with the status it must raise (checked here, so that every
/// case tests what its label says): missing and non-finite values, huge and
/// negative ones, volumes outside the characterised range, thresholds, an
/// alarm, a near-singular and an indefinite `K`.
fn edge_cases(typical: &Reading<f32>, soft: &Calibration<f64>) -> Result<Vec<Case>> {
    let edit = |label: &str, f: &dyn Fn(&mut Reading<f32>), must: (Status, bool)| {
        let mut r = *typical;
        f(&mut r);
        Case::new(0, None, label, r).must(must.0, must.1)
    };
    // Any flag raises the alarm; with none, only the tip beyond the radius.
    let fault = (Status::SENSOR_FAULT, true);
    let range = (Status::VOLUME_OUT_OF_RANGE, true);
    let (ok, unsafe_tip) = ((Status::empty(), false), (Status::empty(), true));
    let mut cases = vec![
        edit(
            "missing pressure 5",
            &|r| r.pressures_kpa[4] = f32::NAN,
            fault,
        ),
        edit("missing volume 2", &|r| r.volumes_ul[1] = f32::NAN, fault),
        edit("all missing", &|r| *r = Reading::default(), fault),
        edit(
            "+inf pressure 1",
            &|r| r.pressures_kpa[0] = f32::INFINITY,
            fault,
        ),
        edit(
            "-inf volume 3",
            &|r| r.volumes_ul[2] = f32::NEG_INFINITY,
            fault,
        ),
        edit("1e30 pressure 6", &|r| r.pressures_kpa[5] = 1e30, fault),
        edit("1e30 volume 4", &|r| r.volumes_ul[3] = 1e30, range),
        edit("negative pressure 2", &|r| r.pressures_kpa[1] = -5.0, fault),
        edit("negative volume 6", &|r| r.volumes_ul[5] = -10.0, range),
        edit(
            "pressure at sensor max",
            &|r| r.pressures_kpa[2] = 172.369,
            unsafe_tip,
        ),
        edit("volume below range 1", &|r| r.volumes_ul[0] = 100.0, range),
        edit("volume above range 5", &|r| r.volumes_ul[4] = 740.0, range),
        // Nothing pressed: nothing holds the robot.
        edit(
            "all at ambient",
            &|r| r.pressures_kpa = [101.3; MAX_ACTUATORS],
            (Status::CONTACT_LOST, true),
        ),
        edit(
            "hard push on 1",
            &|r| r.pressures_kpa[0] += 40.0,
            unsafe_tip,
        ),
        edit(
            "subnormal pressure 4",
            &|r| r.pressures_kpa[3] = f32::MIN_POSITIVE / 4.0,
            unsafe_tip,
        ),
        edit(
            "volume on a knot 2",
            &|r| r.volumes_ul[1] = 475.0,
            unsafe_tip,
        ),
    ];
    let mut paper = edit("paper threshold 0", &|_| {}, ok);
    paper.threshold_mn = Some(0.0);
    cases.push(paper);
    // Every membrane pressed but read as free: then nothing holds the robot.
    let mut high = edit("threshold 1000 mN", &|_| {}, (Status::CONTACT_LOST, true));
    high.threshold_mn = Some(1000.0);
    cases.push(high);
    // The soft calibration: K near singular, then indefinite, as one ring
    // inflates past the range.
    // A calibration from before error models: estimated, but not safe.
    cases.push(Case::new(2, None, "no error model", *typical).must(Status::NO_ERROR_MODEL, true));
    cases.push(Case::new(1, None, "soft: in range", *typical).must(Status::empty(), false));
    for (label, k) in [
        ("soft: K near singular", 1e-4),
        ("soft: K indefinite", -0.05),
    ] {
        let mut r = *typical;
        for (v, a) in r.volumes_ul.iter_mut().zip(&soft.actuators).take(SOFT) {
            *v = soft_volume(a, k)?;
        }
        let must = Status::VOLUME_OUT_OF_RANGE | Status::ILL_CONDITIONED;
        cases.push(Case::new(1, None, label, r).must(must, true));
    }
    Ok(cases)
}

/// Actuators that lose the lumen, on the typical reading: one reading its
/// free-inflation pressure (at the threshold's edge: counted both ways),
/// one well below it (surely free), one at its noise floor (uncertain),
/// and a whole ring free (the other cannot hold the robot's tilt); `device`
/// is `calibration` as the device runs it.
fn contact_loss_cases(
    typical: &Reading<f32>,
    calibration: &Calibration<f64>,
    device: &Estimator<f32>,
) -> Result<Vec<Case>> {
    // The pressure at which actuator `i`'s force is `f_mn`.
    let at = |r: &Reading<f32>, i: usize, f_mn: f64| {
        let a = &calibration.actuators[i];
        let v = f64::from(r.volumes_ul[i]);
        let p =
            a.ambient_kpa + a.p_int_gauge_kpa.eval(v) + f_mn / a.transmission_mn_per_kpa.eval(v);
        p as f32
    };
    let free = |actuators: &[usize], f_mn: &dyn Fn(usize) -> f64| {
        let mut r = *typical;
        for &i in actuators {
            r.pressures_kpa[i] = at(&r, i, f_mn(i));
        }
        r
    };
    let floor = |i: usize| calibration.actuators[i].noise_floor_mn;
    let case = |label: &str, r: Reading<f32>| Case::new(0, None, label, r);
    let mut moving = case("lost 4, moving", free(&[3], &|_| 0.0));
    moving.moving = ALL_MOVING;
    // The typical reading held long enough for its preloads to be learnt.
    let mut history = History::default();
    for _ in 0..2 * estimator_core::motion::MOVED_READINGS {
        history.step(device, &Settings::default(), typical, 0);
    }
    let (learnt, held) = (history.preload().clone(), *history.contact());
    if learnt.learnt().is_none() {
        return Err("the typical reading learnt no preloads".into());
    }
    let known = |label: &str, r: Reading<f32>| case(label, r).with(learnt.clone(), held);
    Ok(vec![
        case("lost 4", free(&[3], &|_| 0.0)).must_status(Status::empty()),
        case("lost 4, well below", free(&[3], &|_| -200.0)).must_status(Status::empty()),
        case("4 at its noise floor", free(&[3], &floor)).must_status(Status::empty()),
        moving.must_status(Status::empty()),
        case("lost 1, 2, 3", free(&[0, 1, 2], &|_| -200.0)).must(Status::CONTACT_LOST, true),
        case("lost 1, 2, 3 uncertain", free(&[0, 1, 2], &floor)).must(Status::CONTACT_LOST, true),
        known("lost 4, preloads learnt", free(&[3], &|_| 0.0)).must_status(Status::empty()),
        known("4 at its floor, preloads learnt", free(&[3], &floor)).must_status(Status::empty()),
        known(
            "lost 1, 2, 3, preloads learnt",
            free(&[0, 1, 2], &|_| -200.0),
        )
        .must(Status::CONTACT_LOST, true),
    ])
}

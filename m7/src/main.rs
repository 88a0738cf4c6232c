//! The otosense core on the Cortex-M7 instruction set, under QEMU's
//! mps2-an500 (`cargo xtask qemu`). On vectors the host computed at build
//! time it checks the estimate step, calibration validation and frame
//! encoding against the host's results, then counts their instructions and
//! measures their stack. Prints one line per finding over semihosting and
//! exits non-zero on any mismatch.
#![no_std]
#![no_main]

mod boot;
mod check;
mod icount;
mod say;
mod stack;
mod step;
mod vectors;

use core::hint::black_box;

use cortex_m_rt::entry;
use cortex_m_semihosting::debug;
use estimator_core::{Calibration, Estimate, Estimator, Filter, Reading, Settings};
use heapless::{String, Vec};
use protocol::{DeviceMessage, MAX_DEVICE_FRAME_LEN};
use serde::de::DeserializeOwned;

use crate::{
    icount::Counter,
    say::say,
    vectors::{CalibrationVector, Outcome, StepVector, Validation, frame},
};

static CALIBRATIONS: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/calibrations.postcard"));
static STEPS: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/steps.postcard"));
/// The sample calibration as an upload carries it.
static BLOB: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/calibration.postcard"));

/// Calibrations the step vectors use: the first ones of `CALIBRATIONS`.
const ESTIMATORS: usize = 3;
/// Mismatches printed in full; the rest are only counted.
const SHOWN: u32 = 20;

#[entry]
fn main() -> ! {
    let ok = match run() {
        Ok(ok) => ok,
        Err(e) => {
            say!("error {e}");
            false
        }
    };
    exit(ok)
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    say!("error panic: {info}");
    exit(false)
}

/// Ends the run with semihosting's exit code, QEMU's own.
fn exit(ok: bool) -> ! {
    debug::exit(if ok {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    // Reached only without a semihosting host.
    loop {
        cortex_m::asm::wfi();
    }
}

/// Postcard values one after another, as `build.rs` wrote them.
fn each<T: DeserializeOwned>(
    mut bytes: &'static [u8],
) -> impl Iterator<Item = Result<T, &'static str>> {
    core::iter::from_fn(move || {
        if bytes.is_empty() {
            return None;
        }
        Some(match postcard::take_from_bytes::<T>(bytes) {
            Ok((value, rest)) => {
                bytes = rest;
                Ok(value)
            }
            Err(_) => {
                bytes = &[];
                Err("vectors do not decode")
            }
        })
    })
}

/// The whole check, step by step; whether everything matched the host.
fn run() -> Result<bool, &'static str> {
    let peripherals = cortex_m::Peripherals::take().ok_or("peripherals taken")?;
    let mut counter = Counter::new(peripherals.SYST);
    let (estimators, validation_failures) = check_validations()?;
    let sample = estimators.first().ok_or("no calibrations")?;
    let steps = check_steps(&estimators, &mut counter)?;
    check_counter(&mut counter)?;
    report_step_costs(&steps);
    let upload_failures =
        measure_operations(&mut counter, sample.calibration(), steps.typical_frame)?;
    let boot_failures = measure_boot()?;
    let failures = validation_failures + steps.failures + upload_failures + boot_failures;
    say!("done {failures}");
    Ok(failures == 0)
}

/// Validates every calibration vector and compares with the host's
/// validation; the first [`ESTIMATORS`] become the step vectors' estimators.
/// Returns those and the count of mismatches.
fn check_validations() -> Result<(Vec<Estimator<f32>, ESTIMATORS>, u32), &'static str> {
    let mut estimators = Vec::new();
    let (mut validations, mut failures) = (0u32, 0u32);
    for vector in each::<CalibrationVector>(CALIBRATIONS) {
        let vector = vector?;
        validations += 1;
        failures += u32::from(!validation_matches(&vector));
        if !estimators.is_full() {
            let estimator =
                Estimator::new(vector.calibration).map_err(|_| "step calibration refused")?;
            let _ = estimators.push(estimator);
        }
    }
    say!("vectors validation {validations} mismatches {failures}");
    Ok((estimators, failures))
}

/// Whether validating `vector`'s calibration here gives the host's result;
/// prints the difference if not.
fn validation_matches(vector: &CalibrationVector) -> bool {
    let got = Validation::of(&vector.calibration.validate());
    let same = got == vector.expected;
    if !same {
        say!(
            "mismatch validation {}: m7 {:?} host {:?}",
            vector.label,
            got,
            vector.expected
        );
    }
    same
}

/// What the step vectors gave: their mismatches, and the step's costs.
struct Steps {
    /// Vectors whose estimate or frame differs from the host's.
    failures: u32,
    /// Instructions of the first vector's step, the typical reading.
    typical_insns: u32,
    /// The typical reading's frame, for the encode count.
    typical_frame: DeviceMessage,
    /// Instructions of the costliest step, and its vector's label.
    worst: (u32, String<{ vectors::LABEL_MAX }>),
    /// Deepest stack of any step.
    stack_bytes: usize,
}

/// Runs the step on every step vector, checks its estimate and its frame
/// against the host's, and counts its instructions and stack.
fn check_steps(
    estimators: &[Estimator<f32>],
    counter: &mut Counter,
) -> Result<Steps, &'static str> {
    let mut tally = check::Tally::new();
    let (mut frames, mut frame_failures) = (0u32, 0u32);
    let mut worst = (0u32, String::new());
    let mut stack_bytes = 0usize;
    let mut typical = None;
    let mut buf = [0u8; MAX_DEVICE_FRAME_LEN];
    for (seq, vector) in each::<StepVector>(STEPS).enumerate() {
        let vector: StepVector = vector?;
        let estimator = estimators
            .get(usize::from(vector.calibration))
            .ok_or("vector names no calibration")?;
        let settings = Settings {
            contact_threshold_mn: vector.threshold_mn,
            ..Settings::default()
        };
        let reading = vector.reading();
        let mut carried = carried_before(&vector);
        let estimate = step::step(
            estimator,
            &settings,
            &reading,
            vector.moving,
            &mut carried,
            vector.elapsed_us,
        );
        check_estimate(&mut tally, &vector, &estimate);
        let step::Carried {
            preload,
            contact,
            filter,
            branch: _,
        } = carried;
        if preload != vector.preload_after {
            say!("mismatch preload {}", vector.label);
            frame_failures += 1;
        }
        if contact != vector.contact_after {
            say!("mismatch contact {}", vector.label);
            frame_failures += 1;
        }
        if !same_bits(&filter, &vector.filter_after) {
            say!("mismatch filter {}", vector.label);
            frame_failures += 1;
        }
        let message = frame(seq as u32, &reading, &estimate, estimator.len());
        frames += 1;
        frame_failures += u32::from(!frame_matches(&vector, &message, &mut buf)?);
        let (insns, bytes) = measure_step(counter, estimator, settings, reading, &vector)?;
        if insns > worst.0 {
            worst = (insns, vector.label.clone());
        }
        stack_bytes = stack_bytes.max(bytes);
        if typical.is_none() {
            say!("typical {}", vector.label);
            typical = Some((insns, message));
        }
    }
    tally.report();
    say!("vectors frames {frames} mismatches {frame_failures}");
    let (typical_insns, typical_frame) = typical.ok_or("no step vectors")?;
    Ok(Steps {
        failures: tally.failures + frame_failures,
        typical_insns,
        typical_frame,
        worst,
        stack_bytes,
    })
}

/// Compares the M7's estimate with the host's and the f64 reference; prints
/// the first [`SHOWN`] mismatches.
fn check_estimate(tally: &mut check::Tally, vector: &StepVector, estimate: &Estimate<f32>) {
    let m7 = Outcome::of(estimate);
    if let Some(what) = tally.add(&m7, &vector.host, &vector.reference)
        && tally.failures <= SHOWN
    {
        say!(
            "mismatch step {} {what}: m7 {:?} host {:?} ref {:?}",
            vector.label,
            m7,
            vector.host,
            vector.reference
        );
    }
}

/// Whether two filter states are the same to the bit (NaN, past the
/// robot's actuators, equals itself here).
fn same_bits(a: &Filter<f32>, b: &Filter<f32>) -> bool {
    let (mut x, mut y) = ([0u8; 256], [0u8; 256]);
    match (postcard::to_slice(a, &mut x), postcard::to_slice(b, &mut y)) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

/// Whether `message` encodes to the host's frame of `vector`, byte for
/// byte; prints both if not.
fn frame_matches(
    vector: &StepVector,
    message: &DeviceMessage,
    buf: &mut [u8],
) -> Result<bool, &'static str> {
    let encoded = protocol::encode(message, buf).map_err(|_| "frame too long")?;
    let same = encoded == vector.frame.as_slice();
    if !same {
        say!(
            "mismatch frame {}: m7 {:02x?} host {:02x?}",
            vector.label,
            encoded,
            vector.frame
        );
    }
    Ok(same)
}

/// Instructions and stack bytes of one step. `settings` and `reading` are
/// the closure's own, so the counted call reaches them through one
/// reference, not two: the count is the step's, not this harness's.
fn measure_step(
    counter: &mut Counter,
    estimator: &Estimator<f32>,
    settings: Settings<f32>,
    reading: Reading<f32>,
    vector: &StepVector,
) -> Result<(u32, usize), &'static str> {
    // The calls take the state on from each other (ticked, maybe learnt
    // once more): a copy per call would count the copy.
    let mut carried = carried_before(vector);
    let (moving, elapsed_us) = (vector.moving, vector.elapsed_us);
    let mut once = || {
        black_box(step::step(
            black_box(estimator),
            black_box(&settings),
            black_box(&reading),
            black_box(moving),
            black_box(&mut carried),
            black_box(elapsed_us),
        ));
    };
    let insns = counter
        .per_call(&mut once)
        .map_err(|_| "step count overflowed")?;
    let bytes = stack::used(&mut once).map_err(|_| "stack window exceeded")?;
    Ok((insns, bytes))
}

/// The step's state before `vector`'s reading, as the host had it.
fn carried_before(vector: &StepVector) -> step::Carried {
    step::Carried {
        preload: vector.preload.clone(),
        contact: vector.contact,
        filter: vector.filter.clone(),
        branch: vector.branch,
    }
}

/// The counting method's own check: a body of known length counted.
fn check_counter(counter: &mut Counter) -> Result<(), &'static str> {
    let check = icount::check(counter).map_err(|_| "check count overflowed")?;
    say!("count method_check {check} {}", icount::CHECK_INSNS);
    Ok(())
}

/// The step's typical and worst instructions and its deepest stack.
fn report_step_costs(steps: &Steps) {
    say!("count step_typical {}", steps.typical_insns);
    say!("count step_worst {} {}", steps.worst.0, steps.worst.1);
    say!("stack step {}", steps.stack_bytes);
}

/// Instructions and stack of the other operations, on the sample
/// calibration and the typical frame: validating, committing an upload
/// (checked once first: returns 1 if it fails), encoding a frame.
fn measure_operations(
    counter: &mut Counter,
    calibration: &Calibration<f32>,
    message: DeviceMessage,
) -> Result<u32, &'static str> {
    let mut failures = 0;
    let mut buf = [0u8; MAX_DEVICE_FRAME_LEN];
    let validate = &mut || {
        let _ = black_box(black_box(calibration).validate());
    };
    let encode = &mut || {
        let _ =
            black_box(protocol::encode(black_box(&message), black_box(&mut buf)).map(|f| f.len()));
    };
    count(counter, "validate", validate, "validate count overflowed")?;
    // What committing an upload takes: decode the blob into the device's
    // buffer, validate, swap it into the device's estimator; and the first
    // one, with no estimator yet to swap into.
    let n = calibration.actuators.len();
    let (mut staging, mut slot) = (Calibration::empty([f32::NAN; 2]), None);
    let (mut first_staging, mut first_slot) = (Calibration::empty([f32::NAN; 2]), None);
    if !load(n, &mut staging, &mut slot) {
        failures += 1;
        say!("mismatch upload: the sample calibration's blob does not decode and validate");
    }
    let upload = &mut || {
        black_box(load(n, &mut staging, &mut slot));
    };
    let upload_first = &mut || {
        first_slot = None;
        black_box(load(n, &mut first_staging, &mut first_slot));
    };
    count(counter, "upload", upload, "upload count overflowed")?;
    count(counter, "encode", encode, "encode count overflowed")?;
    measure_stacks([
        ("encode", encode),
        ("validate", validate),
        ("upload", upload),
        ("upload_first", upload_first),
    ])?;
    Ok(failures)
}

/// The firmware's commit of the sample's blob for `n` actuators, into the
/// caller's buffer and slot, as the device's own; whether it was taken.
fn load(n: usize, staging: &mut Calibration<f32>, slot: &mut Option<Estimator<f32>>) -> bool {
    firmware::device::load_calibration(black_box(BLOB), n, black_box(staging), black_box(slot))
        .is_ok()
}

/// The stack of making the device at boot, as `stack boot N`; returns 1
/// if the device refused the sample calibration.
fn measure_boot() -> Result<u32, &'static str> {
    let mut took = false;
    let bytes =
        stack::used(&mut || took = boot::make_device(BLOB)).map_err(|_| "stack window exceeded")?;
    say!("stack boot {bytes}");
    if !took {
        say!("mismatch boot: the device refused the sample calibration");
    }
    Ok(u32::from(!took))
}

/// Prints `f`'s instructions per call as `count NAME N`.
fn count(
    counter: &mut Counter,
    name: &str,
    f: &mut dyn FnMut(),
    overflowed: &'static str,
) -> Result<(), &'static str> {
    let insns = counter.per_call(f).map_err(|_| overflowed)?;
    say!("count {name} {insns}");
    Ok(())
}

/// Prints each operation's stack bytes as `stack NAME N`.
fn measure_stacks(operations: [(&str, &mut dyn FnMut()); 4]) -> Result<(), &'static str> {
    for (name, f) in operations {
        let bytes = stack::used(f).map_err(|_| "stack window exceeded")?;
        say!("stack {name} {bytes}");
    }
    Ok(())
}

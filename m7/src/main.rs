//! The otosense core on the Cortex-M7 instruction set, under QEMU's
//! mps2-an500 (`cargo xtask qemu`). On vectors the host computed at build
//! time it checks the estimate step, calibration validation and frame
//! encoding against the host's results, then counts their instructions and
//! measures their stack. Prints one line per finding over semihosting and
//! exits non-zero on any mismatch.
#![no_std]
#![no_main]

mod check;
mod icount;
mod say;
mod stack;
mod step;
mod vectors;

use core::hint::black_box;

use cortex_m_rt::entry;
use cortex_m_semihosting::debug;
use estimator_core::{Calibration, Estimator, Settings};
use heapless::Vec;
use protocol::MAX_DEVICE_FRAME_LEN;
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

fn run() -> Result<bool, &'static str> {
    let peripherals = cortex_m::Peripherals::take().ok_or("peripherals taken")?;
    let mut counter = Counter::new(peripherals.SYST);
    let mut failures = 0u32;

    // Validation, and the estimators of the step vectors.
    let mut estimators: Vec<Estimator<f32>, ESTIMATORS> = Vec::new();
    let (mut validations, mut validation_failures) = (0u32, 0u32);
    for vector in each::<CalibrationVector>(CALIBRATIONS) {
        let vector = vector?;
        validations += 1;
        let got = Validation::of(&vector.calibration.validate());
        if got != vector.expected {
            validation_failures += 1;
            say!(
                "mismatch validation {}: m7 {:?} host {:?}",
                vector.label,
                got,
                vector.expected
            );
        }
        if !estimators.is_full() {
            let estimator =
                Estimator::new(vector.calibration).map_err(|_| "step calibration refused")?;
            let _ = estimators.push(estimator);
        }
    }
    say!("vectors validation {validations} mismatches {validation_failures}");
    failures += validation_failures;
    let sample = estimators.first().ok_or("no calibrations")?;

    // The step and the frame, on every vector.
    let mut tally = check::Tally::new();
    let (mut frames, mut frame_failures) = (0u32, 0u32);
    let mut worst = (0u32, heapless::String::<{ vectors::LABEL_MAX }>::new());
    let mut step_stack = 0usize;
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
        let estimate = step::step(estimator, &settings, &reading);
        if let Some(what) = tally.add(&Outcome::of(&estimate), &vector.host, &vector.reference)
            && tally.failures <= SHOWN
        {
            say!(
                "mismatch step {} {what}: m7 {:?} host {:?} ref {:?}",
                vector.label,
                Outcome::of(&estimate),
                vector.host,
                vector.reference
            );
        }
        let message = frame(seq as u32, &reading, &estimate, estimator.len());
        frames += 1;
        let encoded = protocol::encode(&message, &mut buf).map_err(|_| "frame too long")?;
        if encoded != vector.frame.as_slice() {
            frame_failures += 1;
            say!(
                "mismatch frame {}: m7 {:02x?} host {:02x?}",
                vector.label,
                encoded,
                vector.frame
            );
        }

        let mut once = || {
            black_box(step::step(
                black_box(estimator),
                black_box(&settings),
                black_box(&reading),
            ));
        };
        let insns = counter
            .per_call(&mut once)
            .map_err(|_| "step count overflowed")?;
        if insns > worst.0 {
            worst = (insns, vector.label.clone());
        }
        let bytes = stack::used(&mut once).map_err(|_| "stack window exceeded")?;
        step_stack = step_stack.max(bytes);
        if typical.is_none() {
            say!("typical {}", vector.label);
            typical = Some((insns, message));
        }
    }
    tally.report();
    say!("vectors frames {frames} mismatches {frame_failures}");
    failures += tally.failures + frame_failures;
    let (step_insns, message) = typical.ok_or("no step vectors")?;

    // Instruction counts and stack of the other operations.
    let check = icount::check(&mut counter).map_err(|_| "check count overflowed")?;
    say!("count method_check {check} {}", icount::CHECK_INSNS);
    say!("count step_typical {step_insns}");
    say!("count step_worst {} {}", worst.0, worst.1);
    say!("stack step {step_stack}");
    let calibration = sample.calibration();
    let validate = &mut || {
        let _ = black_box(black_box(calibration).validate());
    };
    let encode = &mut || {
        let _ =
            black_box(protocol::encode(black_box(&message), black_box(&mut buf)).map(|f| f.len()));
    };
    let insns = counter
        .per_call(validate)
        .map_err(|_| "validate count overflowed")?;
    say!("count validate {insns}");
    // What committing an upload takes: decode the blob, validate, build.
    let upload = || {
        postcard::from_bytes::<Calibration<f32>>(black_box(BLOB)).map(|c| Estimator::new(c).is_ok())
    };
    if upload() != Ok(true) {
        failures += 1;
        say!("mismatch upload: the sample calibration's blob does not decode and validate");
    }
    let upload = &mut || {
        let _ = black_box(upload());
    };
    let insns = counter
        .per_call(upload)
        .map_err(|_| "upload count overflowed")?;
    say!("count upload {insns}");
    let insns = counter
        .per_call(encode)
        .map_err(|_| "encode count overflowed")?;
    say!("count encode {insns}");

    let operations: [(&str, &mut dyn FnMut()); 3] = [
        ("encode", encode),
        ("validate", validate),
        ("upload", upload),
    ];
    for (name, f) in operations {
        let bytes = stack::used(f).map_err(|_| "stack window exceeded")?;
        say!("stack {name} {bytes}");
    }
    say!("done {failures}");
    Ok(failures == 0)
}

//! Helpers shared by the whole-system tests: where the sample recording is,
//! and running the offline pipeline on it.

use std::path::{Path, PathBuf};

use otosense::cmd::{estimate, evaluate};

/// The sample recording shipped in the repository (gzip CSV).
pub fn sample(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../data/sample")
        .join(name)
}

include!("../../data/sample/trials.rs");

/// Estimates `trial` with `calibration` into `dir` and evaluates it against
/// its own reference columns.
pub fn estimate_and_evaluate(
    dir: &Path,
    calibration: &Path,
    trial: &str,
    threshold_mn: Option<f64>,
    zero: estimate::Zero,
) -> evaluate::Evaluation {
    let input = sample(&format!("{trial}.csv.gz"));
    let output = dir.join(format!("{trial}.estimates.csv"));
    let settings = estimator_core::Settings {
        contact_threshold_mn: threshold_mn.map(|t| t as f32),
        ..estimator_core::Settings::default()
    };
    estimate::run(calibration, &input, &output, &settings, zero).expect("estimate");
    let geometry = estimator_core::Geometry::paper();
    evaluate::evaluate(&output, &input, &geometry, &settings).expect("evaluate")
}

/// The `otosense` binary of this build (built first if it is not there:
/// `cargo test -p system-tests` alone does not build other packages' binaries).
/// Built once per test process: a test that starts the rig and then the
/// monitor must not wait between the two on a `cargo build`, which on a
/// busy machine, with the other tests' builds holding the target
/// directory's lock, can take longer than the rig's scripted faults wait.
pub fn otosense_bin() -> PathBuf {
    static BIN: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BIN.get_or_init(build_otosense).clone()
}

fn build_otosense() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // <target>/<profile>/deps/<test> → <target>/<profile>/otosense
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target layout")
        .to_path_buf();
    let bin = profile_dir.join("otosense");
    let release = profile_dir.file_name().is_some_and(|n| n == "release");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut build = std::process::Command::new(cargo);
    build.args(["build", "--quiet", "-p", "host", "--bin", "otosense"]);
    if release {
        build.arg("--release");
    }
    if let Some(target) = profile_dir.parent() {
        build.env("CARGO_TARGET_DIR", target);
    }
    let status = build.status().expect("run cargo build");
    assert!(status.success(), "cargo build -p host failed");
    bin
}

pub mod errors;
pub mod robots;

//! The rows' history measured: on the sample and on robots never seen
//! (`tests/src/robots.rs`: the three of `robots()` and the noisy and
//! coloured ones of `behaviours()`), each quantity's mean absolute error
//! with the filter off and on, against each trial's true reference, and
//! the bound's false alarms. Printed with `--nocapture`; what is asserted
//! is what was measured, with margin: on every robot no quantity worse by
//! more than 3 % (the AR(1) robot, whose noise second differences hardly
//! see, is filtered hardly at all: 1.005–1.009) and no unsafe row missed;
//! on every robot with white noise the tip and the deflection at most
//! 0.95 of the per-row error (measured 0.60–0.92).
//!
//! `cargo test --release -p system-tests --test filter -- --nocapture`

use std::path::{Path, PathBuf};

use estimator_core::Settings;
use otosense::cmd::{calibrate, estimate, evaluate};
use system_tests::{
    errors::{Errors, robot_dir},
    robots::{Robot, behaviours, robots},
    sample,
};

fn measure(calibration: &Path, trials: &[PathBuf], dir: &Path, filter: bool) -> Errors {
    let settings = Settings::<f32> {
        filter,
        ..Settings::default()
    };
    let geometry = estimator_core::Geometry::paper();
    let mut out = Errors::default();
    for (k, trial) in trials.iter().enumerate() {
        let output = dir.join(format!("{k}.{filter}.estimates.csv"));
        estimate::run(calibration, trial, &output, &settings, estimate::Zero::Auto)
            .expect("estimate");
        let e = evaluate::evaluate(&output, trial, &geometry, &settings).expect("evaluate");
        assert!(e.alarm.is_some(), "{}: an alarm check", trial.display());
        out.add(&e);
    }
    out
}

const QUANTITIES: [&str; 13] = [
    "dx_mm", "dy_mm", "thx_deg", "thy_deg", "tip_mm", "f1_mn", "f2_mn", "f3_mn", "fx_mn", "fy_mn",
    "tx_nmm", "ty_nmm", "f6_mn",
];

#[test]
fn the_filter_lowers_the_error_on_every_robot_and_misses_no_unsafe_row() {
    let temporary = tempfile::tempdir().unwrap();
    let sample_trials: Vec<PathBuf> = ["trans_1", "trans_2", "trans_3", "rot_1", "rot_2"]
        .iter()
        .map(|t| sample(&format!("{t}.csv.gz")))
        .collect();
    let mut cases: Vec<(String, PathBuf, Vec<PathBuf>, PathBuf)> = vec![(
        "sample".into(),
        sample("calibration.toml"),
        sample_trials,
        robot_dir(temporary.path(), "sample"),
    )];
    let noisy = ["AR(1) noise", "random walk", "3x play"];
    let chosen: Vec<Robot> = robots()
        .into_iter()
        .chain(behaviours().into_iter().filter(|r| noisy.contains(&r.name)))
        .collect();
    for robot in &chosen {
        let dir = robot_dir(temporary.path(), robot.name);
        let (inflation, loading) = robot.characterise(&dir);
        let calibration = dir.join("calibration.toml");
        calibrate::run(&inflation, &loading, None, &calibration).expect("calibrate");
        cases.push((robot.name.into(), calibration, robot.trials(&dir), dir));
    }
    print!("{:<14}", "robot");
    for q in QUANTITIES {
        print!(" {q:>8}");
    }
    println!(" {:>12} {:>12}", "false off", "false on");
    let mut failures = Vec::new();
    for (name, calibration, trials, dir) in &cases {
        let off = measure(calibration, trials, dir, false);
        let on = measure(calibration, trials, dir, true);
        print!("{name:<14}");
        for q in QUANTITIES {
            print!(" {:>8.3}", on.mae(q) / off.mae(q));
        }
        let share = |e: &Errors| 100.0 * e.false_share();
        println!(" {:>11.2}% {:>11.2}%", share(&off), share(&on));
        for q in QUANTITIES {
            let ratio = on.mae(q) / off.mae(q);
            if !(ratio <= 1.03) {
                failures.push(format!("{name} {q}: on/off {ratio:.3}"));
            }
        }
        let coloured = name == "AR(1) noise";
        for q in ["dx_mm", "dy_mm", "tip_mm"] {
            let ratio = on.mae(q) / off.mae(q);
            if !coloured && !(ratio <= 0.95) {
                failures.push(format!("{name} {q}: on/off {ratio:.3}, not lower"));
            }
        }
        if on.missed > 0 {
            failures.push(format!("{name}: {} unsafe rows missed", on.missed));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

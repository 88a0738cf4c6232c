//! Issue 17's judgement on the robots of `tests/src/robots.rs` (those of
//! `robots()` and `behaviours()` that calibrate), on their translation and
//! rotation trials and on trials whose volumes move in contact
//! (`contact_trials`): per trial kind and
//! quantity, the mean absolute error against each trial's true values of
//! `otosense` with the filter on (the default), with it off, and of the
//! oracle ([`Robot::oracle`]: the robot's true mid-hysteresis functions,
//! estimated row by row, filter off), printed as one table per robot with
//! each ratio to the oracle, beside contact accuracy and the bound's
//! alarms. The F/T reference's own noise, a floor no estimator's `fx`,
//! `fy` error passes, is measured against the wrench of the true forces
//! and printed above each table (the torques' reference is exact).
//!
//! What is asserted: the oracle is right (on each robot made noiseless and
//! without hysteresis, its errors are the recordings' rounding where the
//! volumes are held, and the curves' interpolation where they move); filter
//! on within stated factors of the oracle (the bars below, each met with
//! margin); no unsafe row missed with the filter on; and the list of
//! robots the bars do not judge ([`KNOWN`]) stays true.
//!
//! `cargo test --release -p system-tests --test oracle -- --nocapture`

use std::{
    collections::BTreeMap,
    path::{Path, PathBuf},
};

use estimator_core::{Geometry, Settings};
use otosense::{
    cmd::{calibrate, estimate, evaluate},
    table::Table,
};
use system_tests::{
    errors::{Errors, robot_dir},
    robots::{Hysteresis, Noise, Robot, behaviours, robots},
};

/// The three estimators compared, in the tables' order.
const ESTIMATORS: [&str; 3] = ["oracle", "off", "on"];

const QUANTITIES: [&str; 15] = [
    "dx_mm", "dy_mm", "thx_deg", "thy_deg", "tip_mm", "f1_mn", "f2_mn", "f3_mn", "f4_mn", "f5_mn",
    "f6_mn", "fx_mn", "fy_mn", "tx_nmm", "ty_nmm",
];

/// A trial's kind: its file name up to the first `_` (`trans`, `rot`).
fn kind(trial: &Path) -> String {
    let stem = trial.file_stem().and_then(|s| s.to_str()).unwrap_or("?");
    stem.split('_').next().unwrap_or(stem).to_string()
}

/// Per trial kind, per estimator (as [`ESTIMATORS`]), what it did.
type Table3 = BTreeMap<String, [Errors; 3]>;

/// Estimates each trial with the oracle (filter off) and the project's
/// calibration (filter off, then on), `threshold_mn` the contact
/// threshold (`None`: each actuator's noise floor), and evaluates each.
fn measure(
    oracle: &Path,
    project: &Path,
    trials: &[PathBuf],
    dir: &Path,
    threshold_mn: Option<f32>,
) -> Table3 {
    let geometry = Geometry::paper();
    let mut table = Table3::new();
    for (k, trial) in trials.iter().enumerate() {
        let runs = [(oracle, false), (project, false), (project, true)];
        let slots = table.entry(kind(trial)).or_default();
        for (slot, (calibration, filter)) in slots.iter_mut().zip(runs) {
            let settings = Settings::<f32> {
                filter,
                contact_threshold_mn: threshold_mn,
                ..Settings::default()
            };
            let output = dir.join(format!(
                "{k}.{}.{filter}.csv",
                slot_name(calibration, oracle)
            ));
            estimate::run(calibration, trial, &output, &settings, estimate::Zero::Auto)
                .expect("estimate");
            slot.add(&evaluate::evaluate(&output, trial, &geometry, &settings).expect("evaluate"));
        }
    }
    table
}

fn slot_name(calibration: &Path, oracle: &Path) -> &'static str {
    if calibration == oracle {
        "oracle"
    } else {
        "project"
    }
}

/// What the trials' reference shows of itself.
struct Reference {
    /// The F/T reference's own error: the MAE of its `fx`, `fy` against
    /// the wrench of the trials' true actuator forces (mN).
    floor_mn: [f64; 2],
    /// The least true actuator force of any row (mN).
    least_mn: f64,
}

fn reference(trials: &[PathBuf]) -> Reference {
    let geometry = Geometry::<f64>::paper();
    let (mut sum, mut rows, mut least_mn) = ([0.0; 2], 0.0, f64::INFINITY);
    for trial in trials {
        let t = Table::read(trial).expect("read trial");
        let col = |name: &str| t.header.require(name).expect("a reference column");
        let forces: Vec<usize> = (1..=6).map(|i| col(&format!("f{i}_mn"))).collect();
        let (fx, fy) = (col("fx_mn"), col("fy_mn"));
        for r in 0..t.len() {
            let f: Vec<f64> = forces
                .iter()
                .map(|&c| t.number(r, c).expect("a force"))
                .collect();
            least_mn = f.iter().copied().fold(least_mn, f64::min);
            let w = geometry.wrench(&f);
            sum[0] += (t.number(r, fx).expect("fx") - w[0]).abs();
            sum[1] += (t.number(r, fy).expect("fy") - w[1]).abs();
            rows += 1.0;
        }
    }
    Reference {
        floor_mn: sum.map(|s| s / rows),
        least_mn,
    }
}

/// The robot without noise of any kind and without hysteresis (the same
/// motion: its draws are the same, times zero).
fn quiet(mut r: Robot) -> Robot {
    r.noise_kpa = 0.0;
    r.force_noise_mn = 0.0;
    r.noise = Noise::White;
    r.loading_play = None;
    r.hysteresis = match r.hysteresis {
        Hysteresis::Moving { rate_ul_s, .. } => Hysteresis::Moving {
            kpa: 0.0,
            rate_ul_s,
        },
        Hysteresis::Play {
            span_ul, relax_s, ..
        } => Hysteresis::Play {
            kpa: 0.0,
            span_ul,
            relax_s,
        },
    };
    r
}

fn print_table(name: &str, floor: [f64; 2], table: &Table3) {
    println!(
        "\n== {name}: MAE against the truth; F/T reference's own MAE fx {:.3} mN, fy {:.3} mN",
        floor[0], floor[1]
    );
    println!(
        "{:<6} {:<8} {:>10} {:>10} {:>10} {:>8} {:>8}",
        "trials", "quantity", "oracle", "off", "on", "off/or", "on/or"
    );
    for (kind, runs) in table {
        for q in QUANTITIES {
            let [o, off, on] = [0, 1, 2].map(|k| runs[k].mae(q));
            println!(
                "{kind:<6} {q:<8} {o:>10.4} {off:>10.4} {on:>10.4} {:>8.3} {:>8.3}",
                off / o,
                on / o
            );
        }
        for (label, runs) in ESTIMATORS.iter().zip(runs) {
            println!(
                "{kind:<6} {label:<8} contact {:>7.3} %  false alarms {:>6.2} % ({} of {})  missed {} of {}",
                100.0 * runs.contact_accuracy(),
                100.0 * runs.false_share(),
                runs.false_alarms,
                runs.inside,
                runs.missed,
                runs.unsafe_rows
            );
        }
    }
}

/// Robots of `behaviours()` with white noise where the oracle is not the
/// whole truth less noise and free hysteresis, or the calibration misses
/// a part of it: held to none of the ratio bars, but the list stays true
/// (one that meets them fails the test).
const KNOWN: [(&str, &str); 2] = [
    (
        "loading play",
        "a play under load the oracle's curves do not know",
    ),
    (
        "snap",
        "a snap in P_int the calibration's curve smooths away",
    ),
];

/// On the three robots of `robots()`, filter on at most this many times
/// the oracle's deflection error on held-volume trials (translation,
/// rotation; issue 17 aims at 0.7, measured 0.63–0.77).
const HELD_DEFLECTION_BAR: f64 = 0.85;
/// On the three robots of `robots()`, filter on at most the oracle's
/// deflection and wrench errors on every trial kind (measured ≤ 0.91).
const ROBOTS_BAR: f64 = 1.0;
/// On every robot with white noise not in [`KNOWN`], filter on at most
/// this many times the oracle's error, every quantity and trial kind
/// (measured ≤ 1.17: soft play's actuator forces, already 1.04–1.31× the
/// oracle with the filter off, the calibration's own error).
const WHITE_BAR: f64 = 1.25;

/// The deflection's quantities, then the actuator forces', then the
/// wrench's, in [`QUANTITIES`].
const DEFLECTION: std::ops::Range<usize> = 0..5;
const FORCES: std::ops::Range<usize> = 5..11;
const TORQUES: std::ops::Range<usize> = 13..15;

#[test]
fn otosense_against_an_oracle_of_each_robots_true_functions() {
    let temporary = tempfile::tempdir().expect("a temporary directory");
    let own: Vec<&str> = robots().iter().map(|r| r.name).collect();
    let all = || robots().into_iter().chain(behaviours());
    let mut failures = Vec::new();
    let mut summary = vec![format!(
        "{:<14} {:<7} {:>10} {:>10} {:>10} {:>10} {:>9} {:>8}",
        "robot", "trials", "deflection", "forces", "F/T force", "torques", "contact", "false"
    )];
    for (robot, silent) in all().zip(all().map(quiet)) {
        let name = robot.name;
        let dir = robot_dir(temporary.path(), name);
        let (inflation, loading) = robot.characterise(&dir);
        let project = dir.join("calibration.toml");
        let calibration = match calibrate::run(&inflation, &loading, None, &project) {
            Ok((c, _)) => c,
            Err(e) => {
                println!("\n== {name}: refused by calibrate: {e}");
                continue;
            }
        };
        let oracle = dir.join("oracle.toml");
        std::fs::write(
            &oracle,
            calfile::to_toml(&robot.oracle(&calibration)).expect("oracle toml"),
        )
        .expect("write the oracle");
        let mut trials = robot.trials(&dir);
        trials.extend(robot.contact_trials(&dir));
        let table = measure(&oracle, &project, &trials, &dir, None);
        let truth = reference(&trials);
        print_table(name, truth.floor_mn, &table);

        // The oracle is right: without noise or hysteresis, and with the
        // paper's threshold (every true force is above 0), its forces are
        // what the recordings' rounding leaves; so is its deflection where
        // no force is at the lumen's floor (eq. 9 holds).
        let quiet_dir = robot_dir(&dir, "quiet");
        let mut quiet_trials = silent.trials(&quiet_dir);
        quiet_trials.extend(silent.contact_trials(&quiet_dir));
        let quiet = measure(&oracle, &project, &quiet_trials, &quiet_dir, Some(0.0));
        let linear = reference(&quiet_trials).least_mn > robot.floor_mn + 1e-3;
        for (kind, runs) in &quiet {
            let o = &runs[0];
            let worst = |qs: &[&str]| qs.iter().map(|q| o.mae(q)).fold(0.0, f64::max);
            let force = worst(&QUANTITIES[FORCES.start..TORQUES.start]);
            let torque = worst(&QUANTITIES[TORQUES]);
            let deflection = worst(&QUANTITIES[DEFLECTION]);
            // Where the volumes move, the curves interpolate between
            // knots: across the snap (1.5 kPa over some 10 µL) that is
            // 0.11 mN and 1.1 µm.
            let (force_bar, deflection_bar) = if kind == "contact" {
                (0.25, 2.5e-3)
            } else {
                (0.05, 1e-4)
            };
            println!(
                "{kind:<6} quiet oracle: worst MAE force {force:.2e} mN, torque {torque:.2e} N·mm, \
                 deflection {deflection:.2e} mm|deg{}",
                if linear { "" } else { " (forces at the floor)" }
            );
            if !(force <= force_bar && torque <= 1e-3 && (!linear || deflection <= deflection_bar))
            {
                failures.push(format!(
                    "{name} {kind}: the oracle off the noiseless truth: force {force}, \
                     torque {torque}, deflection {deflection}"
                ));
            }
        }

        // Filter on against the oracle, and no unsafe row missed.
        let white = robot.noise == Noise::White;
        let mine = own.contains(&name);
        let known = KNOWN.iter().find(|(k, _)| *k == name);
        let mut within = true;
        for (kind, [o, _, on]) in &table {
            let held = kind != "contact";
            let range = |r: std::ops::Range<usize>| {
                let ratios = QUANTITIES[r].iter().map(|q| on.mae(q) / o.mae(q));
                let (lo, hi) = ratios.fold((f64::INFINITY, 0.0_f64), |(lo, hi), x| {
                    (lo.min(x), hi.max(x))
                });
                format!("{lo:.2}–{hi:.2}")
            };
            summary.push(format!(
                "{name:<14} {kind:<7} {:>10} {:>10} {:>10} {:>10} {:>8.2}% {:>7.2}%",
                range(DEFLECTION),
                range(FORCES),
                range(FORCES.end..TORQUES.start),
                range(TORQUES),
                100.0 * on.contact_accuracy(),
                100.0 * on.false_share()
            ));
            for (k, q) in QUANTITIES.iter().enumerate() {
                let ratio = on.mae(q) / o.mae(q);
                let mut bars = Vec::new();
                if white {
                    bars.push(WHITE_BAR);
                }
                if mine && !FORCES.contains(&k) {
                    bars.push(ROBOTS_BAR);
                }
                if mine && held && DEFLECTION.contains(&k) {
                    bars.push(HELD_DEFLECTION_BAR);
                }
                for bar in bars {
                    if !(ratio <= bar) {
                        within = false;
                        if known.is_none() {
                            failures
                                .push(format!("{name} {kind} {q}: on/oracle {ratio:.3} > {bar}"));
                        }
                    }
                }
            }
            if on.missed > 0 {
                failures.push(format!("{name} {kind}: {} unsafe rows missed", on.missed));
            }
        }
        if let Some((_, why)) = known {
            println!("{name}: known ({why})");
            if within {
                failures.push(format!("{name}: within its bar now: take it off KNOWN"));
            }
        }
    }
    println!(
        "\nfilter on / oracle (MAE), range over each group; contact accuracy and false alarms, filter on"
    );
    for line in &summary {
        println!("{line}");
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

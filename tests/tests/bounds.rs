//! The error bounds judged on the sample and on robots the project was not
//! built on (`system_tests::robots`): per robot, calibrate → estimate →
//! evaluate with the device's default settings, and the criteria — the
//! 95 % bound covers 93–99.5 % of rows, its mean margin is at most 3× the
//! tip's RMS error, no unsafe row goes without the alarm, and at most 2 %
//! of the rows 0.25 mm or more inside the radius have it. The point-estimate
//! alarm on the same rows is printed beside it (`--nocapture`).
//!
//! The robots with one behaviour of a real rig each (`behaviours`) are
//! judged the same, except: a characterisation that cannot support a bound
//! (two loading levels) must be refused by `calibrate`, contact loss is
//! printed here and judged by `contact_loss.rs`, and "soft play" is held
//! to safety only (coverage ≥ 93 %, nothing missed): its lingering play
//! is now counted as the one shared offset it is (as "3x play"'s, which
//! is judged in full), but its bound stays wide by `a`'s uncertainty (the
//! jackknife over blocks reads twice the error `a` has). A robot on that
//! list that meets every criterion fails the test, so the list stays true. (The robots where an actuator's
//! force comes near its threshold, the sample among them, are judged in
//! full: the step knows each actuator's preload from the rows' history.)

use estimator_core::Settings;
use otosense::cmd::evaluate::AlarmCheck;
use system_tests::{
    robots::{Judgement, behaviours, judge_trials, robots, try_judge},
    sample,
};

/// What a robot must show.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Expect {
    /// The four criteria.
    Bound,
    /// `calibrate` refuses it (exit 3).
    Refused,
    /// Safe (coverage at least 93 %, no unsafe row missed), but wider
    /// than the criteria allow: a bound wider than its errors (soft play:
    /// `a`'s uncertainty, read from loading blocks its relaxing play
    /// tilts).
    Wide,
    /// Printed only (judged elsewhere).
    Shown,
}

fn share(c: &AlarmCheck) -> f64 {
    c.false_alarms as f64 / c.inside_rows.max(1) as f64
}

#[test]
fn the_bound_and_its_alarm_hold_on_the_sample_and_robots_never_seen() {
    let settings = Settings::default();
    println!(
        "{:<14} {:>9} {:>10} {:>9} {:>8} {:>15} {:>15} {:>15} {:>15}",
        "robot",
        "coverage",
        "margin mm",
        "tip rms",
        "margin/",
        "bound missed",
        "point missed",
        "bound false",
        "point false"
    );
    // OTOSENSE_ROBOTS_DIR keeps each robot's recordings and estimates there.
    let keep = std::env::var_os("OTOSENSE_ROBOTS_DIR").map(std::path::PathBuf::from);
    let temporary = tempfile::tempdir().unwrap();
    let dir_for = |name: &str| {
        let clean: String = name
            .chars()
            .map(|c| if c.is_alphanumeric() { c } else { '_' })
            .collect();
        let dir = match &keep {
            Some(root) => root.join(clean),
            None => temporary.path().join(clean),
        };
        std::fs::create_dir_all(&dir).unwrap();
        dir
    };
    // The sample with its shipped calibration, then our robots.
    let trials: Vec<_> = [
        "trans_1", "trans_2", "trans_3", "trans_4", "trans_5", "trans_6",
    ]
    .iter()
    .chain(&["rot_1", "rot_2", "rot_3"])
    .map(|t| sample(&format!("{t}.csv.gz")))
    .collect();
    let calibration = sample("calibration.toml");
    let mut judged: Vec<(String, Expect, Result<Judgement, String>)> = vec![(
        "sample".into(),
        Expect::Bound,
        Ok(judge_trials(
            &calibration,
            &trials,
            &dir_for("sample"),
            &settings,
        )),
    )];
    let robots = robots().into_iter().map(|r| {
        let expect = match r.name {
            "soft play" => Expect::Wide,
            _ => Expect::Bound,
        };
        (r, expect)
    });
    let behaviours = behaviours().into_iter().map(|r| {
        let expect = match r.name {
            "two levels" => Expect::Refused,
            "contact loss" => Expect::Shown,
            _ => Expect::Bound,
        };
        (r, expect)
    });
    for (robot, expect) in robots.chain(behaviours) {
        let j = try_judge(&robot, &dir_for(robot.name), &settings).map_err(|e| e.to_string());
        judged.push((robot.name.into(), expect, j));
    }
    let mut failures = Vec::new();
    for (name, expect, j) in &judged {
        let j = match (j, expect) {
            (Err(e), Expect::Refused) => {
                println!("{name:<14} refused: {e}");
                continue;
            }
            (Err(e), _) => {
                failures.push(format!("{name}: refused: {e}"));
                continue;
            }
            (Ok(j), _) => j,
        };
        println!(
            "{:<14} {:>8.2}% {:>10.4} {:>9.4} {:>8.2} {:>9}/{:<5} {:>9}/{:<5} {:>8.2}% {:>5} {:>8.2}% {:>5}",
            name,
            100.0 * j.coverage,
            j.mean_margin_mm,
            j.tip_rms_mm,
            j.mean_margin_mm / j.tip_rms_mm,
            j.alarm.missed,
            j.alarm.unsafe_rows,
            j.point_alarm.missed,
            j.point_alarm.unsafe_rows,
            100.0 * share(&j.alarm),
            j.alarm.false_alarms,
            100.0 * share(&j.point_alarm),
            j.point_alarm.false_alarms,
        );
        match expect {
            Expect::Refused => failures.push(format!("{name}: calibrated, should be refused")),
            Expect::Shown => {}
            Expect::Bound => failures.extend(criteria(name, j)),
            Expect::Wide => {
                if !(j.coverage >= 0.93 && j.alarm.unsafe_rows > 0 && j.alarm.missed == 0) {
                    failures.push(format!("{name}: not safe: {j:?}"));
                }
                // The list of robots held to safety only stays true.
                if criteria(name, j).is_empty() {
                    failures.push(format!(
                        "{name}: meets every criterion now: judge it in full"
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The criteria on one robot: what fails.
fn criteria(name: &str, j: &Judgement) -> Vec<String> {
    let mut failures = Vec::new();
    if !(0.93..=0.995).contains(&j.coverage) {
        failures.push(format!("{}: coverage {:.4}", name, j.coverage));
    }
    if !(j.mean_margin_mm <= 3.0 * j.tip_rms_mm) {
        failures.push(format!(
            "{}: margin {:.4} mm over 3× rms {:.4}",
            name, j.mean_margin_mm, j.tip_rms_mm
        ));
    }
    if j.alarm.unsafe_rows == 0 || j.alarm.missed != 0 {
        failures.push(format!(
            "{}: {} of {} unsafe rows missed",
            name, j.alarm.missed, j.alarm.unsafe_rows
        ));
    }
    if !(share(&j.alarm) <= 0.02) {
        failures.push(format!("{}: false alarms {:.4}", name, share(&j.alarm)));
    }
    failures
}

/// A file from before `shared_offset_kpa` loads, each offset at rest then
/// the actuator's own: the bound it gave before.
#[test]
fn a_calibration_from_before_the_shared_offset_loads_with_each_offset_its_own() {
    let text = std::fs::read_to_string(sample("calibration.toml")).unwrap();
    let old: String = text
        .lines()
        .filter(|l| !l.starts_with("shared_offset_kpa"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert!(old.len() < text.len(), "the sample has shared offsets");
    let old = calfile::parse(&old).unwrap();
    let new = calfile::parse(&text).unwrap();
    let levels = |e: &estimator_core::Estimator<f64>| {
        e.calibration()
            .actuators
            .iter()
            .flat_map(|a| a.error_model.clone())
            .collect::<Vec<_>>()
    };
    for (o, n) in levels(&old).iter().zip(levels(&new)) {
        assert_eq!(o.shared_offset_kpa, 0.0);
        assert_eq!(
            *o,
            estimator_core::ErrorLevel {
                shared_offset_kpa: 0.0,
                ..n
            }
        );
    }
}

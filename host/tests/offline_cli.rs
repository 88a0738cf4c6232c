//! `calibrate`, `estimate`, `evaluate` as a user runs them: bad input gets one
//! line naming file, line and column, and a documented exit code.

use std::{
    path::{Path, PathBuf},
    process::{Command, Output},
};

fn otosense(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_otosense"))
        .args(args)
        .output()
        .expect("run otosense")
}

fn sample(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../data/sample")
        .join(name)
        .display()
        .to_string()
}

/// The one line of stderr, asserting there is exactly one and no panic.
fn error_line(out: &Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(
        !err.contains("panicked") && !err.contains("backtrace"),
        "{err}"
    );
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{err}");
    lines[0].to_string()
}

fn write(dir: &Path, name: &str, content: &[u8]) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, content).unwrap();
    path
}

const HEADER: &str =
    "t_s,v1_ul,v2_ul,v3_ul,v4_ul,v5_ul,v6_ul,p1_kpa,p2_kpa,p3_kpa,p4_kpa,p5_kpa,p6_kpa\n";
const ROW: &str = "0.00,600,600,600,600,600,600,140,140,145,142,145,146\n";

fn estimate(dir: &Path, trial: &Path) -> (Output, PathBuf) {
    estimate_with(dir, trial, &[])
}

/// `estimate` of `trial` into `dir`, with `flags`.
fn estimate_with(dir: &Path, trial: &Path, flags: &[&str]) -> (Output, PathBuf) {
    let out = dir.join("est.csv");
    let calibration = sample("calibration.toml");
    let mut args = vec![
        "estimate",
        "--calibration",
        &calibration,
        "--input",
        trial.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(flags);
    (otosense(&args), out)
}

fn bad_trial(content: &str, code: i32, expect: &str) {
    let dir = tempfile::tempdir().unwrap();
    let trial = write(dir.path(), "trial.csv", content.as_bytes());
    let (out, _) = estimate(dir.path(), &trial);
    assert_eq!(out.status.code(), Some(code), "{out:?}");
    let line = error_line(&out);
    assert!(line.contains(expect), "expected '{expect}' in: {line}");
}

#[test]
fn missing_column() {
    let header = HEADER.replace(",p3_kpa", ",p3");
    bad_trial(
        &format!("{header}{ROW}"),
        3,
        "trial.csv:1: missing column 'p3_kpa'",
    );
}

#[test]
fn malformed_number() {
    let row = ROW.replace(",145,142", ",14x5,142");
    bad_trial(
        &format!("{HEADER}{ROW}{ROW}{row}"),
        3,
        "trial.csv:4:10: malformed number '14x5' in column 'p3_kpa'",
    );
}

#[test]
fn malformed_number_deep_in_a_big_file_names_its_line() {
    let mut text = HEADER.to_string();
    for _ in 0..50_000 {
        text += ROW;
    }
    text += &ROW.replace("600,600,600,600,600,600", "600,600,600,600,600,abc");
    bad_trial(
        &text,
        3,
        "trial.csv:50002:7: malformed number 'abc' in column 'v6_ul'",
    );
}

#[test]
fn not_csv() {
    bad_trial(
        "\u{0}\u{1}\u{2}binary\u{0}\n\u{3}",
        3,
        "trial.csv:1: not a CSV file",
    );
    bad_trial("{\"json\": true}\n", 3, "missing column");
}

#[test]
fn empty_file_and_header_only() {
    bad_trial("", 3, "trial.csv:1: empty file");
    bad_trial(HEADER, 3, "trial.csv:2: no data rows");
}

#[test]
fn row_of_the_wrong_width() {
    bad_trial(
        &format!("{HEADER}{ROW}0.02,1,2\n"),
        3,
        "trial.csv:3: row has 3 fields, the header has 13",
    );
}

#[test]
fn missing_file() {
    let dir = tempfile::tempdir().unwrap();
    let (out, _) = estimate(dir.path(), &dir.path().join("nope.csv"));
    assert_eq!(out.status.code(), Some(4));
    assert!(error_line(&out).contains("nope.csv: No such file"));
}

#[test]
fn missing_readings_are_faults_not_errors() {
    let dir = tempfile::tempdir().unwrap();
    let gap = ROW.replace(",145,142", ",,142").replace("0.00,", "0.01,");
    let trial = write(
        dir.path(),
        "trial.csv",
        format!("{HEADER}{ROW}{gap}{ROW}").as_bytes(),
    );
    let (out, est) = estimate(dir.path(), &trial);
    assert_eq!(out.status.code(), Some(0), "{out:?}");
    let text = std::fs::read_to_string(est).unwrap();
    let rows: Vec<&str> = text.lines().collect();
    assert_eq!(rows.len(), 4);
    let header: Vec<&str> = rows[0].split(',').collect();
    let cell = |row: &str, name: &str| {
        let i = header.iter().position(|h| *h == name).unwrap();
        row.split(',').nth(i).unwrap().to_string()
    };
    assert_eq!(cell(rows[2], "t_s"), "0.01");
    assert_eq!(cell(rows[2], "alarm"), "1");
    assert_eq!(cell(rows[2], "status"), "sensor_fault");
    assert_eq!(cell(rows[2], "c3"), "", "unknown contact is an empty cell");
    assert_eq!(cell(rows[2], "f3_mn"), "");
    assert_eq!(cell(rows[2], "dx_mm"), "");
    assert_ne!(
        cell(rows[2], "f1_mn"),
        "",
        "the other actuators are still estimated"
    );
    assert_eq!(cell(rows[1], "status"), "ok");
}

fn bad_calibration(edit: impl Fn(&str) -> String, expect: &str) {
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read_to_string(sample("calibration.toml")).unwrap();
    let cal = write(dir.path(), "cal.toml", edit(&good).as_bytes());
    let trial = write(dir.path(), "trial.csv", format!("{HEADER}{ROW}").as_bytes());
    let out = otosense(&[
        "estimate",
        "--calibration",
        cal.to_str().unwrap(),
        "--input",
        trial.to_str().unwrap(),
        "-o",
        dir.path().join("e.csv").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(3), "{out:?}");
    let line = error_line(&out);
    assert!(line.contains(expect), "expected '{expect}' in: {line}");
}

#[test]
fn truncated_calibration() {
    // Cut half-way, inside a `key = value` (after its `=`).
    let truncate = |t: &str| {
        let half = &t[..t.len() / 2];
        half.trim_end_matches(|c: char| c != '=').to_string()
    };
    bad_calibration(truncate, "cal.toml:");
    bad_calibration(truncate, "not a valid calibration");
}

/// Makes actuator 3's transmission negative at its first knot.
fn negate_third_transmission(t: &str) -> String {
    let start = t
        .match_indices("[actuator.transmission_mn_per_kpa]")
        .nth(2)
        .unwrap()
        .0;
    let values = start + t[start..].find("values = [").unwrap() + "values = [".len();
    format!("{}-{}", &t[..values], &t[values..])
}

#[test]
fn invalid_calibration_names_the_actuator_and_its_line() {
    // Make actuator 3's transmission negative: the file's 3rd [[actuator]].
    let line_of_third = |t: &str| {
        t.lines()
            .enumerate()
            .filter(|(_, l)| *l == "[[actuator]]")
            .nth(2)
            .unwrap()
            .0
            + 1
    };
    bad_calibration(
        negate_third_transmission,
        "invalid calibration: actuator 3: transmission_mn_per_kpa must be > 0",
    );
    let good = std::fs::read_to_string(sample("calibration.toml")).unwrap();
    let expected = format!("cal.toml:{}:1:", line_of_third(&good));
    bad_calibration(negate_third_transmission, &expected);
}

#[test]
fn not_a_calibration() {
    bad_calibration(|_| "hello".to_string(), "cal.toml:1:");
    bad_calibration(
        |t| t.replace("otosense-calibration/1", "otosense-calibration/9"),
        "format is",
    );
}

#[test]
fn calibrate_refuses_bad_characterisation() {
    let dir = tempfile::tempdir().unwrap();
    let loading = write(
        dir.path(),
        "loading.csv",
        b"t_s,actuator,volume_ul,pressure_kpa,force_mn\n0,1,300,120,5\n",
    );
    let out = otosense(&[
        "calibrate",
        "--inflation",
        &sample("inflation.csv.gz"),
        "--loading",
        loading.to_str().unwrap(),
        "-o",
        dir.path().join("c.toml").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(3));
    assert!(error_line(&out).contains("loading.csv:1: missing column 'compression_mm'"));
}

#[test]
fn calibrate_names_the_place_of_a_bad_cell_in_a_monitor_recording() {
    let dir = tempfile::tempdir().unwrap();
    let calibrate = |inflation: &Path| {
        otosense(&[
            "calibrate",
            "--inflation",
            inflation.to_str().unwrap(),
            "--loading",
            &sample("loading.csv.gz"),
            "-o",
            dir.path().join("c.toml").to_str().unwrap(),
        ])
    };
    let recording = write(
        dir.path(),
        "sweep.csv",
        b"seq,t_s,v1_ul,p1_kpa,status\n0,0.0,0,101.2,ok\n1,0.005,1,10l.3,ok\n",
    );
    let out = calibrate(&recording);
    assert_eq!(out.status.code(), Some(3));
    assert!(
        error_line(&out).contains("sweep.csv:3:4: malformed number '10l.3' in column 'p1_kpa'"),
        "{out:?}"
    );
    let neither = write(dir.path(), "neither.csv", b"t_s,volume_ul\n0,0\n");
    let out = calibrate(&neither);
    assert_eq!(out.status.code(), Some(3));
    assert!(error_line(&out).contains("neither.csv:1: neither an 'actuator' column"));
}

#[test]
fn evaluate_prints_the_contract_json() {
    let dir = tempfile::tempdir().unwrap();
    let trial = sample("trans_2.csv.gz");
    let (out, est) = estimate(dir.path(), Path::new(&trial));
    assert!(out.status.success());
    let out = otosense(&[
        "evaluate",
        "--estimates",
        est.to_str().unwrap(),
        "--reference",
        &trial,
        "--json",
    ]);
    assert!(out.status.success(), "{out:?}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "f1_mn", "f6_mn", "fx_mn", "fy_mn", "tx_nmm", "ty_nmm", "dx_mm", "dy_mm", "thx_deg",
        "thy_deg",
    ] {
        assert!(v[key]["mae"].as_f64().unwrap() >= 0.0, "{key}");
        assert!(v[key]["sd"].as_f64().unwrap() >= 0.0, "{key}");
    }
    assert!(v["contact_accuracy"].as_f64().unwrap() > 0.99);
    assert!(v["tip_mm"]["max"].as_f64().unwrap() < 0.2);
    // One summary line on stderr.
    assert!(String::from_utf8_lossy(&out.stderr).starts_with("evaluate: 2001 rows"));
}

#[test]
fn evaluate_splits_a_wrench_when_no_actuator_forces_are_given() {
    let dir = tempfile::tempdir().unwrap();
    let trial = sample("trans_3.csv.gz");
    let (_, est) = estimate(dir.path(), Path::new(&trial));
    // The reference without f1..f6: eq. 6 must stand in.
    let full = otosense::table::Table::read(Path::new(&trial)).unwrap();
    let actuator_force = |name: &str| {
        name.strip_prefix('f')
            .and_then(|r| r.strip_suffix("_mn"))
            .is_some_and(|d| d.chars().all(|c| c.is_ascii_digit()))
    };
    let keep: Vec<usize> = (0..full.header.len())
        .filter(|&i| !actuator_force(&full.header.names()[i]))
        .collect();
    let mut text = keep
        .iter()
        .map(|&i| full.header.names()[i].as_str())
        .collect::<Vec<_>>()
        .join(",")
        + "\n";
    for r in 0..full.len() {
        let cells: Vec<String> = keep
            .iter()
            .map(|&i| String::from_utf8_lossy(full.text(r, i)).to_string())
            .collect();
        text += &(cells.join(",") + "\n");
    }
    let reduced = write(dir.path(), "reduced.csv", text.as_bytes());
    let out = otosense(&[
        "evaluate",
        "--estimates",
        est.to_str().unwrap(),
        "--reference",
        reduced.to_str().unwrap(),
        "--json",
    ]);
    assert!(out.status.success(), "{out:?}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(
        v.get("contact_accuracy").is_none(),
        "no contact reference from a wrench split"
    );
    // The minimum-norm split differs from the true forces by the 450 mN preload.
    let f1 = v["f1_mn"]["mae"].as_f64().unwrap();
    assert!(f1 > 300.0 && f1 < 600.0, "{f1}");
}

/// The estimates file's rows as named cells.
fn rows(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(String::from))
                .collect()
        })
        .collect()
}

#[test]
fn the_lever_setting_reaches_every_rows_tip() {
    let dir = tempfile::tempdir().unwrap();
    let trial = PathBuf::from(sample("rot_1.csv.gz"));
    let (o, out) = estimate_with(dir.path(), &trial, &["--lever-mm", "20"]);
    assert!(o.status.success(), "{o:?}");
    let mut checked = 0;
    for row in rows(&out) {
        let num = |k: &str| row[k].parse::<f64>().ok();
        let (Some(dx), Some(dy), Some(thx), Some(thy), Some(tip)) = (
            num("dx_mm"),
            num("dy_mm"),
            num("thx_deg"),
            num("thy_deg"),
            num("tip_mm"),
        ) else {
            continue;
        };
        let (thx, thy) = (thx.to_radians(), thy.to_radians());
        let expected = (dx + 20.0 * thy).hypot(dy - 20.0 * thx);
        // The cells are rounded: 1e-5 mm and 1e-4 °, × 20 mm.
        assert!((tip - expected).abs() < 1e-4, "{tip} ≠ {expected}");
        checked += 1;
    }
    assert!(checked > 1000, "{checked} rows with a tip");
}

#[test]
fn settings_the_device_would_refuse_are_usage_errors() {
    let dir = tempfile::tempdir().unwrap();
    let trial = write(dir.path(), "t.csv", format!("{HEADER}{ROW}").as_bytes());
    for flags in [
        ["--contact-threshold-mn", "-1"],
        ["--lever-mm", "nan"],
        ["--admissible-radius-mm", "0"],
        ["--clear-margin-mm", "2"],
    ] {
        let (o, out) = estimate_with(dir.path(), &trial, &flags);
        assert_eq!(o.status.code(), Some(2), "{flags:?}: {o:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("the device would refuse these settings"),
            "{err}"
        );
        assert!(!out.exists(), "nothing written");
    }
}

#[test]
fn evaluate_judges_the_bound_and_both_alarms() {
    let dir = tempfile::tempdir().unwrap();
    let trial = sample("rot_1.csv.gz");
    let (out, est) = estimate(dir.path(), Path::new(&trial));
    assert!(out.status.success());
    let args = |json: bool| {
        let mut a = vec![
            "evaluate".to_string(),
            "--estimates".into(),
            est.display().to_string(),
            "--reference".into(),
            trial.clone(),
        ];
        if json {
            a.push("--json".into());
        }
        a
    };
    let run = |json: bool| {
        let a = args(json);
        otosense(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let out = run(true);
    assert!(out.status.success(), "{out:?}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let coverage = v["tip_bound_mm"]["coverage"].as_f64().unwrap();
    assert!((0.93..=0.995).contains(&coverage), "{coverage}");
    let margin = v["tip_bound_mm"]["mean_margin_mm"].as_f64().unwrap();
    let (mae, sd) = (
        v["tip_mm"]["mae"].as_f64().unwrap(),
        v["tip_mm"]["sd"].as_f64().unwrap(),
    );
    let rms = (mae * mae + sd * sd).sqrt();
    assert!(
        margin > rms && margin <= 3.0 * rms,
        "{margin} against rms {rms}"
    );
    assert_eq!(v["tip_bound_mm"]["rows"], 2001);
    let (alarm, point) = (&v["alarm"], &v["point_alarm"]);
    // rot_1 goes beyond the radius: both alarms see the same rows.
    assert!(alarm["unsafe_rows"].as_u64().unwrap() > 100);
    assert_eq!(alarm["unsafe_rows"], point["unsafe_rows"]);
    assert_eq!(alarm["inside_rows"], point["inside_rows"]);
    // The bound's alarm misses nothing; the point estimate's does.
    assert_eq!(alarm["missed"], 0);
    assert!(point["missed"].as_u64().unwrap() > 0);
    // A trial's latch starts lowered: no false alarm is the boot's; the
    // bound's alarm costs few on the sample.
    let inside = alarm["inside_rows"].as_u64().unwrap() as f64;
    assert!(alarm["false_alarms"].as_u64().unwrap() as f64 <= 0.02 * inside);
    assert!(alarm["false_alarms"].as_u64() >= point["false_alarms"].as_u64());
    let table = String::from_utf8_lossy(&run(false).stdout).to_string();
    for line in [
        "tip bound  coverage",
        "alarm       missed 0 of",
        "point alarm missed",
    ] {
        assert!(table.contains(line), "{line} in:\n{table}");
    }
}

#[test]
fn estimates_carry_the_bound_and_the_standard_deviations() {
    let dir = tempfile::tempdir().unwrap();
    let trial = sample("trans_1.csv.gz");
    let (out, est) = estimate(dir.path(), Path::new(&trial));
    assert!(out.status.success());
    let t = otosense::table::Table::read(&est).unwrap();
    let column = |name: &str| t.header.require(name).unwrap();
    let (tip, bound) = (column("tip_mm"), column("tip_bound_mm"));
    let sds = [
        "fx_sd_mn",
        "fy_sd_mn",
        "tx_sd_nmm",
        "ty_sd_nmm",
        "dx_sd_mm",
        "dy_sd_mm",
        "thx_sd_deg",
        "thy_sd_deg",
    ]
    .map(column);
    // Wide only where an actuator may have let go (both ends of the step).
    let mut wide = 0;
    for r in 0..t.len() {
        let (tip, bound) = (t.number(r, tip).unwrap(), t.number(r, bound).unwrap());
        assert!(bound > tip, "row {r}: {tip} {bound}");
        wide += usize::from(bound >= tip + 0.2);
        for &c in &sds {
            assert!(t.number(r, c).unwrap() > 0.0, "row {r} column {c}");
        }
    }
    assert!(
        wide * 100 <= t.len(),
        "{wide} of {} rows 0.2 mm wide",
        t.len()
    );
}

#[test]
fn a_calibration_without_error_model_estimates_but_never_reads_safe() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(sample("calibration.toml")).unwrap();
    // Every [[actuator.error_model]] table dropped: a file from before them.
    let mut old = String::new();
    let mut skipping = false;
    for line in text.lines() {
        if line.starts_with('[') {
            skipping = line == "[[actuator.error_model]]";
        }
        if !skipping {
            old += line;
            old.push('\n');
        }
    }
    assert!(!old.contains("error_model") && old.len() < text.len() / 2);
    let cal = write(dir.path(), "old.toml", old.as_bytes());
    let trial = sample("trans_1.csv.gz");
    let out_path = dir.path().join("e.csv");
    let out = otosense(&[
        "estimate",
        "--calibration",
        cal.to_str().unwrap(),
        "--input",
        &trial,
        "-o",
        out_path.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{out:?}");
    let t = otosense::table::Table::read(&out_path).unwrap();
    let (tip, bound, alarm) = (
        t.header.require("tip_mm").unwrap(),
        t.header.require("tip_bound_mm").unwrap(),
        t.header.require("alarm").unwrap(),
    );
    let status = t.header.require("status").unwrap();
    for r in 0..t.len() {
        assert!(t.number(r, tip).unwrap() >= 0.0, "the estimate stands");
        assert_eq!(t.cell(r, bound).unwrap(), None, "no bound is invented");
        assert_eq!(t.number(r, alarm).unwrap(), 1.0);
        assert_eq!(t.text(r, status), b"no_error_model");
    }
}

/// The sample's `rot_1` repeated to `rows` rows at 100 Hz, time running
/// on: a file `estimate` cuts into several pieces.
fn tiled_trial(dir: &Path, rows: usize) -> PathBuf {
    let mut text = String::new();
    let file = std::fs::File::open(sample("rot_1.csv.gz")).unwrap();
    std::io::Read::read_to_string(&mut flate2::read::GzDecoder::new(file), &mut text).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let body: Vec<&str> = lines.map(|l| l.split_once(',').unwrap().1).collect();
    let mut out = format!("{header}\n");
    for (k, row) in body.iter().cycle().take(rows).enumerate() {
        out.push_str(&format!("{}.{:02},{row}\n", k / 100, k % 100));
    }
    write(dir, "tiled.csv", out.as_bytes())
}

/// What `estimate` must write for `trial`, row by row in order through
/// the core as the device runs it: the step with its history, the filter
/// (if on) and the latch.
fn row_by_row(trial: &Path, filter: bool) -> Vec<u8> {
    row_by_row_with(Path::new(&sample("calibration.toml")), trial, filter)
}

/// [`row_by_row`] with the calibration at `calibration`.
fn row_by_row_with(calibration: &Path, trial: &Path, filter: bool) -> Vec<u8> {
    use estimator_core::{AlarmLatch, Filter, History, Reading, Settings, filter::elapsed_us};
    let calibration = otosense::calibration_file::read(calibration)
        .unwrap()
        .calibration()
        .cast::<f32>();
    let estimator = estimator_core::Estimator::new(calibration).unwrap();
    let settings = Settings::<f32> {
        filter,
        ..Settings::default()
    };
    let (mut history, mut filtered, mut latch) =
        (History::default(), Filter::default(), AlarmLatch::lowered());
    let text = std::fs::read_to_string(trial).unwrap();
    let mut lines = text.lines();
    let mut out =
        format!("t_s,{}\n", otosense::estimates::header_columns(6).join(",")).into_bytes();
    let _ = lines.next();
    let mut last_t_s = None;
    for line in lines {
        let cells: Vec<&str> = line.split(',').collect();
        let mut r = Reading::default();
        for i in 0..6 {
            r.volumes_ul[i] = cells[1 + i].parse::<f32>().unwrap();
            r.pressures_kpa[i] = cells[7 + i].parse::<f32>().unwrap();
        }
        let t_s: f64 = cells[0].parse().unwrap();
        let us = elapsed_us(last_t_s, t_s);
        let mut e = history.step(&estimator, &settings, &r, us);
        filtered.apply(&settings, us, &mut e);
        last_t_s = Some(t_s);
        let alarm = latch.update(e.alarm, e.tip_mm, &settings);
        let frame = protocol::EstimateFrame::of_estimate(&r, &e, 6, Default::default(), alarm);
        out.extend_from_slice(cells[0].as_bytes());
        otosense::estimates::push_row(&mut out, &frame, 6);
        out.push(b'\n');
    }
    out
}

#[test]
fn estimate_in_pieces_is_the_core_row_by_row_with_the_filter_on_and_off() {
    let dir = tempfile::tempdir().unwrap();
    // Some 5,000 rows a piece: four pieces and more.
    let trial = tiled_trial(dir.path(), 20_000);
    let mut outputs = Vec::new();
    for filter in [false, true] {
        let (out, path) = estimate_with(
            dir.path(),
            &trial,
            &[
                "--zero",
                "off",
                "--filter",
                if filter { "on" } else { "off" },
            ],
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let written = std::fs::read(&path).unwrap();
        let expected = row_by_row(&trial, filter);
        assert!(
            written == expected,
            "--filter {filter}: not the core's rows"
        );
        outputs.push(written);
    }
    assert_ne!(outputs[0], outputs[1], "the filter changed nothing");
}

#[test]
fn estimate_in_pieces_is_the_core_row_by_row_with_a_lingering_play() {
    let dir = tempfile::tempdir().unwrap();
    // The sample's calibration with a play of 40 µL that never relaxes in
    // every actuator: a branch no bounded window knows.
    let text = std::fs::read_to_string(sample("calibration.toml")).unwrap();
    let played: String = text
        .lines()
        .map(|l| {
            if l.starts_with("width_ul") {
                "width_ul = 40.0".to_string()
            } else if l.starts_with("rate_ul_s") {
                "rate_ul_s = 0.0".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let calibration = write(dir.path(), "played.toml", played.as_bytes());
    // Actuator 1 inflates 50 µL (settling its branch) a quarter in, then
    // every 1,000 rows dips 0.5 µL for 50 rows, which a fresh interval
    // cannot know and which sets the bound while it moves.
    let tiled = std::fs::read_to_string(tiled_trial(dir.path(), 20_000)).unwrap();
    let mut lines = tiled.lines();
    let mut out = format!("{}\n", lines.next().unwrap());
    for (k, line) in lines.enumerate() {
        let mut cells: Vec<String> = line.split(',').map(str::to_string).collect();
        let v: f64 = cells[1].parse().unwrap();
        let dip = k > 6_000 && k % 1_000 < 50;
        let moved = (k.clamp(5_000, 5_100) - 5_000) as f64 * 0.5 - if dip { 0.5 } else { 0.0 };
        cells[1] = format!("{:.3}", v + moved);
        out.push_str(&cells.join(","));
        out.push('\n');
    }
    let trial = write(dir.path(), "moved.csv", out.as_bytes());
    for filter in [false, true] {
        let est = dir.path().join("est.csv");
        let args = [
            "estimate",
            "--calibration",
            calibration.to_str().unwrap(),
            "--input",
            trial.to_str().unwrap(),
            "-o",
            est.to_str().unwrap(),
            "--zero",
            "off",
            "--filter",
            if filter { "on" } else { "off" },
        ];
        let run = otosense(&args);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let written = std::fs::read(&est).unwrap();
        assert!(
            written == row_by_row_with(&calibration, &trial, filter),
            "--filter {filter}: not the core's rows"
        );
    }
}

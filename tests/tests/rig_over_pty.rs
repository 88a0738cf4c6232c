//! The virtual rig and the monitor, as two processes over a real
//! pseudo-terminal (issue 4): nothing sent is lost from the log, the
//! estimates match the rig's ground truth, the MCAP file is a ROS 2 bag
//! that ROS 2's own decoder reads and that agrees with the log, and
//! Ctrl-C or a killed rig leave complete files, and a monitor never
//! follows a pty's number to the next rig; a host that stops reading for
//! 2 s sees the gap, counted, and recovers.

use std::{
    collections::{BTreeMap, BTreeSet},
    io::{BufRead, BufReader, Read},
    path::{Path, PathBuf},
    process::{Child, Command, Stdio},
    time::{Duration, Instant},
};

use nix::{sys::signal, unistd::Pid};
use system_tests::{otosense_bin, sample};

/// A child process that is killed if the test ends early, so that a failed
/// assertion leaves no rig running to load the tests after it.
struct Running(Child);

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl std::ops::Deref for Running {
    type Target = Child;
    fn deref(&self) -> &Child {
        &self.0
    }
}

impl std::ops::DerefMut for Running {
    fn deref_mut(&mut self) -> &mut Child {
        &mut self.0
    }
}

/// Starts `otosense sim` writing its ground truth to `truth`; returns it and
/// the pty path from its first line.
fn start_sim(truth: &Path) -> (Running, String) {
    start_sim_with(truth, &[])
}

/// [`start_sim`] with more of `sim`'s flags.
fn start_sim_with(truth: &Path, flags: &[&str]) -> (Running, String) {
    let mut sim = Running(
        Command::new(otosense_bin())
            .args([
                "sim",
                "--calibration",
                sample("calibration.toml").to_str().unwrap(),
            ])
            .args(flags)
            .arg("--truth")
            .arg(truth)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start sim"),
    );
    let mut line = String::new();
    BufReader::new(sim.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let path = line.trim().to_string();
    assert!(path.starts_with("/dev/pts/"), "first line: {line:?}");
    (sim, path)
}

fn monitor(port: &str, dir: &Path, duration_s: &str) -> Running {
    Running(
        Command::new(otosense_bin())
            .args([
                "monitor",
                "--port",
                port,
                "--headless",
                "--duration",
                duration_s,
            ])
            .arg("--log")
            .arg(dir.join("run.csv"))
            .arg("--mcap")
            .arg(dir.join("run.mcap"))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start monitor"),
    )
}

/// What an ended child wrote, stderr then stdout.
fn output(child: &mut Child) -> String {
    let mut text = String::new();
    if let Some(mut pipe) = child.stderr.take() {
        let _ = pipe.read_to_string(&mut text);
    }
    if let Some(mut pipe) = child.stdout.take() {
        let _ = pipe.read_to_string(&mut text);
    }
    text
}

fn wait(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        assert!(start.elapsed() < limit, "did not finish within {limit:?}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// `monitor --duration 5` on the rig at `port`, which is stopped then;
/// returns the CSV log's rows.
fn record_5_s(sim: &mut Running, port: &str, dir: &Path) -> Vec<BTreeMap<String, String>> {
    let mut mon = monitor(port, dir, "5");
    let status = wait(&mut mon, Duration::from_secs(30));
    interrupt(sim);
    wait(sim, Duration::from_secs(10));
    assert!(status.success(), "{}", output(&mut mon));
    read_csv(&dir.join("run.csv"))
}

fn interrupt(child: &Child) {
    signal::kill(Pid::from_raw(child.id() as i32), signal::Signal::SIGINT).unwrap();
}

/// A CSV as rows of named cells; every row must be as wide as the header.
fn read_csv(path: &Path) -> Vec<BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            assert_eq!(cells.len(), header.len(), "incomplete row: {l}");
            header
                .iter()
                .zip(cells)
                .map(|(h, c)| (h.to_string(), c.to_string()))
                .collect()
        })
        .collect()
}

fn num(row: &BTreeMap<String, String>, key: &str) -> f64 {
    row[key].parse().unwrap_or(f64::NAN)
}

/// The rig's truth log by sequence number: one row per frame it sent.
fn read_truth(path: &Path) -> BTreeMap<u64, BTreeMap<String, String>> {
    read_csv(path)
        .into_iter()
        .map(|r| (num(&r, "seq") as u64, r))
        .collect()
}

/// The frames the rig has sent so far, `(seq, t_s)`: its truth log's
/// complete rows (the last line may be half written).
fn sent_so_far(truth: &Path) -> Vec<(u64, f64)> {
    let text = std::fs::read_to_string(truth).unwrap_or_default();
    let mut lines: Vec<&str> = text.split('\n').skip(1).collect();
    lines.pop();
    lines
        .iter()
        .filter_map(|l| {
            let mut cells = l.split(',');
            Some((cells.next()?.parse().ok()?, cells.next()?.parse().ok()?))
        })
        .collect()
}

/// Waits until the rig's sent frames satisfy `done`, however long the
/// machine takes (up to a minute): a test waits for what it needs to see,
/// not for a time that an idle machine would need.
fn until_sent(truth: &Path, done: impl Fn(&[(u64, f64)]) -> bool) {
    let start = Instant::now();
    loop {
        let sent = sent_so_far(truth);
        if done(&sent) {
            return;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the rig sent {} frames in a minute",
            sent.len()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Frames the device skipped (dropped) among `sent`, after index `from`.
fn dropped_after(sent: &[(u64, f64)], from: usize) -> u64 {
    sent.get(from..)
        .unwrap_or_default()
        .windows(2)
        .map(|w| w[1].0.saturating_sub(w[0].0 + 1))
        .sum()
}

/// Every frame the rig sent, up to the last one logged, is in the log, once.
/// Frames the device dropped (its link full, on a loaded machine) were never
/// sent, so they are neither in the truth nor missed.
fn assert_every_sent_frame_logged(
    log: &[BTreeMap<String, String>],
    truth: &BTreeMap<u64, BTreeMap<String, String>>,
) {
    let logged: BTreeSet<u64> = log.iter().map(|r| num(r, "seq") as u64).collect();
    assert_eq!(logged.len(), log.len(), "no frame logged twice");
    let last = *logged.iter().max().expect("frames logged");
    let sent: BTreeSet<u64> = truth.keys().copied().filter(|&s| s <= last).collect();
    let missing: Vec<_> = sent.difference(&logged).collect();
    assert!(
        missing.is_empty(),
        "{} frames lost: {:?}",
        missing.len(),
        &missing[..missing.len().min(10)]
    );
    let unsent: Vec<_> = logged.difference(&sent).collect();
    assert!(
        unsent.len() <= 1,
        "logged but never sent by this rig: {:?}",
        &unsent[..unsent.len().min(10)]
    );
}

#[test]
fn every_frame_sent_is_logged_and_matches_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let truth_path = dir.path().join("truth.csv");
    let (mut sim, port) = start_sim(&truth_path);
    // Until 300 frames of the deployed robot (from 3.5 s) were sent, at
    // whatever pace the machine allows.
    let mut mon = monitor(&port, dir.path(), "120");
    until_sent(&truth_path, |sent| {
        sent.iter().filter(|&&(_, t_s)| t_s > 3.5).count() > 300
    });
    interrupt(&mon);
    let status = wait(&mut mon, Duration::from_secs(30));
    interrupt(&sim);
    wait(&mut sim, Duration::from_secs(10));
    assert!(status.success(), "{}", output(&mut mon));
    let log = read_csv(&dir.path().join("run.csv"));
    let truth = read_truth(&truth_path);
    assert_every_sent_frame_logged(&log, &truth);

    // After deployment the estimates track the truth (the sample set's
    // budget: a few mN, a few µm).
    // A real-time rig on a loaded host can miss a pump poll now and then:
    // the device then says so (`pump_stale`, alarm), which is allowed
    // rarely; nothing else may be flagged.
    let (mut force, mut dx, mut n, mut stale) = (0.0, 0.0, 0.0, 0.0);
    for row in log.iter().filter(|r| num(r, "t_s") > 3.5) {
        let t = &truth[&(num(row, "seq") as u64)];
        for i in 1..=6 {
            let key = format!("f{i}_mn");
            force += (num(row, &key) - num(t, &key)).abs();
        }
        dx += (num(row, "dx_mm") - num(t, "dx_mm")).abs();
        n += 1.0;
        match row["status"].as_str() {
            "ok" => {}
            "pump_stale" => stale += 1.0,
            other => panic!("seq {}: {other}", row["seq"]),
        }
    }
    assert!(n > 100.0, "{n} deployed rows");
    assert!(stale <= 0.02 * n, "{stale} of {n} rows with a stale pump");
    let (force, dx) = (force / (6.0 * n), dx / n);
    println!("over the pty: force MAE {force:.2} mN, dx MAE {dx:.4} mm, {n} rows");
    assert!(force < 8.0 && dx < 0.01, "{force} {dx}");
    // Raw readings are logged too.
    assert!(
        num(&log[log.len() - 1], "p1_kpa") > 100.0 && num(&log[log.len() - 1], "v1_ul") > 100.0
    );

    // The MCAP file reads back: ROS 2 messages, a wrench per logged row
    // (their contents: the_recording_is_a_ros2_bag_that_agrees_with_the_log).
    let bytes = std::fs::read(dir.path().join("run.mcap")).unwrap();
    let mut per_topic: BTreeMap<String, usize> = BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        assert_eq!(message.channel.message_encoding, "cdr");
        let schema = message.channel.schema.as_ref().expect("schema");
        assert_eq!(schema.encoding, "ros2msg");
        assert_eq!(&message.data[..4], [0, 1, 0, 0], "CDR little-endian");
        *per_topic.entry(message.channel.topic.clone()).or_default() += 1;
    }
    assert_eq!(
        per_topic.get("/otosense/wrench"),
        Some(&log.len()),
        "{per_topic:?}"
    );
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("summary section: the file was finished");
    assert!(summary.stats.is_some());
}

#[test]
fn ctrl_c_leaves_complete_files() {
    let dir = tempfile::tempdir().unwrap();
    let truth_path = dir.path().join("truth.csv");
    let (mut sim, port) = start_sim(&truth_path);
    let mut mon = monitor(&port, dir.path(), "60");
    until_sent(&truth_path, |sent| sent.len() > 150);
    interrupt(&mon);
    let status = wait(&mut mon, Duration::from_secs(10));
    interrupt(&sim);
    wait(&mut sim, Duration::from_secs(10));
    assert!(
        status.success(),
        "Ctrl-C is a normal end: {}",
        output(&mut mon)
    );
    let log = read_csv(&dir.path().join("run.csv"));
    assert!(log.len() > 100);
    assert_every_sent_frame_logged(&log, &read_truth(&truth_path));
    let bytes = std::fs::read(dir.path().join("run.mcap")).unwrap();
    assert!(
        mcap::Summary::read(&bytes).unwrap().is_some(),
        "MCAP finished on Ctrl-C"
    );
}

#[test]
fn a_killed_rig_leaves_a_log_complete_to_its_last_frame() {
    let dir = tempfile::tempdir().unwrap();
    let truth_path = dir.path().join("truth.csv");
    let (mut sim, port) = start_sim(&truth_path);
    let mut mon = monitor(&port, dir.path(), "60");
    until_sent(&truth_path, |sent| sent.len() > 150);
    sim.kill().unwrap();
    sim.wait().unwrap();
    // A second rig, started once the monitor has let go of the first's
    // terminal, usually gets the same number: the monitor must stop at once
    // rather than wait out its duration reading that rig as its own.
    std::thread::sleep(Duration::from_millis(300));
    let (_next, next_port) = start_sim(&dir.path().join("next-truth.csv"));
    let status = wait(&mut mon, Duration::from_secs(10));
    println!("killed rig at {port}, next rig at {next_port}");
    let said = output(&mut mon);
    assert!(status.success(), "{said}");
    assert!(said.contains("disconnected from"), "says so: {said}");
    let log = read_csv(&dir.path().join("run.csv"));
    assert!(log.len() > 100);
    assert_every_sent_frame_logged(&log, &read_truth(&truth_path));
}

#[test]
fn settings_sent_to_the_rig_change_its_alarm() {
    let dir = tempfile::tempdir().unwrap();
    let (mut sim, port) = start_sim(&dir.path().join("truth.csv"));
    // A radius smaller than the rig's tip ever stays within.
    let out = Command::new(otosense_bin())
        .args([
            "settings",
            "--port",
            &port,
            "--admissible-radius-mm",
            "0.01",
        ])
        .args(["--clear-margin-mm", "0.005"])
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        said.starts_with(&format!("settings in use on {port}: "))
            && said.contains("admissible radius 0.01 mm"),
        "{said}"
    );
    let log = record_5_s(&mut sim, &port, dir.path());
    let trusted: Vec<_> = log.iter().filter(|r| r["status"] == "ok").collect();
    // Tips that the default 1.45 mm would call safe now raise the alarm.
    let within_default = trusted
        .iter()
        .filter(|r| (0.01..1.4).contains(&num(r, "tip_mm")))
        .count();
    assert!(within_default > 50, "{within_default} rows");
    for row in &trusted {
        if num(row, "tip_mm") > 0.01 {
            assert_eq!(row["alarm"], "1", "seq {}", row["seq"]);
        }
    }
}

#[test]
fn a_device_restart_is_warned_and_the_calibration_uploaded_again() {
    let dir = tempfile::tempdir().unwrap();
    // The operator's calibration: the rig's robot, under another id, so
    // that the compiled-in one and the uploaded one can be told apart.
    let sample_text = std::fs::read_to_string(sample("calibration.toml")).unwrap();
    let ours = sample_text
        .lines()
        .map(|l| {
            if l.starts_with("id = ") {
                "id = 305419896"
            } else {
                l
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let cal = dir.path().join("ours.toml");
    std::fs::write(&cal, ours).unwrap();
    let (mut sim, port) = start_sim_with(
        &dir.path().join("truth.csv"),
        &["--fault", "4:device-reset"],
    );
    let mut mon = Running(
        Command::new(otosense_bin())
            .args(["monitor", "--port", &port, "--headless", "--duration", "8"])
            .arg("--calibration")
            .arg(&cal)
            .arg("--log")
            .arg(dir.path().join("run.csv"))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let status = wait(&mut mon, Duration::from_secs(30));
    interrupt(&sim);
    wait(&mut sim, Duration::from_secs(10));
    let said = output(&mut mon);
    assert!(status.success(), "{said}");
    let count = |what: &str| said.matches(what).count();
    assert_eq!(count("the device restarted"), 1, "{said}");
    // Once on connecting, once after the restart lost it.
    assert_eq!(count("uploading 12345678"), 2, "{said}");
    assert_eq!(
        count("calibration 12345678 uploaded and in use"),
        2,
        "{said}"
    );
    assert_eq!(
        count("WARNING: the calibration in use changed from 12345678 to 7c5e41bd"),
        1,
        "{said}"
    );
    let summary = said.lines().rfind(|l| l.starts_with("monitor: ")).unwrap();
    assert!(summary.contains("1 device restarts"), "{summary}");
    assert!(
        summary.contains("calibration changed from 12345678 to 7c5e41bd"),
        "{summary}"
    );
    // The log shows the restart: seq starts again from 0, and device time
    // with it, as a Teensy's clock does.
    let log = read_csv(&dir.path().join("run.csv"));
    let went_back = |key: &str| {
        log.windows(2)
            .filter(|w| num(&w[1], key) < num(&w[0], key))
            .count()
    };
    assert_eq!(went_back("seq"), 1);
    assert_eq!(went_back("t_s"), 1);
    // `estimate` replays such a log, row for row.
    let estimates = dir.path().join("run.estimates.csv");
    let out = Command::new(otosense_bin())
        .arg("estimate")
        .arg("--calibration")
        .arg(&cal)
        .arg("--input")
        .arg(dir.path().join("run.csv"))
        .arg("-o")
        .arg(&estimates)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(read_csv(&estimates).len(), log.len());
}

/// The Python of the venv with MCAP's ROS 2 decoder, made once
/// (tests/ros2/setup.sh) beside the build, as .ci/run does.
fn ros2_python() -> PathBuf {
    let venv = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .parent()
        .expect("the target directory")
        .join("ros2-venv");
    let setup = Path::new(env!("CARGO_MANIFEST_DIR")).join("ros2/setup.sh");
    let status = Command::new("bash")
        .arg(&setup)
        .arg(&venv)
        .status()
        .expect("bash runs");
    assert!(
        status.success(),
        "{} could not make {venv:?}",
        setup.display()
    );
    venv.join("bin/python")
}

#[test]
fn the_recording_is_a_ros2_bag_that_agrees_with_the_log() {
    let python = ros2_python();
    let dir = tempfile::tempdir().unwrap();
    // A fault and a device restart within the recording: diagnostics go to
    // ERROR and back, and the stamps start a new offset without going back.
    let (mut sim, port) = start_sim_with(
        &dir.path().join("truth.csv"),
        &[
            "--fault",
            "1.5:sensor3-missing:2.5",
            "--fault",
            "3.5:device-reset",
        ],
    );
    let log = record_5_s(&mut sim, &port, dir.path());
    let out = Command::new(&python)
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("ros2/check_mcap.py"))
        .arg(dir.path().join("run.mcap"))
        .arg(dir.path().join("run.csv"))
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "check_mcap.py: {said}");
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect("a JSON summary");
    println!("{summary:#}");

    assert_eq!(summary["frames"], log.len());
    assert_eq!(summary["boots"], 2, "the restart is in the recording");
    let topics = summary["topics"].as_object().expect("topics");
    let mut expected: BTreeSet<String> = [
        "wrench",
        "deflection",
        "tip",
        "tip_distance",
        "tip_bound",
        "alarm",
    ]
    .iter()
    .chain(&["diagnostics"])
    .map(|t| format!("/otosense/{t}"))
    .collect();
    for quantity in ["volume", "pressure", "contact", "force"] {
        expected.extend((1..=6).map(|i| format!("/otosense/{quantity}/actuator{i}")));
    }
    let got: BTreeSet<String> = topics
        .keys()
        .filter(|t| t.as_str() != "/otosense/log")
        .cloned()
        .collect();
    assert_eq!(got, expected);
    // Actuator 3's contact is unknown while its sensor is missing.
    let contact3 = topics["/otosense/contact/actuator3"].as_u64().unwrap();
    assert!(contact3 < log.len() as u64, "{contact3}");

    let diagnostics = &summary["diagnostics"];
    assert!(diagnostics["error"].as_u64().unwrap() >= 1, "{diagnostics}");
    let errors = diagnostics["error_messages"].as_array().unwrap();
    assert!(
        errors
            .iter()
            .any(|m| m.as_str().unwrap().contains("sensor_missing")),
        "{diagnostics}"
    );
    let last = &diagnostics["last"];
    assert_eq!(last["calibration_id"], "7c5e41bd");
    assert_eq!(last["calibration_source"], "compiled_in");
    assert_eq!(last["reset_cause"], "watchdog", "the restart's cause");
    assert_eq!(last["lever_mm"], "12.5");
    assert_eq!(last["admissible_radius_mm"], "1.45");
    assert_eq!(last["firmware_version"], "0.1.0");
    assert_eq!(last["n_actuators"], "6");
    assert!(summary["values_compared"].as_u64().unwrap() > 100 * log.len() as u64);
}

#[test]
fn a_host_that_stops_reading_for_2_s_sees_the_gap_and_recovers() {
    let dir = tempfile::tempdir().unwrap();
    let truth_path = dir.path().join("truth.csv");
    let (mut sim, port) = start_sim(&truth_path);
    // Ended by Ctrl-C once it has shown what it must.
    let started = Instant::now();
    let mut mon = monitor(&port, dir.path(), "120");
    until_sent(&truth_path, |sent| sent.len() > 300);
    // A busy laptop: the monitor does not read for 2 s, long enough on an
    // idle machine for the terminal's buffer (about a second of frames) to
    // fill and the device to drop more than 50 frames for want of room. The
    // first frame sent after the stall shows how many it dropped; a machine
    // too busy to get there in 2 s stalls the monitor again, twice as long.
    let pid = Pid::from_raw(mon.id() as i32);
    let mut hold = Duration::from_secs(2);
    loop {
        signal::kill(pid, signal::Signal::SIGSTOP).unwrap();
        let stopped = sent_so_far(&truth_path).len();
        std::thread::sleep(hold);
        signal::kill(pid, signal::Signal::SIGCONT).unwrap();
        let resumed = sent_so_far(&truth_path).len();
        until_sent(&truth_path, |sent| sent.len() > resumed + 1);
        if dropped_after(&sent_so_far(&truth_path), stopped) > 50 {
            break;
        }
        assert!(
            hold < Duration::from_secs(16),
            "no frame dropped in a stall of {hold:?}"
        );
        hold *= 2;
    }
    // It reads again: 1000 more frames sent (5 s on an idle machine), so
    // that whole seconds of it are read at the device's pace and not from
    // the backlog.
    let resumed_s = started.elapsed().as_secs_f64();
    let resumed = sent_so_far(&truth_path).len();
    until_sent(&truth_path, |sent| sent.len() > resumed + 1000);
    interrupt(&mon);
    let status = wait(&mut mon, Duration::from_secs(30));
    interrupt(&sim);
    wait(&mut sim, Duration::from_secs(10));
    let said = output(&mut mon);
    assert!(status.success(), "{said}");
    let log = read_csv(&dir.path().join("run.csv"));
    // Nothing the device sent was lost: what is missing, it dropped.
    assert_every_sent_frame_logged(&log, &read_truth(&truth_path));
    let gaps: Vec<(usize, u64)> = log
        .windows(2)
        .enumerate()
        .map(|(i, w)| (i, num(&w[1], "seq") as u64 - num(&w[0], "seq") as u64 - 1))
        .filter(|&(_, missing)| missing > 0)
        .collect();
    let &(at, missing) = gaps.iter().max_by_key(|g| g.1).expect("a gap in the log");
    assert!(missing > 50, "{missing} frames missing: {gaps:?}");
    // The device went on estimating (and driving its alarm) meanwhile: its
    // sequence numbers went on with its clock, never faster than the
    // sensors convert (how much slower is the machine's business).
    let (before, after) = (&log[at], &log[at + 1]);
    let cycles = num(after, "seq") - num(before, "seq");
    let cycle_ms = 1e3 * (num(after, "t_s") - num(before, "t_s")) / cycles;
    assert!(cycle_ms >= 4.0, "{cycle_ms} ms a cycle across the gap");
    // The monitor counts the gap, names the device's own count of what it
    // dropped, and recovers: frames at the full rate after it.
    let total_missing: u64 = gaps.iter().map(|g| g.1).sum();
    let summary = said.lines().rfind(|l| l.starts_with("monitor: ")).unwrap();
    assert!(
        summary.contains(&format!("{total_missing} lost")),
        "{summary}"
    );
    let dropped: u64 = summary
        .split(", ")
        .find_map(|p| p.strip_suffix(" dropped by the device"))
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no count of the device's drops: {summary}"));
    assert!(
        dropped >= total_missing,
        "{dropped} dropped, {total_missing} missing"
    );
    let after_gap = log.len() - at - 1;
    assert!(after_gap > 400, "{after_gap} frames after the gap");
    // The rate recovers: a second wholly after the stall in which the
    // monitor took frames at least at half the pace the device made them
    // after the gap (a monitor left behind, or stopped, would show far
    // less). Not the last second alone: on a busy machine any one second
    // may be starved, the device's average is not. A status line's first
    // field is the monitor's time, which started after `started`.
    let (first, last) = (&log[at + 1], &log[log.len() - 1]);
    let device_fps =
        (num(last, "seq") - num(first, "seq")) / (num(last, "t_s") - num(first, "t_s"));
    let rates: Vec<(f64, f64)> = said
        .lines()
        .filter_map(|l| {
            let mut fields = l.split(" · ");
            let at_s = fields.next()?.strip_suffix(" s")?.parse().ok()?;
            let fps = fields.next()?.strip_suffix(" fps")?.parse().ok()?;
            Some((at_s, fps))
        })
        .collect();
    assert!(
        rates
            .iter()
            .any(|&(at_s, fps)| at_s - 1.0 >= resumed_s && fps >= device_fps / 2.0),
        "the rate recovers to the device's {device_fps:.0} fps after {resumed_s:.1} s: {rates:?}"
    );
}

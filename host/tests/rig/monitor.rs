//! `otosense monitor` as a process, on a real pseudo-terminal: nothing sent
//! is missing from the log, and the files stay whole through a device that
//! dies, a replug, and Ctrl-C.

use std::{
    path::Path,
    process::{Child, Stdio},
    time::{Duration, Instant},
};

use nix::{
    sys::signal::{Signal, kill},
    unistd::Pid,
};

use crate::{
    cell,
    fake::{Behaviour, FakeDevice, PATIENCE, estimate, estimates, frame},
    otosense, read_csv, stderr,
};
use protocol::DeviceMessage;

fn monitor(port: &str, extra: &[&str]) -> Child {
    otosense()
        .args(["monitor", "--port", port])
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("monitor starts")
}

/// Waits until the log holds `rows` complete rows (it is flushed per read).
fn wait_rows(path: &Path, rows: usize) {
    let deadline = Instant::now() + PATIENCE;
    loop {
        let lines = std::fs::read(path).map_or(0, |t| t.iter().filter(|&&b| b == b'\n').count());
        if lines > rows {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "the log never reached {rows} rows"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn seqs(path: &Path) -> Vec<u32> {
    let (header, rows) = read_csv(path);
    rows.iter()
        .map(|r| cell(&header, r, "seq").parse().expect("seq"))
        .collect()
}

/// Messages on `topic` in the finished MCAP file at `path`.
fn message_count(path: &Path, topic: &str) -> usize {
    let bytes = std::fs::read(path).expect("mcap");
    mcap::Summary::read(&bytes)
        .expect("mcap summary parses")
        .expect("mcap file is finished");
    mcap::MessageStream::new(&bytes)
        .expect("stream")
        .map(|m| m.expect("message"))
        .filter(|m| m.channel.topic == topic)
        .count()
}

#[test]
fn every_frame_sent_is_logged_and_garbage_is_counted() {
    let device = FakeDevice::start(Behaviour::default());
    let dir = tempfile::tempdir().expect("tempdir");
    let (csv, mcap) = (dir.path().join("run.csv"), dir.path().join("run.mcap"));
    let (csv_s, mcap_s) = (csv.display().to_string(), mcap.display().to_string());
    let child = monitor(
        &device.path,
        &[
            "--headless",
            "--duration",
            "2",
            "--log",
            &csv_s,
            "--mcap",
            &mcap_s,
        ],
    );
    device.wait_for_stream_start();
    device.send([estimates(0..150), vec![1, 2, 3, 0], estimates(150..200)].concat());
    let out = child.wait_with_output().expect("monitor ends");
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert_eq!(seqs(&csv), (0..200).collect::<Vec<_>>());
    assert!(
        err.contains("monitor: 200 frames, 0 lost, 1 corrupted (3 bytes), 20 alarms"),
        "{err}"
    );
    assert!(
        err.contains("firmware 0.1.0-test, calibration 0000004d, 6 actuators"),
        "{err}"
    );
    // A ROS 2 bag by default: a wrench and an alarm per frame.
    assert_eq!(message_count(&mcap, "/otosense/wrench"), 200);
    assert_eq!(message_count(&mcap, "/otosense/alarm"), 200);
    let (header, rows) = read_csv(&csv);
    assert_eq!(cell(&header, &rows[199], "t_s"), "1.995000");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout
            .lines()
            .any(|l| l.contains("200 frames · 0 lost · 1 corrupted")),
        "{stdout}"
    );
}

#[test]
fn a_killed_device_leaves_a_whole_log_and_the_monitor_goes_on() {
    let device = FakeDevice::start(Behaviour::default());
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("run.csv");
    let csv_s = csv.display().to_string();
    // A stable name, as a Teensy's port is: a bare pty is never reopened.
    let port = dir.path().join("teensy");
    std::os::unix::fs::symlink(&device.path, &port).expect("symlink");
    // No --headless: with stdout not a terminal it prints status lines anyway.
    let child = monitor(
        &port.display().to_string(),
        &["--duration", "3", "--log", &csv_s],
    );
    device.wait_for_stream_start();
    let cut = frame(&DeviceMessage::Estimate(estimate(50)));
    device.send([estimates(0..50), cut[..40].to_vec()].concat());
    wait_rows(&csv, 50);
    // Unplugged, the stable name goes first (as udev removes it): the pty's
    // number may be handed to another test's device at once.
    std::fs::remove_file(&port).expect("unplug");
    device.kill();
    let out = child.wait_with_output().expect("monitor ends");
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert_eq!(seqs(&csv), (0..50).collect::<Vec<_>>());
    assert!(err.contains("disconnected from"), "{err}");
    assert!(err.contains("monitor: 50 frames, 0 lost"), "{err}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.lines().any(|l| l.ends_with("· disconnected")),
        "{stdout}"
    );
}

#[test]
fn unplug_and_replug_reconnects_and_keeps_logging() {
    let dir = tempfile::tempdir().expect("tempdir");
    let port = dir.path().join("teensy");
    let csv = dir.path().join("run.csv");
    let first = FakeDevice::start(Behaviour::default());
    std::os::unix::fs::symlink(&first.path, &port).expect("symlink");
    let csv_s = csv.display().to_string();
    let child = monitor(
        &port.display().to_string(),
        &["--headless", "--duration", "4", "--log", &csv_s],
    );
    first.wait_for_stream_start();
    first.send(estimates(0..20));
    wait_rows(&csv, 20);
    std::fs::remove_file(&port).expect("unplug");
    first.kill();

    let second = FakeDevice::start(Behaviour::default());
    std::os::unix::fs::symlink(&second.path, &port).expect("replug");
    second.wait_for_stream_start();
    second.send(estimates(0..30));
    wait_rows(&csv, 50);

    let out = child.wait_with_output().expect("monitor ends");
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    let expected: Vec<u32> = (0..20).chain(0..30).collect();
    assert_eq!(seqs(&csv), expected);
    assert!(err.contains("disconnected from"), "{err}");
    assert!(err.contains("reconnected to"), "{err}");
    assert!(
        err.contains("50 frames, 0 lost") && err.contains("1 device restarts, 1 reconnections"),
        "{err}"
    );
}

#[test]
fn ctrl_c_flushes_and_finishes_the_files() {
    let device = FakeDevice::start(Behaviour::default());
    let dir = tempfile::tempdir().expect("tempdir");
    let (csv, mcap) = (dir.path().join("run.csv"), dir.path().join("run.mcap"));
    let (csv_s, mcap_s) = (csv.display().to_string(), mcap.display().to_string());
    let child = monitor(
        &device.path,
        &[
            "--headless",
            "--log",
            &csv_s,
            "--mcap",
            &mcap_s,
            "--mcap-encoding",
            "json",
        ],
    );
    device.wait_for_stream_start();
    device.send(estimates(0..100));
    wait_rows(&csv, 100);
    kill(Pid::from_raw(child.id() as i32), Signal::SIGINT).expect("SIGINT");
    let out = child.wait_with_output().expect("monitor ends");
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert_eq!(seqs(&csv).len(), 100);
    assert_eq!(message_count(&mcap, "/otosense/estimate"), 100);
    assert!(err.contains("monitor: 100 frames"), "{err}");
}

#[test]
fn a_device_of_another_protocol_version_is_refused() {
    let device = FakeDevice::start(Behaviour {
        protocol_version: Some(9),
        ..Behaviour::default()
    });
    let out = monitor(&device.path, &["--headless", "--duration", "20"])
        .wait_with_output()
        .expect("monitor ends");
    assert_eq!(out.status.code(), Some(5));
    let err = stderr(&out);
    assert!(
        err.contains(&format!(
            "otosense: the device speaks protocol version 9, this otosense speaks {}",
            protocol::PROTOCOL_VERSION
        )),
        "{err}"
    );
}

#[test]
fn a_missing_port_is_one_line() {
    let out = monitor("/nonexistent/ttyACM9", &["--headless", "--duration", "1"])
        .wait_with_output()
        .expect("monitor ends");
    assert_eq!(out.status.code(), Some(5));
    let err = stderr(&out);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with("otosense: cannot open /nonexistent/ttyACM9: "),
        "{err}"
    );
}

#[test]
fn the_dashboard_draws_on_a_terminal_and_ctrl_c_gives_it_back() {
    use std::{
        fs::File,
        io::{Read, Write},
        os::fd::AsFd,
        sync::{Arc, Mutex},
    };

    let device = FakeDevice::start(Behaviour::default());
    let size = nix::pty::Winsize {
        ws_row: 30,
        ws_col: 100,
        ws_xpixel: 0,
        ws_ypixel: 0,
    };
    let terminal = nix::pty::openpty(Some(&size), None).expect("terminal pty");
    let cloexec = nix::fcntl::FcntlArg::F_SETFD(nix::fcntl::FdFlag::FD_CLOEXEC);
    nix::fcntl::fcntl(terminal.master.as_fd(), cloexec).expect("cloexec");
    let tty = File::from(terminal.slave);
    let stdio = || std::process::Stdio::from(tty.try_clone().expect("tty"));
    let child = otosense()
        .args(["monitor", "--port", &device.path])
        .stdin(stdio())
        .stdout(stdio())
        .stderr(Stdio::piped())
        .spawn()
        .expect("monitor starts");
    drop(tty);
    let mut screen = File::from(terminal.master);
    let shown = Arc::new(Mutex::new(Vec::new()));
    let reader = {
        let (mut screen, shown) = (screen.try_clone().expect("master"), shown.clone());
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while let Ok(n) = screen.read(&mut buf) {
                if n == 0 {
                    break;
                }
                shown.lock().expect("lock").extend_from_slice(&buf[..n]);
            }
        })
    };
    device.wait_for_stream_start();
    device.send(estimates(0..20));
    let deadline = Instant::now() + PATIENCE;
    while !String::from_utf8_lossy(&shown.lock().expect("lock")).contains("frames 20") {
        assert!(
            Instant::now() < deadline,
            "the dashboard never showed the frames"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // In raw mode Ctrl-C is a key, not a signal.
    screen.write_all(b"\x03").expect("press Ctrl-C");
    let out = child.wait_with_output().expect("monitor ends");
    drop(screen);
    let _ = reader.join();
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("monitor: 20 frames, 0 lost"), "{err}");
    let shown = String::from_utf8_lossy(&shown.lock().expect("lock")).into_owned();
    assert!(shown.contains("otosense monitor"), "the title was drawn");
    assert!(
        shown.contains("\u{1b}[?1049l"),
        "the terminal was given back"
    );
}

#[test]
fn a_closed_stdout_does_not_stop_the_recording() {
    let device = FakeDevice::start(Behaviour::default());
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("run.csv");
    let csv_s = csv.display().to_string();
    let mut child = monitor(
        &device.path,
        &["--headless", "--duration", "2.5", "--log", &csv_s],
    );
    drop(child.stdout.take());
    device.wait_for_stream_start();
    device.send(estimates(0..10));
    let out = child.wait_with_output().expect("monitor ends");
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("monitor: 10 frames"));
    assert_eq!(seqs(&csv).len(), 10);
}

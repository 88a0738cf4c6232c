//! `otosense calibration upload` against a fake device on a pty.

use std::{path::PathBuf, process::Output, thread, time::Duration};

use estimator_core::Calibration;
use otosense::link::exchange::Exchange;
use protocol::{DeviceMessage, RefuseReason, heapless};

use crate::{
    fake::{Behaviour, FakeDevice, Seen, Verdict, frame},
    otosense, stderr,
};

fn sample_calibration() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/sample/calibration.toml")
}

fn upload(device: &FakeDevice) -> Output {
    otosense()
        .args(["calibration", "upload"])
        .arg(sample_calibration())
        .args(["--port", &device.path])
        .output()
        .expect("upload runs")
}

#[test]
fn the_device_gets_the_calibration_in_single_precision() {
    let device = FakeDevice::start(Behaviour::default());
    let out = upload(&device);
    assert!(out.status.success(), "{}", stderr(&out));
    let blob = device.wait_for(|s| match s {
        Seen::Upload(blob) => Some(blob),
        Seen::Host(_) => None,
    });
    let received: Calibration<f32> = postcard::from_bytes(&blob).expect("blob decodes");
    let file = otosense::calibration_file::read(&sample_calibration()).expect("sample reads");
    // The hysteresis models too: the device's step sees the host's.
    let expected = file.calibration().cast::<f32>();
    assert!(
        expected
            .actuators
            .iter()
            .all(|a| a.hysteresis.model().is_some())
    );
    assert_eq!(received, expected);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = format!(
        "calibration {} uploaded to {} and in use (",
        received.id, device.path
    );
    assert!(stdout.starts_with(&line), "{stdout}");
}

fn refused_with(verdict: Verdict) -> String {
    let device = FakeDevice::start(Behaviour {
        verdict,
        ..Behaviour::default()
    });
    let out = upload(&device);
    assert_eq!(out.status.code(), Some(5));
    let err = stderr(&out);
    assert_eq!(err.lines().count(), 1, "{err}");
    err
}

#[test]
fn a_refusal_is_reported_with_its_reason() {
    let detail = heapless::String::try_from("stiffness not positive").expect("short");
    let err = refused_with(Verdict::Refuse(RefuseReason::InvalidCalibration(detail)));
    assert_eq!(
        err.trim(),
        "otosense: the device refused the calibration: invalid: stiffness not positive"
    );
    let err = refused_with(Verdict::Refuse(RefuseReason::Busy));
    assert!(err.contains("refused the calibration: it is busy"), "{err}");
}

#[test]
fn an_ack_for_another_calibration_is_an_error() {
    let id = otosense::calibration_file::read(&sample_calibration())
        .expect("sample reads")
        .calibration()
        .id;
    let err = refused_with(Verdict::AckOther(12));
    let expected = format!("the device acknowledged calibration 12, not {id}");
    assert!(err.contains(&expected), "{err}");
}

#[test]
fn an_answer_read_before_it_is_asked_for_is_kept() {
    let device = FakeDevice::start(Behaviour::default());
    let mut exchange = Exchange::open(Some(&device.path), 115_200).expect("hello answered");
    // A device that acks the commit at once: the ack is read while the
    // upload still looks for a refusal.
    device.send(frame(&DeviceMessage::CalibrationAck { id: 7 }));
    thread::sleep(Duration::from_millis(300));
    let refusal = |m: &DeviceMessage| matches!(m, DeviceMessage::CalibrationRefused { .. });
    assert_eq!(exchange.arrived(refusal).expect("reads"), None);
    let ack = |m: &DeviceMessage| matches!(m, DeviceMessage::CalibrationAck { .. });
    assert_eq!(
        exchange.answer(ack).expect("reads"),
        Some(DeviceMessage::CalibrationAck { id: 7 })
    );
}

#[test]
fn a_silent_device_times_out() {
    let err = refused_with(Verdict::Silent);
    assert!(err.contains("no answer to the upload within 3 s"), "{err}");
}

#[test]
fn a_device_that_never_says_hello_is_not_sent_anything() {
    let device = FakeDevice::start(Behaviour {
        protocol_version: None,
        ..Behaviour::default()
    });
    let out = upload(&device);
    assert_eq!(out.status.code(), Some(5));
    assert!(stderr(&out).contains("no answer to a hello within 3 s"));
}

#[test]
fn an_invalid_calibration_is_refused_before_any_port_is_opened() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bad = dir.path().join("bad.toml");
    let text = std::fs::read_to_string(sample_calibration()).expect("sample");
    std::fs::write(
        &bad,
        text.replace(
            "sensor_range_kpa = [0.0, 172.369]",
            "sensor_range_kpa = [5.0, 1.0]",
        ),
    )
    .expect("write");
    let out = otosense()
        .args(["calibration", "upload"])
        .arg(&bad)
        .args(["--port", "/nonexistent/port"])
        .output()
        .expect("upload runs");
    assert_eq!(out.status.code(), Some(3), "{}", stderr(&out));
    assert!(stderr(&out).contains("bad.toml"));
}

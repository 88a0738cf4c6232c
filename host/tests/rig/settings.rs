//! `otosense settings` against a fake device on a pty: what the device is
//! sent, its refusal or silence reported in one line, and flags the device
//! would refuse caught before any port is opened.

use std::process::Output;

use protocol::{HostMessage, RefuseReason};

use crate::{
    fake::{Behaviour, FakeDevice, SETTINGS_REFUSAL, Seen, Verdict},
    otosense, stderr,
};

fn settings(port: &str, flags: &[&str]) -> Output {
    otosense()
        .args(["settings", "--port", port])
        .args(flags)
        .output()
        .expect("settings runs")
}

#[test]
fn the_device_gets_the_flags_and_unset_ones_at_their_defaults() {
    let device = FakeDevice::start(Behaviour::default());
    let out = settings(
        &device.path,
        &["--contact-threshold-mn", "20", "--lever-mm", "9"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let sent = device.wait_for(|s| match s {
        Seen::Host(HostMessage::SetSettings(s)) => Some(s),
        _ => None,
    });
    assert_eq!(
        sent,
        protocol::Settings {
            contact_threshold_mn: Some(20.0),
            lever_mm: 9.0,
            admissible_radius_mm: 1.45,
            clear_margin_mm: 0.05,
            alarm_z: estimator_core::settings::DEFAULT_ALARM_Z as f32,
            filter: true,
        }
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.starts_with(&format!(
            "settings in use on {}: contact threshold 20 mN, lever 9 mm, admissible radius \
             1.45 mm, alarm clear margin 0.05 mm, alarm z 1.6448536 (",
            device.path
        )),
        "{stdout}"
    );
}

#[test]
fn a_refusal_is_reported_with_the_device_reason() {
    let device = FakeDevice::start(Behaviour {
        verdict: Verdict::Refuse(RefuseReason::Busy),
        ..Behaviour::default()
    });
    let out = settings(&device.path, &[]);
    assert_eq!(out.status.code(), Some(5));
    assert_eq!(
        stderr(&out).trim(),
        format!(
            "otosense: {}: the device refused the settings: {SETTINGS_REFUSAL}",
            device.path
        )
    );
}

#[test]
fn a_silent_device_times_out() {
    let device = FakeDevice::start(Behaviour {
        verdict: Verdict::Silent,
        ..Behaviour::default()
    });
    let out = settings(&device.path, &[]);
    assert_eq!(out.status.code(), Some(5));
    let err = stderr(&out);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("no answer to the settings within 3 s"),
        "{err}"
    );
}

#[test]
fn settings_the_device_would_refuse_are_a_usage_error() {
    for (flags, why) in [
        (&["--lever-mm", "-1"][..], "lever must be"),
        (
            &["--admissible-radius-mm", "inf"][..],
            "admissible radius must be",
        ),
        (
            &["--contact-threshold-mn", "NaN"][..],
            "contact threshold must be",
        ),
        (
            &[
                "--admissible-radius-mm",
                "0.04",
                "--clear-margin-mm",
                "0.05",
            ][..],
            "alarm clear margin must be",
        ),
    ] {
        let out = settings("/nonexistent/port", flags);
        assert_eq!(out.status.code(), Some(2), "{flags:?}");
        let err = stderr(&out);
        assert!(
            err.starts_with("error: the device would refuse these settings: ") && err.contains(why),
            "{flags:?}: {err}"
        );
    }
}

//! A recording of the device replayed offline says what the device said:
//! the virtual rig's frames, logged by the monitor's own CSV logger, run
//! through `otosense estimate` with the device's settings, give the
//! device's alarm, status and estimates on every frame — the alarm rule,
//! its latch and the plausibility monitors being one implementation.

use std::collections::BTreeMap;

use estimator_core::Settings;
use otosense::{
    cmd::estimate::{self, Zero},
    record::csv_log::CsvLog,
};
use protocol::{Decoder, DeviceMessage, EstimateFrame, HostMessage};
use system_tests::sample;
use virtual_rig::{MemoryPort, Rig, Script};

fn read_csv(path: &std::path::Path) -> Vec<BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines
        .map(|l| {
            header
                .iter()
                .zip(l.split(','))
                .map(|(h, c)| (h.to_string(), c.to_string()))
                .collect()
        })
        .collect()
}

/// Runs the rig for `seconds` with `settings` on the device, a sensor
/// freezing and an actuator leaking on the way; returns every frame.
fn record(settings: Settings<f32>, seconds: u64) -> Vec<EstimateFrame> {
    let cal = calfile::parse(&std::fs::read_to_string(sample("calibration.toml")).unwrap())
        .unwrap()
        .calibration()
        .clone();
    let mut rig: Rig<6> = Rig::new(cal.clone(), &cal, Script::default(), |c| {
        c.settings = settings
    })
    .unwrap();
    let (host, mut port) = MemoryPort::pair(1 << 24);
    let mut buf = [0u8; protocol::MAX_HOST_FRAME_LEN];
    host.send(protocol::encode(&HostMessage::StartStream, &mut buf).unwrap());
    let mut cycles = rig.run(5_000_000, 100, &mut port);
    rig.injector().sensor(2, |f| f.stuck = true);
    cycles.extend(rig.run(1_000_000, 100, &mut port));
    rig.injector().sensor(2, |f| f.stuck = false);
    rig.leak(4, true);
    cycles.extend(rig.run((seconds - 6) * 1_000_000, 100, &mut port));
    assert!(
        cycles.iter().all(|c| c.sent),
        "a frame the device did not send"
    );
    let mut decoder = Decoder::<DeviceMessage, { protocol::MAX_DEVICE_FRAME_LEN }>::new();
    decoder
        .push(&host.take())
        .filter_map(|m| match m.unwrap() {
            DeviceMessage::Estimate(f) => Some(f),
            _ => None,
        })
        .collect()
}

#[test]
fn estimate_on_a_recording_reproduces_the_devices_alarm_frame_for_frame() {
    // Not the defaults: the replay must take the device's settings.
    let settings = Settings {
        contact_threshold_mn: Some(40.0),
        lever_mm: 15.0,
        admissible_radius_mm: 1.3,
        clear_margin_mm: 0.1,
        alarm_z: 2.0,
        filter: true,
    };
    let frames = record(settings, 12);
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.csv");
    let mut csv = CsvLog::create(&log).unwrap();
    for f in &frames {
        csv.write(f).unwrap();
    }
    csv.flush().unwrap();
    let replayed = dir.path().join("replayed.csv");
    let calibration = sample("calibration.toml");
    let summary = estimate::run(&calibration, &log, &replayed, &settings, Zero::Auto).unwrap();

    let (device, offline) = (read_csv(&log), read_csv(&replayed));
    assert_eq!(device.len(), frames.len());
    assert_eq!(offline.len(), device.len());
    let mut mismatches = 0;
    for (d, o) in device.iter().zip(&offline) {
        for column in ["alarm", "status", "tip_mm", "fx_mn", "c3", "f5_mn"] {
            if d[column] != o[column] {
                mismatches += 1;
                eprintln!("seq {}: {column} {} ≠ {}", d["seq"], d[column], o[column]);
            }
        }
    }
    let alarms = device.iter().filter(|r| r["alarm"] == "1").count();
    let safe = device.len() - alarms;
    let has = |name: &str| device.iter().any(|r| r["status"].contains(name));
    println!(
        "replay: {} frames, {alarms} with the alarm, {safe} without, {mismatches} mismatches",
        device.len()
    );
    assert_eq!(mismatches, 0);
    assert_eq!(summary.alarms as usize, alarms);
    // The recording exercises the rule: the latch fell, rose again, and
    // both plausibility monitors and a device fault fired.
    assert!(safe > 100 && alarms > 100, "{safe} safe, {alarms} alarms");
    assert!(has("sensor_stuck") && has("pressure_implausible") && has("pump_stale"));
    // A recording longer than one chunk: the latch and the monitors carry
    // across chunk boundaries.
    assert!(std::fs::metadata(&log).unwrap().len() > 2 * (1 << 18));
}

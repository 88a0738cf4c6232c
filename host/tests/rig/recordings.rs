//! The monitor's recordings, written from decoded frames and read back.

use std::collections::BTreeMap;

use byteorder::LittleEndian;
use otosense::{
    estimates::{header_columns, push_row},
    record::{
        csv_log::CsvLog,
        mcap_log::{McapEncoding, McapLog},
    },
};
use protocol::{
    CalibrationSource, DeviceMessage, DeviceState, LogLevel, ResetCause, Settings, heapless,
};
use serde::Deserialize;

use crate::{
    cell,
    fake::{estimate, hello},
    read_csv,
};

#[test]
fn csv_log_has_the_contract_columns_and_every_frame() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("run.csv");
    let mut log = CsvLog::create(&path).expect("create");
    let mut broken = estimate(7);
    broken.volumes_ul[2] = f32::NAN;
    broken.forces_mn[2] = f32::NAN;
    broken.tip_mm = f32::NAN;
    broken.status = 1 | (1 << 22);
    let mut short = estimate(8);
    short.forces_mn.truncate(4);
    short.volumes_ul.truncate(4);
    short.pressures_kpa.truncate(4);
    let frames = [estimate(0), estimate(1), broken.clone(), short];
    for f in &frames {
        log.write(f).expect("write");
    }
    log.flush().expect("flush");

    let (header, rows) = read_csv(&path);
    let mut expected = vec!["seq".to_string(), "t_s".to_string()];
    expected.extend((1..=6).map(|i| format!("v{i}_ul")));
    expected.extend((1..=6).map(|i| format!("p{i}_kpa")));
    expected.extend(header_columns(6));
    assert_eq!(header, expected);
    assert_eq!(rows.len(), frames.len());

    let first = &rows[1];
    assert_eq!(cell(&header, first, "seq"), "1");
    assert_eq!(cell(&header, first, "t_s"), "1.005000");
    assert_eq!(cell(&header, first, "v1_ul"), "410.5");
    assert_eq!(cell(&header, first, "p6_kpa"), "104.26");
    assert_eq!(cell(&header, first, "c1"), "1");
    assert_eq!(cell(&header, first, "c2"), "0");
    assert_eq!(cell(&header, first, "status"), "ok");

    // The estimate columns are exactly what `estimate` writes for the same values.
    let mut shared = Vec::new();
    push_row(&mut shared, &broken, 6);
    let line = std::fs::read_to_string(&path).expect("read");
    let third = line.lines().nth(3).expect("row 3");
    assert!(third.ends_with(std::str::from_utf8(&shared).expect("utf8")));

    let row = &rows[2];
    assert_eq!(cell(&header, row, "v3_ul"), "");
    assert_eq!(
        cell(&header, row, "c3"),
        "",
        "unknown force: unknown contact"
    );
    assert_eq!(cell(&header, row, "f3_mn"), "");
    assert_eq!(cell(&header, row, "tip_mm"), "");
    assert_eq!(cell(&header, row, "status"), "sensor_fault;no_calibration");
    assert_eq!(cell(&header, row, "thx_deg"), "0.0573");

    // A frame with fewer actuators keeps the header's width, empty beyond.
    let row = &rows[3];
    assert_eq!(cell(&header, row, "f4_mn"), "88.000");
    assert_eq!(cell(&header, row, "f5_mn"), "");
    assert_eq!(cell(&header, row, "v6_ul"), "");
}

#[test]
fn csv_header_follows_the_hello_before_any_frame() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("run.csv");
    let mut log = CsvLog::create(&path).expect("create");
    log.set_actuators(3).expect("header");
    log.write(&estimate(0)).expect("write");
    log.flush().expect("flush");
    let (header, rows) = read_csv(&path);
    assert!(header.contains(&"f3_mn".to_string()));
    assert!(!header.contains(&"f4_mn".to_string()));
    assert_eq!(rows[0].len(), header.len());
}

#[test]
fn json_mcap_reads_back_with_a_schema_per_kind() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("run.mcap");
    let mut mcap = McapLog::create(&path, McapEncoding::Json).expect("create");
    let received = 1_700_000_000_000_000_000u64;
    let mut nan = estimate(2);
    nan.tip_mm = f32::NAN;
    let messages = [
        hello(1),
        DeviceMessage::Estimate(estimate(0)),
        DeviceMessage::Estimate(estimate(1)),
        DeviceMessage::Estimate(nan),
        DeviceMessage::Fault {
            t_us: 1_010_000,
            raised: 1 << 18,
            cleared: 0,
            status: 1 << 18,
        },
        DeviceMessage::Log {
            t_us: 1_020_000,
            level: LogLevel::Warn,
            text: heapless::String::try_from("sensor 3 slow").expect("short"),
        },
        DeviceMessage::Pong { nonce: 1 },
    ];
    for (i, m) in messages.iter().enumerate() {
        mcap.write(m, received + i as u64 * 1000).expect("write");
    }
    mcap.flush().expect("flush");
    mcap.finish().expect("finish");

    let bytes = std::fs::read(&path).expect("read");
    let summary = mcap::Summary::read(&bytes)
        .expect("summary parses")
        .expect("file is finished");
    let channels: BTreeMap<String, (String, String, String)> = summary
        .channels
        .values()
        .map(|c| {
            let schema = c.schema.as_ref().expect("schema");
            (
                c.topic.clone(),
                (
                    c.message_encoding.clone(),
                    schema.name.clone(),
                    schema.encoding.clone(),
                ),
            )
        })
        .collect();
    let expect = |name: &str| {
        (
            "json".to_string(),
            name.to_string(),
            "jsonschema".to_string(),
        )
    };
    assert_eq!(channels["/otosense/estimate"], expect("otosense.Estimate"));
    assert_eq!(channels["/otosense/fault"], expect("otosense.Fault"));
    assert_eq!(channels["/otosense/log"], expect("foxglove.Log"));
    assert_eq!(channels["/otosense/hello"], expect("otosense.Hello"));
    for c in summary.channels.values() {
        let schema = c.schema.as_ref().expect("schema");
        let parsed: serde_json::Value = serde_json::from_slice(&schema.data).expect("schema json");
        assert_eq!(parsed["type"], "object");
    }
    assert_eq!(summary.stats.as_ref().map(|s| s.message_count), Some(6));

    let mut by_topic: BTreeMap<String, Vec<serde_json::Value>> = BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes).expect("stream") {
        let message = message.expect("message");
        let body: serde_json::Value = serde_json::from_slice(&message.data).expect("json");
        assert!(message.log_time >= received);
        if message.channel.topic == "/otosense/estimate" {
            let t_us = (body["t_s"].as_f64().expect("t_s") * 1e6).round() as u64;
            assert_eq!(
                message.publish_time,
                t_us * 1000,
                "publish time is device time"
            );
        }
        by_topic
            .entry(message.channel.topic.clone())
            .or_default()
            .push(body);
    }
    let estimates = &by_topic["/otosense/estimate"];
    assert_eq!(estimates.len(), 3);
    assert_eq!(estimates[1]["seq"], 1);
    assert_eq!(estimates[1]["forces_mn"][0], 21.0);
    assert_eq!(estimates[1]["contact"][0], true);
    assert!(estimates[2]["tip_mm"].is_null(), "NaN is null");
    let fault = &by_topic["/otosense/fault"][0];
    assert_eq!(fault["raised"][0], "sensor_timeout");
    let log = &by_topic["/otosense/log"][0];
    assert_eq!(log["message"], "sensor 3 slow");
    assert_eq!(log["level"], 3);
    assert_eq!(
        by_topic["/otosense/hello"][0]["firmware_version"],
        "0.1.0-test"
    );
}

// The ROS 2 types' fields in their order, to read the CDR back here (the
// format's own decoder reads it in tests/ros2/check_mcap.py).
#[derive(Deserialize)]
struct Time {
    sec: i32,
    nanosec: u32,
}
#[derive(Deserialize)]
struct Header {
    stamp: Time,
    frame_id: String,
}
#[derive(Deserialize)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}
#[derive(Deserialize)]
struct WrenchStamped {
    header: Header,
    force: Vector3,
    torque: Vector3,
}
#[derive(Deserialize)]
struct KeyValue {
    key: String,
    value: String,
}
#[derive(Deserialize)]
struct DiagnosticStatus {
    level: u8,
    name: String,
    message: String,
    _hardware_id: String,
    values: Vec<KeyValue>,
}
#[derive(Deserialize)]
struct DiagnosticArray {
    _header: Header,
    status: Vec<DiagnosticStatus>,
}

fn cdr<'a, T: Deserialize<'a>>(data: &'a [u8]) -> T {
    assert_eq!(data[..4], [0, 1, 0, 0], "CDR, little-endian");
    cdr_encoding::from_bytes::<T, LittleEndian>(&data[4..])
        .expect("decodes")
        .0
}

#[test]
fn ros2_mcap_has_standard_types_si_units_and_device_time_on_the_host_clock() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("run.mcap");
    let mut mcap = McapLog::create(&path, McapEncoding::Ros2).expect("create");
    // Everything arrives in one burst, a second after the first frame.
    let received = 1_700_000_000_000_000_000u64;
    let state = DeviceState {
        t_us: 0,
        settings: Settings {
            lever_mm: 20.0,
            ..Settings::default()
        },
        calibration_id: 0x4d,
        calibration_source: CalibrationSource::Uploaded,
        reset_cause: ResetCause::PowerOn,
    };
    let mut unknown = estimate(2);
    unknown.forces_mn[2] = f32::NAN;
    unknown.status = 1;
    let messages = [
        hello(3),
        DeviceMessage::State(state),
        DeviceMessage::Estimate(estimate(0)),
        DeviceMessage::Estimate(estimate(1)),
        DeviceMessage::Estimate(unknown),
        DeviceMessage::Fault {
            t_us: 1_010_000,
            raised: 1 << 18,
            cleared: 0,
            status: 1 << 18,
        },
        DeviceMessage::Log {
            t_us: 1_010_000,
            level: LogLevel::Warn,
            text: heapless::String::try_from("sensor 3 slow").expect("short"),
        },
        DeviceMessage::Pong { nonce: 1 },
        DeviceMessage::Estimate(estimate(3)),
    ];
    for m in &messages {
        mcap.write(m, received).expect("write");
    }
    mcap.finish().expect("finish");

    let bytes = std::fs::read(&path).expect("read");
    let header = mcap::read::LinearReader::new(&bytes)
        .expect("reader")
        .find_map(|r| match r.expect("record") {
            mcap::records::Record::Header(h) => Some(h),
            _ => None,
        })
        .expect("a header");
    assert_eq!(header.profile, "ros2");
    let summary = mcap::Summary::read(&bytes)
        .expect("summary parses")
        .expect("file is finished");
    let types: BTreeMap<String, String> = summary
        .channels
        .values()
        .map(|c| {
            let schema = c.schema.as_ref().expect("schema");
            assert_eq!(c.message_encoding, "cdr");
            assert_eq!(schema.encoding, "ros2msg");
            assert_eq!(c.metadata["offered_qos_profiles"], "");
            (c.topic.clone(), schema.name.clone())
        })
        .collect();
    let ty = |t: &str| types[t].as_str();
    assert_eq!(ty("/otosense/wrench"), "geometry_msgs/msg/WrenchStamped");
    assert_eq!(ty("/otosense/deflection"), "geometry_msgs/msg/PoseStamped");
    assert_eq!(ty("/otosense/tip"), "geometry_msgs/msg/PointStamped");
    assert_eq!(ty("/otosense/tip_distance"), "std_msgs/msg/Float64");
    assert_eq!(ty("/otosense/alarm"), "std_msgs/msg/Bool");
    assert_eq!(
        ty("/otosense/diagnostics"),
        "diagnostic_msgs/msg/DiagnosticArray"
    );
    assert_eq!(ty("/otosense/log"), "rcl_interfaces/msg/Log");
    assert_eq!(ty("/otosense/volume/actuator6"), "std_msgs/msg/Float64");
    assert_eq!(
        ty("/otosense/pressure/actuator1"),
        "sensor_msgs/msg/FluidPressure"
    );
    assert_eq!(ty("/otosense/contact/actuator3"), "std_msgs/msg/Bool");
    assert_eq!(ty("/otosense/force/actuator2"), "std_msgs/msg/Float64");
    assert_eq!(types.len(), 8 + 4 * 6);
    assert_eq!(ty("/otosense/tip_bound"), "std_msgs/msg/Float64");

    let mut by_topic: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes).expect("stream") {
        let m = message.expect("message");
        assert_eq!(m.log_time, m.publish_time);
        by_topic
            .entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, m.data.into_owned()));
    }
    // Device time on the host's clock: the first frame's receive time,
    // then spaced as the device took them (5 ms).
    let wrenches = &by_topic["/otosense/wrench"];
    assert_eq!(wrenches.len(), 4);
    for (seq, (stamp, data)) in wrenches.iter().enumerate() {
        assert_eq!(*stamp, received + seq as u64 * 5_000_000);
        let w: WrenchStamped = cdr(data);
        let ns = u64::try_from(w.header.stamp.sec).unwrap() * 1_000_000_000
            + u64::from(w.header.stamp.nanosec);
        assert_eq!(ns, *stamp, "the header's stamp is the record's");
        assert_eq!(w.header.frame_id, "otosense_robot");
        let s = seq as f64;
        assert_eq!(
            (w.force.x, w.force.y, w.force.z),
            (1.5 * s / 1000.0, -2.0 * s / 1000.0, 0.0)
        );
        assert_eq!(
            (w.torque.x, w.torque.y, w.torque.z),
            (0.25 / 1000.0, -0.125 / 1000.0, 0.0)
        );
    }
    let float = |topic: &str, i: usize| cdr::<f64>(&by_topic[topic][i].1);
    assert_eq!(
        float("/otosense/volume/actuator1", 1),
        f64::from(410.5f32) / 1e9
    );
    assert_eq!(float("/otosense/force/actuator2", 1), 41.0 / 1000.0);
    assert!(float("/otosense/force/actuator3", 2).is_nan());
    assert!((float("/otosense/tip_distance", 1) - 0.02e-3).abs() < 1e-12);
    let tip: (Header, Vector3) = cdr(&by_topic["/otosense/tip"][1].1);
    assert_eq!(tip.1.z, 0.02, "at the device's lever, 20 mm");
    assert!((tip.1.x.hypot(tip.1.y) - 0.02e-3).abs() < 1e-12);
    let pressure: (Header, f64, f64) = cdr(&by_topic["/otosense/pressure/actuator6"][1].1);
    assert_eq!(pressure.0.frame_id, "otosense_actuator6");
    assert_eq!(pressure.1, f64::from(104.26f32) * 1000.0);
    let alarms: Vec<bool> = by_topic["/otosense/alarm"]
        .iter()
        .map(|(_, d)| cdr(d))
        .collect();
    assert_eq!(alarms, [false, false, false, false]);
    // Contact is unknown where the force is: no message.
    assert_eq!(by_topic["/otosense/contact/actuator3"].len(), 3);
    assert_eq!(by_topic["/otosense/contact/actuator1"].len(), 4);

    // Diagnostics: on the hello, the state, the first frame, and each change
    // of the status word, frame or fault event.
    let diagnostics: Vec<DiagnosticStatus> = by_topic["/otosense/diagnostics"]
        .iter()
        .map(|(_, d)| {
            let mut array: DiagnosticArray = cdr(d);
            assert_eq!(array.status.len(), 1);
            array.status.remove(0)
        })
        .collect();
    let said: Vec<(u8, &str)> = diagnostics
        .iter()
        .map(|d| (d.level, d.message.as_str()))
        .collect();
    assert_eq!(
        said,
        [
            (0, "ok"),
            (0, "ok"),
            (0, "ok"),
            (2, "sensor_fault"),
            (2, "sensor_timeout"),
            (0, "ok")
        ]
    );
    assert_eq!(diagnostics[0].name, "otosense: device");
    let values = |d: &DiagnosticStatus| -> BTreeMap<String, String> {
        d.values
            .iter()
            .map(|kv| (kv.key.clone(), kv.value.clone()))
            .collect()
    };
    let first = values(&diagnostics[0]);
    assert_eq!(first["firmware_version"], "0.1.0-test");
    assert_eq!(first["calibration_id"], "0000004d");
    assert!(
        !first.contains_key("lever_mm"),
        "no settings before the state"
    );
    let last = values(&diagnostics[5]);
    assert_eq!(last["calibration_source"], "uploaded");
    assert_eq!(last["reset_cause"], "power_on");
    assert_eq!(last["lever_mm"], "20");
    assert_eq!(last["contact_threshold_mn"], "noise floor");
    assert_eq!(last["status_source"], "frame 3");
    assert_eq!(values(&diagnostics[4])["status_source"], "fault event");
    assert_eq!(values(&diagnostics[4])["status_word"], "0x00040000");

    let log: (Time, u8, String, String) = cdr(&by_topic["/otosense/log"][0].1);
    assert_eq!((log.1, log.3.as_str()), (30, "sensor 3 slow"));
}

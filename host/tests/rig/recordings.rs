//! The monitor's recordings, written from decoded frames and read back.

use std::collections::BTreeMap;

use otosense::{
    estimates::{header_columns, push_row},
    record::{csv_log::CsvLog, mcap_log::McapLog},
};
use protocol::{DeviceMessage, LogLevel, heapless};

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
fn mcap_reads_back_with_a_schema_per_kind() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("run.mcap");
    let mut mcap = McapLog::create(&path).expect("create");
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

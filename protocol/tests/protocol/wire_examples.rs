//! The bytes quoted in `docs/wire-format.md`, asserted, so that the page stays true.

use protocol::heapless::Vec;
use protocol::{
    Deflection, DeviceMessage, EstimateFrame, HostMessage, LogLevel, PROTOCOL_VERSION, Wrench,
    decode,
};

use crate::common::{device_messages, frame, host_messages};

fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<std::vec::Vec<_>>()
        .join(" ")
}

fn postcard_bytes<T: serde::Serialize>(msg: &T) -> String {
    let mut buf = [0u8; 256];
    hex(postcard::to_slice(msg, &mut buf).unwrap())
}

/// A two-actuator frame: small enough to read byte by byte.
fn small_estimate() -> DeviceMessage {
    let two = |a: f32, b: f32| Vec::from_slice(&[a, b]).unwrap();
    DeviceMessage::Estimate(EstimateFrame {
        seq: 1,
        t_us: 5_000,
        volumes_ul: two(500.0, 250.0),
        pressures_kpa: two(101.25, 102.5),
        contact: 0b10,
        forces_mn: two(0.0, 40.0),
        wrench: Wrench {
            fx_mn: 0.0,
            fy_mn: 40.0,
            tx_nmm: 0.0,
            ty_nmm: 0.0,
        },
        deflection: Deflection {
            dx_mm: 0.0,
            dy_mm: 0.5,
            thx_rad: 0.0,
            thy_rad: 0.0,
        },
        tip_mm: 0.5,
        tip_bound_mm: 0.625,
        wrench_sd: Wrench {
            fx_mn: 2.0,
            fy_mn: 2.5,
            tx_nmm: 0.0,
            ty_nmm: 0.0,
        },
        deflection_sd: Deflection {
            dx_mm: 0.0,
            dy_mm: 0.0625,
            thx_rad: 0.0,
            thy_rad: 0.0,
        },
        alarm: false,
        status: 0,
        frames_dropped: 0,
    })
}

#[test]
fn ping_frame() {
    let ping = HostMessage::Ping { nonce: 1 };
    assert_eq!(postcard_bytes(&ping), "01 01");
    // CRC-32/ISO-HDLC of 01 01 is 0x2fc51328 (zlib.crc32 gives the same), little-endian.
    let mut bytes = frame(&ping);
    assert_eq!(hex(&bytes), "07 01 01 28 13 c5 2f 00");
    assert_eq!(decode::<HostMessage>(&mut bytes), Ok(ping));
}

#[test]
fn small_estimate_frame() {
    let msg = small_estimate();
    assert_eq!(
        postcard_bytes(&msg),
        "01 01 88 27 \
         02 00 00 fa 43 00 00 7a 43 \
         02 00 80 ca 42 00 00 cd 42 \
         02 \
         02 00 00 00 00 00 00 20 42 \
         00 00 00 00 00 00 20 42 00 00 00 00 00 00 00 00 \
         00 00 00 00 00 00 00 3f 00 00 00 00 00 00 00 00 \
         00 00 00 3f \
         00 00 20 3f \
         00 00 00 40 00 00 20 40 00 00 00 00 00 00 00 00 \
         00 00 00 00 00 00 80 3d 00 00 00 00 00 00 00 00 \
         00 00 00"
    );
    let mut bytes = frame(&msg);
    assert_eq!(
        hex(&bytes),
        "06 01 01 88 27 02 01 03 fa 43 01 04 7a 43 02 04 80 ca 42 01 05 cd 42 02 02 \
         01 01 01 01 01 03 20 42 01 01 01 01 01 03 20 42 01 01 01 01 01 01 01 01 01 \
         01 01 01 01 01 02 3f 01 01 01 01 01 01 01 01 01 01 02 3f 01 03 20 3f 01 01 \
         02 40 01 03 20 40 01 01 01 01 01 01 01 01 01 01 01 01 01 03 80 3d 01 01 01 \
         01 01 01 01 01 01 01 05 e3 ae 7b 7b 00"
    );
    assert_eq!(bytes.len(), 113);
    assert_eq!(decode::<DeviceMessage>(&mut bytes), Ok(msg));
}

#[test]
fn discriminants_are_as_documented() {
    let first_byte = |s: String| u8::from_str_radix(&s[..2], 16).unwrap();
    let device: std::vec::Vec<u8> = device_messages()
        .iter()
        .map(|m| first_byte(postcard_bytes(m)))
        .collect();
    // device_messages(): Hello, Estimate, Fault, CalibrationAck, SettingsAck, Pong,
    // SettingsRefused, PumpsRereferenced, 9 × State, 5 × Log, 6 × CalibrationRefused.
    assert_eq!(
        device,
        [
            0, 1, 2, 4, 6, 7, 8, 10, 9, 9, 9, 9, 9, 9, 9, 9, 9, 3, 3, 3, 3, 3, 5, 5, 5, 5, 5, 5
        ]
    );
    let host: std::vec::Vec<u8> = host_messages()
        .iter()
        .map(|m| first_byte(postcard_bytes(m)))
        .collect();
    assert_eq!(host, [0, 1, 2, 3, 4, 4, 5, 6, 7, 8]);

    let levels = [
        LogLevel::Error,
        LogLevel::Warn,
        LogLevel::Info,
        LogLevel::Debug,
        LogLevel::Trace,
    ];
    let levels: std::vec::Vec<String> = levels.iter().map(postcard_bytes).collect();
    assert_eq!(levels, ["00", "01", "02", "03", "04"]);
    let reasons: std::vec::Vec<u8> = crate::common::refuse_reasons()
        .into_iter()
        .map(|r| first_byte(postcard_bytes(&r)))
        .collect();
    assert_eq!(reasons, [0, 1, 2, 3, 4, 5]);
}

#[test]
fn hello_layout_is_frozen() {
    let hello = DeviceMessage::Hello(protocol::Hello {
        protocol_version: PROTOCOL_VERSION,
        firmware_version: "0.1.0".try_into().unwrap(),
        calibration_id: 300,
        n_actuators: 6,
    });
    assert_eq!(postcard_bytes(&hello), "00 04 05 30 2e 31 2e 30 ac 02 06");
    assert_eq!(postcard_bytes(&HostMessage::Hello), "00");
}

#[test]
fn state_layout() {
    let state = DeviceMessage::State(protocol::DeviceState {
        t_us: 1_000,
        settings: protocol::Settings::default(),
        calibration_id: 300,
        calibration_source: protocol::CalibrationSource::Uploaded,
        reset_cause: protocol::ResetCause::Watchdog,
    });
    // 1000 µs, settings (None, 12.5, 1.45, 0.05, 1.6448536, filter on), id 300, Uploaded = 2,
    // Watchdog = 2.
    assert_eq!(
        postcard_bytes(&state),
        "09 e8 07 00 00 00 48 41 9a 99 b9 3f cd cc 4c 3d 90 8a d2 3f 01 ac 02 02 02"
    );
}

#[test]
fn settings_layout() {
    let s = protocol::Settings {
        contact_threshold_mn: None,
        lever_mm: 12.5,
        admissible_radius_mm: 1.5,
        clear_margin_mm: 0.25,
        alarm_z: 2.5,
        filter: true,
    };
    assert_eq!(
        postcard_bytes(&HostMessage::SetSettings(s)),
        "04 00 00 00 48 41 00 00 c0 3f 00 00 80 3e 00 00 20 40 01"
    );
}

#[test]
fn status_names_read_back_as_their_word() {
    use protocol::status::{parse_status_names, status_names};
    for word in [0, 1, 0b1011, 1 << 16 | 1 << 20, 1 << 22 | 1 << 30, u32::MAX] {
        let names: std::vec::Vec<String> = status_names(word).map(|n| n.to_string()).collect();
        let text = if names.is_empty() {
            "ok".to_string()
        } else {
            names.join(";")
        };
        assert_eq!(parse_status_names(&text), Some(word), "{text}");
    }
    assert_eq!(parse_status_names(""), Some(0));
    assert_eq!(parse_status_names("pump_stale;nonsense"), None);
    assert_eq!(parse_status_names("bit32"), None);
}

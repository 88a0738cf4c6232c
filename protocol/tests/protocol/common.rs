//! Sample messages: every variant, a realistic estimate, and the largest message of each kind.

use protocol::heapless::{String, Vec};
use protocol::{
    CHUNK_MAX, CalibrationSource, Deflection, DeviceMessage, DeviceState, EstimateFrame,
    FIRMWARE_VERSION_MAX, Hello, HostMessage, LOG_TEXT_MAX, LogLevel, MAX_ACTUATORS,
    REFUSE_DETAIL_MAX, RefuseReason, ResetCause, Settings, Wrench, encode_vec,
};

pub type Frame = Vec<u8, { protocol::MAX_FRAME_LEN }>;

pub fn frame<M: protocol::Message>(msg: &M) -> Frame {
    encode_vec(msg).expect("every message fits MAX_FRAME_LEN")
}

pub fn text<const N: usize>(s: &str) -> String<N> {
    String::try_from(s).expect("short enough")
}

fn per_actuator(values: &[f32]) -> protocol::PerActuator {
    Vec::from_slice(values).expect("at most MAX_ACTUATORS")
}

/// A six-actuator frame like the device sends an hour into a run.
pub fn estimate_6() -> EstimateFrame {
    EstimateFrame {
        seq: 720_000,
        t_us: 3_600_000_000,
        volumes_ul: per_actuator(&[570.0, 580.5, 575.25, 600.0, 610.0, 590.0]),
        pressures_kpa: per_actuator(&[101.3, 104.2, 102.8, 120.5, 101.4, 101.2]),
        contact: 0b0000_1010,
        forces_mn: per_actuator(&[0.0, 35.5, 0.0, 220.25, 0.0, 0.0]),
        wrench: Wrench {
            fx_mn: -12.5,
            fy_mn: -190.0,
            tx_nmm: 0.8,
            ty_nmm: -0.1,
        },
        deflection: Deflection {
            dx_mm: 0.05,
            dy_mm: -0.4,
            thx_rad: 0.01,
            thy_rad: -0.002,
        },
        tip_mm: 0.52,
        tip_bound_mm: 0.61,
        wrench_sd: Wrench {
            fx_mn: 6.5,
            fy_mn: 5.75,
            tx_nmm: 0.0625,
            ty_nmm: 0.03,
        },
        deflection_sd: Deflection {
            dx_mm: 0.004,
            dy_mm: 0.005,
            thx_rad: 0.0002,
            thy_rad: 0.0003,
        },
        alarm: false,
        status: 0,
        frames_dropped: 3,
    }
}

pub fn settings() -> Settings {
    Settings {
        contact_threshold_mn: Some(12.5),
        lever_mm: 12.5,
        admissible_radius_mm: 1.45,
        clear_margin_mm: 0.1,
        alarm_z: 3.0,
        filter: true,
    }
}

pub fn refuse_reasons() -> [RefuseReason; 6] {
    [
        RefuseReason::BadLength,
        RefuseReason::BadCrc,
        RefuseReason::OutOfOrder,
        RefuseReason::DecodeFailed,
        RefuseReason::InvalidCalibration(text("stiffness of actuator 3 is not positive")),
        RefuseReason::Busy,
    ]
}

/// Every device variant, and every variant of the enums inside.
pub fn device_messages() -> std::vec::Vec<DeviceMessage> {
    let mut all = vec![
        DeviceMessage::Hello(Hello {
            protocol_version: protocol::PROTOCOL_VERSION,
            firmware_version: text("0.1.0"),
            calibration_id: 0xC0FF_EE01,
            n_actuators: 6,
        }),
        DeviceMessage::Estimate(estimate_6()),
        DeviceMessage::Fault {
            t_us: 42,
            raised: 1 << 16,
            cleared: 1 << 17,
            status: 1 << 16 | 1 << 20,
        },
        DeviceMessage::CalibrationAck { id: 7 },
        DeviceMessage::SettingsAck,
        DeviceMessage::Pong { nonce: u32::MAX },
        DeviceMessage::SettingsRefused {
            detail: text("lever must be a finite number ≥ 0 mm"),
        },
        DeviceMessage::PumpsRereferenced,
    ];
    let sources = [
        CalibrationSource::None,
        CalibrationSource::CompiledIn,
        CalibrationSource::Uploaded,
    ];
    let causes = [
        ResetCause::PowerOn,
        ResetCause::Pin,
        ResetCause::Watchdog,
        ResetCause::OtherWatchdog,
        ResetCause::LockupOrSoftware,
        ResetCause::Security,
        ResetCause::Jtag,
        ResetCause::TempSense,
        ResetCause::Unknown,
    ];
    for (i, reset_cause) in causes.into_iter().enumerate() {
        all.push(DeviceMessage::State(DeviceState {
            t_us: 5_000,
            settings: settings(),
            calibration_id: 77,
            calibration_source: sources[i % sources.len()],
            reset_cause,
        }));
    }
    for level in [
        LogLevel::Error,
        LogLevel::Warn,
        LogLevel::Info,
        LogLevel::Debug,
        LogLevel::Trace,
    ] {
        all.push(DeviceMessage::Log {
            t_us: 1_000,
            level,
            text: text("sensor 4: no acknowledge on mux channel 3"),
        });
    }
    for reason in refuse_reasons() {
        all.push(DeviceMessage::CalibrationRefused { reason });
    }
    all
}

/// Every host variant.
pub fn host_messages() -> std::vec::Vec<HostMessage> {
    let mut no_threshold = settings();
    no_threshold.contact_threshold_mn = None;
    vec![
        HostMessage::Hello,
        HostMessage::Ping { nonce: 1 },
        HostMessage::StartStream,
        HostMessage::StopStream,
        HostMessage::SetSettings(settings()),
        HostMessage::SetSettings(no_threshold),
        HostMessage::CalibrationBegin {
            total_len: 300,
            crc32: 0xDEAD_BEEF,
        },
        HostMessage::CalibrationChunk {
            offset: 128,
            data: Vec::from_slice(&[0, 1, 2, 0xFF]).expect("short"),
        },
        HostMessage::CalibrationCommit,
        HostMessage::RereferencePumps,
    ]
}

/// A float whose four bytes are all non-zero, so that nothing shortens the COBS form.
const BUSY: f32 = -1.1;

fn full_string<const N: usize>() -> String<N> {
    let mut s = String::new();
    while s.push('x').is_ok() {}
    s
}

/// Each device variant at its longest: full vectors and strings, largest varints.
pub fn largest_device_messages() -> std::vec::Vec<DeviceMessage> {
    let full = || {
        let mut v = protocol::PerActuator::new();
        while v.push(BUSY).is_ok() {}
        v
    };
    assert_eq!(full().len(), MAX_ACTUATORS);
    vec![
        DeviceMessage::Hello(Hello {
            protocol_version: u16::MAX,
            firmware_version: full_string::<FIRMWARE_VERSION_MAX>(),
            calibration_id: u32::MAX,
            n_actuators: u8::MAX,
        }),
        DeviceMessage::Estimate(EstimateFrame {
            seq: u32::MAX,
            t_us: u64::MAX,
            volumes_ul: full(),
            pressures_kpa: full(),
            contact: u8::MAX,
            forces_mn: full(),
            wrench: Wrench {
                fx_mn: BUSY,
                fy_mn: BUSY,
                tx_nmm: BUSY,
                ty_nmm: BUSY,
            },
            deflection: Deflection {
                dx_mm: BUSY,
                dy_mm: BUSY,
                thx_rad: BUSY,
                thy_rad: BUSY,
            },
            tip_mm: BUSY,
            tip_bound_mm: BUSY,
            wrench_sd: Wrench {
                fx_mn: BUSY,
                fy_mn: BUSY,
                tx_nmm: BUSY,
                ty_nmm: BUSY,
            },
            deflection_sd: Deflection {
                dx_mm: BUSY,
                dy_mm: BUSY,
                thx_rad: BUSY,
                thy_rad: BUSY,
            },
            alarm: true,
            status: u32::MAX,
            frames_dropped: u32::MAX,
        }),
        DeviceMessage::Fault {
            t_us: u64::MAX,
            raised: u32::MAX,
            cleared: u32::MAX,
            status: u32::MAX,
        },
        DeviceMessage::Log {
            t_us: u64::MAX,
            level: LogLevel::Trace,
            text: full_string::<LOG_TEXT_MAX>(),
        },
        DeviceMessage::CalibrationAck { id: u32::MAX },
        DeviceMessage::CalibrationRefused {
            reason: RefuseReason::InvalidCalibration(full_string::<REFUSE_DETAIL_MAX>()),
        },
        DeviceMessage::SettingsAck,
        DeviceMessage::Pong { nonce: u32::MAX },
        DeviceMessage::SettingsRefused {
            detail: full_string::<REFUSE_DETAIL_MAX>(),
        },
        DeviceMessage::State(DeviceState {
            t_us: u64::MAX,
            settings: Settings {
                contact_threshold_mn: Some(BUSY),
                lever_mm: BUSY,
                admissible_radius_mm: BUSY,
                clear_margin_mm: BUSY,
                alarm_z: BUSY,
                filter: true,
            },
            calibration_id: u32::MAX,
            calibration_source: CalibrationSource::Uploaded,
            reset_cause: ResetCause::Unknown,
        }),
        DeviceMessage::PumpsRereferenced,
    ]
}

/// Each host variant at its longest.
pub fn largest_host_messages() -> std::vec::Vec<HostMessage> {
    let mut data = Vec::<u8, CHUNK_MAX>::new();
    while data.push(0xFF).is_ok() {}
    vec![
        HostMessage::Hello,
        HostMessage::Ping { nonce: u32::MAX },
        HostMessage::StartStream,
        HostMessage::StopStream,
        HostMessage::SetSettings(Settings {
            contact_threshold_mn: Some(BUSY),
            lever_mm: BUSY,
            admissible_radius_mm: BUSY,
            clear_margin_mm: BUSY,
            alarm_z: BUSY,
            filter: true,
        }),
        HostMessage::CalibrationBegin {
            total_len: u32::MAX,
            crc32: u32::MAX,
        },
        HostMessage::CalibrationChunk {
            offset: u32::MAX,
            data,
        },
        HostMessage::CalibrationCommit,
        HostMessage::RereferencePumps,
    ]
}

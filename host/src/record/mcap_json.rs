//! `monitor --mcap --mcap-encoding json`: one channel per message kind,
//! JSON encoded, each with a JSON Schema; log time is when the host
//! received a message, publish time the device's clock (µs since boot, as
//! ns). Device log lines use Foxglove's own `foxglove.Log` schema so that
//! its Log panel shows them.

use std::collections::BTreeMap;

use protocol::status::status_names;
use protocol::{DeviceMessage, EstimateFrame, LogLevel};
use serde::Serialize;
use serde_json::{Value, json};

use super::mcap_log::{EncodeResult, Writer};

/// Topic of each message kind.
pub const ESTIMATE_TOPIC: &str = "/otosense/estimate";
/// Device fault changes.
pub const FAULT_TOPIC: &str = "/otosense/fault";
/// Device log lines.
pub const LOG_TOPIC: &str = "/otosense/log";
/// The device's `Hello`s.
pub const HELLO_TOPIC: &str = "/otosense/hello";

const NUMBER_OR_NULL: &str = "number or null: null where the device could not compute it";

/// Index of each kind in `channels`.
const ESTIMATE: usize = 0;
const FAULT: usize = 1;
const LOG: usize = 2;
const HELLO: usize = 3;

/// The JSON side of an MCAP file: its four channels.
#[derive(Debug)]
pub struct JsonChannels {
    channels: [u16; 4],
    sequence: [u32; 4],
}

impl JsonChannels {
    /// Adds the channels to `writer`.
    pub fn create(writer: &mut Writer) -> Result<Self, mcap::McapError> {
        let mut channels = [0; 4];
        for (slot, (topic, name, schema)) in channels.iter_mut().zip(schemas()) {
            let data = serde_json::to_vec(&schema).unwrap_or_default();
            let schema_id = writer.add_schema(name, "jsonschema", &data)?;
            *slot = writer.add_channel(schema_id, topic, "json", &BTreeMap::new())?;
        }
        Ok(Self {
            channels,
            sequence: [0; 4],
        })
    }

    /// Records `message`, received at `received_ns` (ns since the Unix epoch).
    /// Replies to requests this tool never makes are not recorded.
    pub fn write(
        &mut self,
        writer: &mut Writer,
        message: &DeviceMessage,
        received_ns: u64,
    ) -> EncodeResult {
        let (kind, device_us, body) = match message {
            DeviceMessage::Estimate(frame) => (ESTIMATE, Some(frame.t_us), estimate_json(frame)),
            DeviceMessage::Fault {
                t_us,
                raised,
                cleared,
                status,
            } => {
                let names = |word: u32| -> Vec<String> {
                    status_names(word).map(|n| n.to_string()).collect()
                };
                let body = json!({
                    "t_s": *t_us as f64 / 1e6,
                    "raised": names(*raised),
                    "cleared": names(*cleared),
                    "active": names(*status),
                    "status": status,
                });
                (FAULT, Some(*t_us), body)
            }
            DeviceMessage::Log { t_us, level, text } => {
                let body = json!({
                    "timestamp": {
                        "sec": received_ns / 1_000_000_000,
                        "nsec": received_ns % 1_000_000_000,
                    },
                    "level": foxglove_level(*level),
                    "message": text.as_str(),
                    "name": "device",
                    "file": "",
                    "line": 0,
                    "t_s": *t_us as f64 / 1e6,
                });
                (LOG, Some(*t_us), body)
            }
            DeviceMessage::Hello(hello) => (HELLO, None, json!(hello)),
            DeviceMessage::CalibrationAck { .. }
            | DeviceMessage::CalibrationRefused { .. }
            | DeviceMessage::SettingsAck
            | DeviceMessage::SettingsRefused { .. }
            | DeviceMessage::Pong { .. }
            | DeviceMessage::PumpsRereferenced
            | DeviceMessage::State(_) => return Ok(()),
        };
        let data = serde_json::to_vec(&body)?;
        let header = mcap::records::MessageHeader {
            channel_id: self.channels[kind],
            sequence: self.sequence[kind],
            log_time: received_ns,
            publish_time: device_us.map_or(received_ns, |us| us.saturating_mul(1000)),
        };
        self.sequence[kind] = self.sequence[kind].wrapping_add(1);
        writer.write_to_known_channel(&header, &data)?;
        Ok(())
    }
}

/// Foxglove's log levels: 1 debug, 2 info, 3 warning, 4 error.
fn foxglove_level(level: LogLevel) -> u8 {
    match level {
        LogLevel::Trace | LogLevel::Debug => 1,
        LogLevel::Info => 2,
        LogLevel::Warn => 3,
        LogLevel::Error => 4,
    }
}

/// An estimate frame as JSON; angles in degrees as in the files.
#[derive(Serialize)]
struct EstimateJson<'a> {
    seq: u32,
    t_s: f64,
    volumes_ul: &'a [f32],
    pressures_kpa: &'a [f32],
    contact: Vec<bool>,
    forces_mn: &'a [f32],
    wrench: BTreeMap<&'static str, f32>,
    deflection: BTreeMap<&'static str, f32>,
    tip_mm: f32,
    tip_bound_mm: f32,
    wrench_sd: BTreeMap<&'static str, f32>,
    deflection_sd: BTreeMap<&'static str, f32>,
    alarm: bool,
    status: u32,
    status_names: Vec<String>,
    frames_dropped: u32,
}

fn estimate_json(f: &EstimateFrame) -> Value {
    let (w, d) = (&f.wrench, &f.deflection);
    let body = EstimateJson {
        seq: f.seq,
        t_s: f.t_us as f64 / 1e6,
        volumes_ul: &f.volumes_ul,
        pressures_kpa: &f.pressures_kpa,
        contact: (0..f.forces_mn.len())
            .map(|i| f.contact & (1 << i) != 0)
            .collect(),
        forces_mn: &f.forces_mn,
        wrench: BTreeMap::from([
            ("fx_mn", w.fx_mn),
            ("fy_mn", w.fy_mn),
            ("tx_nmm", w.tx_nmm),
            ("ty_nmm", w.ty_nmm),
        ]),
        deflection: BTreeMap::from([
            ("dx_mm", d.dx_mm),
            ("dy_mm", d.dy_mm),
            ("thx_deg", d.thx_rad.to_degrees()),
            ("thy_deg", d.thy_rad.to_degrees()),
        ]),
        tip_mm: f.tip_mm,
        tip_bound_mm: f.tip_bound_mm,
        wrench_sd: BTreeMap::from([
            ("fx_sd_mn", f.wrench_sd.fx_mn),
            ("fy_sd_mn", f.wrench_sd.fy_mn),
            ("tx_sd_nmm", f.wrench_sd.tx_nmm),
            ("ty_sd_nmm", f.wrench_sd.ty_nmm),
        ]),
        deflection_sd: BTreeMap::from([
            ("dx_sd_mm", f.deflection_sd.dx_mm),
            ("dy_sd_mm", f.deflection_sd.dy_mm),
            ("thx_sd_deg", f.deflection_sd.thx_rad.to_degrees()),
            ("thy_sd_deg", f.deflection_sd.thy_rad.to_degrees()),
        ]),
        alarm: f.alarm,
        status: f.status,
        status_names: status_names(f.status).map(|n| n.to_string()).collect(),
        frames_dropped: f.frames_dropped,
    };
    serde_json::to_value(body).unwrap_or(Value::Null)
}

/// `(topic, schema name, JSON Schema)` per kind, in index order.
fn schemas() -> [(&'static str, &'static str, Value); 4] {
    let number = json!({"type": ["number", "null"], "description": NUMBER_OR_NULL});
    let per_actuator = |what: &str| json!({"type": "array", "items": number, "description": what});
    let object = |fields: &[&str], what: &str| {
        let properties: serde_json::Map<String, Value> = fields
            .iter()
            .map(|f| (f.to_string(), number.clone()))
            .collect();
        json!({"type": "object", "properties": properties, "description": what})
    };
    let names =
        |what: &str| json!({"type": "array", "items": {"type": "string"}, "description": what});
    let estimate = json!({
        "title": "otosense.Estimate",
        "description": "One estimator cycle of the device (the quantities of docs/interfaces.md, Estimates)",
        "type": "object",
        "properties": {
            "seq": {"type": "integer", "description": "cycle counter since boot; a gap is a lost frame"},
            "t_s": {"type": "number", "description": "device time, s since boot"},
            "volumes_ul": per_actuator("fluid volume per actuator, µL"),
            "pressures_kpa": per_actuator("absolute pressure per actuator, kPa"),
            "contact": {"type": "array", "items": {"type": "boolean"}, "description": "contact per actuator"},
            "forces_mn": per_actuator("force per actuator, mN"),
            "wrench": object(&["fx_mn", "fy_mn", "tx_nmm", "ty_nmm"], "force mN, torque N·mm"),
            "deflection": object(&["dx_mm", "dy_mm", "thx_deg", "thy_deg"], "translation mm, rotation degrees"),
            "tip_mm": number,
            "tip_bound_mm": {"type": ["number", "null"], "description": "the true tip is below this with 95 % probability (one-sided), mm"},
            "wrench_sd": object(&["fx_sd_mn", "fy_sd_mn", "tx_sd_nmm", "ty_sd_nmm"], "standard deviations: force mN, torque N·mm"),
            "deflection_sd": object(&["dx_sd_mm", "dy_sd_mm", "thx_sd_deg", "thy_sd_deg"], "standard deviations: translation mm, rotation degrees"),
            "alarm": {"type": "boolean", "description": "the device's alarm: the tip's bound at the settings' alarm_z beyond the admissible radius, or the estimate not trusted"},
            "status": {"type": "integer", "description": "bits 0-15 estimator flags, 16-31 device faults"},
            "status_names": names("names of the status bits set"),
            "frames_dropped": {"type": "integer", "description": "frames the device could not send since boot"},
        },
    });
    let fault = json!({
        "title": "otosense.Fault",
        "description": "The device's set of active faults changed",
        "type": "object",
        "properties": {
            "t_s": {"type": "number", "description": "device time, s since boot"},
            "raised": names("faults raised"),
            "cleared": names("faults cleared"),
            "active": names("all active faults"),
            "status": {"type": "integer", "description": "the whole status word"},
        },
    });
    let time = json!({
        "type": "object",
        "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
    });
    let log = json!({
        "title": "foxglove.Log",
        "description": "A line of the device's log",
        "type": "object",
        "properties": {
            "timestamp": time,
            "level": {"type": "integer", "description": "1 debug, 2 info, 3 warning, 4 error"},
            "message": {"type": "string"},
            "name": {"type": "string"},
            "file": {"type": "string"},
            "line": {"type": "integer"},
            "t_s": {"type": "number", "description": "device time, s since boot"},
        },
    });
    let hello = json!({
        "title": "otosense.Hello",
        "description": "Who the device is",
        "type": "object",
        "properties": {
            "protocol_version": {"type": "integer"},
            "firmware_version": {"type": "string"},
            "calibration_id": {"type": "integer", "description": "calibration in use (0: none)"},
            "n_actuators": {"type": "integer"},
        },
    });
    [
        (ESTIMATE_TOPIC, "otosense.Estimate", estimate),
        (FAULT_TOPIC, "otosense.Fault", fault),
        (LOG_TOPIC, "foxglove.Log", log),
        (HELLO_TOPIC, "otosense.Hello", hello),
    ]
}

//! `monitor --mcap` as a ROS 2 bag: the device's messages as standard ROS 2
//! messages (docs/ros2.md has the topic table, the frames and why each type).
//! Every quantity is in SI units (REP 103), every message stamped with the
//! device's time on the host's clock ([`DeviceClock`]), in its header where
//! the type has one and as the record's log and publish time always, so that
//! `ros2 bag play` and plotting tools space the samples as the device took
//! them. Channels are added on first use: the actuator count comes with
//! the device.

use std::collections::{BTreeMap, btree_map::Entry};

use estimator_core::Settings;
use protocol::{DeviceMessage, DeviceState, EstimateFrame, Hello, LogLevel};

use super::{
    device_clock::DeviceClock,
    mcap_log::{EncodeResult, Writer},
    ros2_msgs::{
        Bool, DiagnosticArray, DiagnosticStatus, Float64, FluidPressure, Header, KeyValue, Log,
        Point, PointStamped, Pose, PoseStamped, Quaternion, RosMessage, Time, Vector3, Wrench,
        WrenchStamped, cdr,
    },
};
use crate::{estimates::push_status, screen::display::printable};

/// The robot frame {sr} of docs/interfaces.md, "Frames and signs".
const ROBOT_FRAME: &str = "otosense_robot";
/// Diagnostics are republished at least this often (device time).
const DIAGNOSTICS_EVERY_US: u64 = 1_000_000;
/// The name of the one diagnostic status (the aggregator's `node: part`).
const DIAGNOSTIC_NAME: &str = "otosense: device";

/// Where a message goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Topic {
    Wrench,
    Deflection,
    Tip,
    TipDistance,
    TipBound,
    Alarm,
    Diagnostics,
    Log,
    /// Per actuator, numbered from 1.
    Volume(usize),
    Pressure(usize),
    Contact(usize),
    Force(usize),
}

impl Topic {
    fn name(self) -> String {
        match self {
            Self::Wrench => "/otosense/wrench".into(),
            Self::Deflection => "/otosense/deflection".into(),
            Self::Tip => "/otosense/tip".into(),
            Self::TipDistance => "/otosense/tip_distance".into(),
            Self::TipBound => "/otosense/tip_bound".into(),
            Self::Alarm => "/otosense/alarm".into(),
            Self::Diagnostics => "/otosense/diagnostics".into(),
            Self::Log => "/otosense/log".into(),
            Self::Volume(i) => format!("/otosense/volume/actuator{i}"),
            Self::Pressure(i) => format!("/otosense/pressure/actuator{i}"),
            Self::Contact(i) => format!("/otosense/contact/actuator{i}"),
            Self::Force(i) => format!("/otosense/force/actuator{i}"),
        }
    }
}

/// What the diagnostics say, kept from message to message.
#[derive(Debug, Default)]
struct Device {
    hello: Option<Hello>,
    state: Option<DeviceState>,
    /// The status word in force, and the frame it came from (`None`: a
    /// fault event).
    status: Option<(u32, Option<u32>)>,
    frames_dropped: Option<u32>,
    /// The status word last published.
    published: Option<u32>,
    /// Device time of the last diagnostics published at a device time.
    published_us: Option<u64>,
}

/// The ROS 2 side of an MCAP file.
#[derive(Debug, Default)]
pub struct Ros2Topics {
    clock: DeviceClock,
    /// Channel id and next sequence number per topic.
    channels: BTreeMap<Topic, (u16, u32)>,
    /// Schema id per type.
    schemas: BTreeMap<&'static str, u16>,
    device: Device,
}

impl Ros2Topics {
    /// Nothing recorded yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Records `message`, received at `received_ns` (ns since the Unix epoch).
    pub fn write(
        &mut self,
        writer: &mut Writer,
        message: &DeviceMessage,
        received_ns: u64,
    ) -> EncodeResult {
        match message {
            DeviceMessage::Estimate(frame) => {
                let stamp = self.clock.frame(frame.t_us, received_ns);
                self.estimate(writer, frame, stamp)
            }
            DeviceMessage::Fault { t_us, status, .. } => {
                let stamp = self.clock.other(Some(*t_us), received_ns);
                self.device.status = Some((*status, None));
                self.diagnostics(writer, Some(*t_us), stamp, false)
            }
            DeviceMessage::Log { t_us, level, text } => {
                let stamp = self.clock.other(Some(*t_us), received_ns);
                let log = Log {
                    stamp: Time::from_ns(stamp),
                    level: log_level(*level),
                    name: "otosense.device".into(),
                    msg: printable(text),
                    file: String::new(),
                    function: String::new(),
                    line: 0,
                };
                self.put(writer, Topic::Log, &log, stamp)
            }
            DeviceMessage::Hello(hello) => {
                let stamp = self.clock.other(None, received_ns);
                self.device.hello = Some(hello.clone());
                self.diagnostics(writer, None, stamp, true)
            }
            DeviceMessage::State(state) => {
                let stamp = self.clock.other(Some(state.t_us), received_ns);
                self.device.state = Some(*state);
                self.diagnostics(writer, Some(state.t_us), stamp, true)
            }
            DeviceMessage::CalibrationAck { .. }
            | DeviceMessage::CalibrationRefused { .. }
            | DeviceMessage::SettingsAck
            | DeviceMessage::SettingsRefused { .. }
            | DeviceMessage::Pong { .. }
            | DeviceMessage::PumpsRereferenced => Ok(()),
        }
    }

    fn estimate(&mut self, writer: &mut Writer, f: &EstimateFrame, stamp: u64) -> EncodeResult {
        self.device.status = Some((f.status, Some(f.seq)));
        self.device.frames_dropped = Some(f.frames_dropped);
        // Before the frame's own messages: a reader going through the file
        // finds the frame's status in force when it reaches them.
        self.diagnostics(writer, Some(f.t_us), stamp, false)?;

        let header = |frame_id: &str| Header {
            stamp: Time::from_ns(stamp),
            frame_id: frame_id.to_string(),
        };
        let (w, d) = (&f.wrench, &f.deflection);
        let wrench = WrenchStamped {
            header: header(ROBOT_FRAME),
            wrench: Wrench {
                force: vector(milli(w.fx_mn), milli(w.fy_mn), 0.0),
                torque: vector(milli(w.tx_nmm), milli(w.ty_nmm), 0.0),
            },
        };
        self.put(writer, Topic::Wrench, &wrench, stamp)?;
        let deflection = PoseStamped {
            header: header(ROBOT_FRAME),
            pose: Pose {
                position: vector(milli(d.dx_mm), milli(d.dy_mm), 0.0),
                orientation: rotation(f64::from(d.thx_rad), f64::from(d.thy_rad)),
            },
        };
        self.put(writer, Topic::Deflection, &deflection, stamp)?;
        let lever_mm = self.settings().lever_mm;
        let tip = PointStamped {
            header: header(ROBOT_FRAME),
            point: tip_point(f, lever_mm),
        };
        self.put(writer, Topic::Tip, &tip, stamp)?;
        let distance = Float64 {
            data: milli(f.tip_mm),
        };
        self.put(writer, Topic::TipDistance, &distance, stamp)?;
        let bound = Float64 {
            data: milli(f.tip_bound_mm),
        };
        self.put(writer, Topic::TipBound, &bound, stamp)?;
        self.put(writer, Topic::Alarm, &Bool { data: f.alarm }, stamp)?;

        for (i, &v) in f.volumes_ul.iter().enumerate() {
            let volume = Float64 {
                data: f64::from(v) / 1e9,
            };
            self.put(writer, Topic::Volume(i + 1), &volume, stamp)?;
        }
        for (i, &p) in f.pressures_kpa.iter().enumerate() {
            let pressure = FluidPressure {
                header: header(&format!("otosense_actuator{}", i + 1)),
                fluid_pressure: f64::from(p) * 1000.0,
                variance: 0.0,
            };
            self.put(writer, Topic::Pressure(i + 1), &pressure, stamp)?;
        }
        for (i, &force) in f.forces_mn.iter().enumerate() {
            // Contact is unknown where the force is: no message then, as
            // the log leaves its cell empty.
            if force.is_finite() {
                let contact = Bool {
                    data: f.contact & (1 << i) != 0,
                };
                self.put(writer, Topic::Contact(i + 1), &contact, stamp)?;
            }
            let force = Float64 { data: milli(force) };
            self.put(writer, Topic::Force(i + 1), &force, stamp)?;
        }
        Ok(())
    }

    /// The settings the device said it runs with (the defaults until it says).
    fn settings(&self) -> Settings<f32> {
        self.device
            .state
            .as_ref()
            .map_or_else(Settings::default, |s| s.settings)
    }

    /// Publishes the diagnostics if they changed (`changed`, or another
    /// status word), or if a second of device time has passed since.
    fn diagnostics(
        &mut self,
        writer: &mut Writer,
        device_us: Option<u64>,
        stamp: u64,
        changed: bool,
    ) -> EncodeResult {
        let dev = &mut self.device;
        let word = dev.status.map(|(word, _)| word);
        let due = match (device_us, dev.published_us) {
            (Some(t), Some(last)) => t < last || t - last >= DIAGNOSTICS_EVERY_US,
            (Some(_), None) => true,
            (None, _) => false,
        };
        if !(changed || due || word != dev.published) {
            return Ok(());
        }
        dev.published = word;
        if device_us.is_some() {
            dev.published_us = device_us;
        }
        let array = DiagnosticArray {
            header: Header {
                stamp: Time::from_ns(stamp),
                frame_id: String::new(),
            },
            status: vec![self.device.status_message()],
        };
        self.put(writer, Topic::Diagnostics, &array, stamp)
    }

    /// Writes `message` on `topic`, adding its schema and channel on first use.
    fn put<M: RosMessage>(
        &mut self,
        writer: &mut Writer,
        topic: Topic,
        message: &M,
        stamp: u64,
    ) -> EncodeResult {
        let data = cdr(message)?;
        let (channel_id, sequence) = match self.channels.entry(topic) {
            Entry::Occupied(e) => e.into_mut(),
            Entry::Vacant(e) => {
                let schema_id = match self.schemas.entry(M::TYPE.name) {
                    Entry::Occupied(s) => *s.get(),
                    Entry::Vacant(s) => *s.insert(writer.add_schema(
                        M::TYPE.name,
                        "ros2msg",
                        M::TYPE.schema_text().as_bytes(),
                    )?),
                };
                // The ROS 2 profile's one required field; empty is
                // "recorded without an offer": `ros2 bag play` then
                // publishes with its default QoS (reliable, volatile).
                let metadata = BTreeMap::from([("offered_qos_profiles".into(), String::new())]);
                let id = writer.add_channel(schema_id, &topic.name(), "cdr", &metadata)?;
                e.insert((id, 0))
            }
        };
        let header = mcap::records::MessageHeader {
            channel_id: *channel_id,
            sequence: *sequence,
            log_time: stamp,
            publish_time: stamp,
        };
        *sequence = sequence.wrapping_add(1);
        writer.write_to_known_channel(&header, &data)?;
        Ok(())
    }
}

impl Device {
    /// The one status: ERROR with the status names while any bit is set.
    fn status_message(&self) -> DiagnosticStatus {
        let (word, source) = self.status.unwrap_or((0, None));
        let mut text = Vec::new();
        push_status(&mut text, word);
        let mut values = Vec::new();
        let mut add = |key: &str, value: String| {
            values.push(KeyValue {
                key: key.to_string(),
                value,
            });
        };
        if self.status.is_some() {
            add("status_word", format!("0x{word:08x}"));
            add(
                "status_source",
                source.map_or("fault event".to_string(), |seq| format!("frame {seq}")),
            );
        }
        if let Some(h) = &self.hello {
            add("protocol_version", h.protocol_version.to_string());
            add("firmware_version", printable(&h.firmware_version));
            add("n_actuators", h.n_actuators.to_string());
        }
        let calibration = self.state.map(|s| s.calibration_id);
        if let Some(id) = calibration.or(self.hello.as_ref().map(|h| h.calibration_id)) {
            add("calibration_id", format!("{id:08x}"));
        }
        if let Some(s) = &self.state {
            add(
                "calibration_source",
                snake(&format!("{:?}", s.calibration_source)),
            );
            add("reset_cause", snake(&format!("{:?}", s.reset_cause)));
            let settings = &s.settings;
            add(
                "contact_threshold_mn",
                settings
                    .contact_threshold_mn
                    .map_or("noise floor".to_string(), |t| t.to_string()),
            );
            add("lever_mm", settings.lever_mm.to_string());
            add(
                "admissible_radius_mm",
                settings.admissible_radius_mm.to_string(),
            );
            add("clear_margin_mm", settings.clear_margin_mm.to_string());
        }
        if let Some(n) = self.frames_dropped {
            add("frames_dropped", n.to_string());
        }
        DiagnosticStatus {
            level: if word == 0 {
                DiagnosticStatus::OK
            } else {
                DiagnosticStatus::ERROR
            },
            name: DIAGNOSTIC_NAME.to_string(),
            message: String::from_utf8_lossy(&text).into_owned(),
            hardware_id: "otosense".to_string(),
            values,
        }
    }
}

/// A milli-unit value in its unit (mN → N, N·mm → N·m, mm → m).
fn milli(x: f32) -> f64 {
    f64::from(x) / 1000.0
}

fn vector(x: f64, y: f64, z: f64) -> Vector3 {
    Vector3 { x, y, z }
}

/// The rotation whose rotation vector is `(thx, thy, 0)` rad.
fn rotation(thx: f64, thy: f64) -> Quaternion {
    let angle = thx.hypot(thy);
    // sin(a/2)/a, → 1/2 as a → 0.
    let s = if angle > 0.0 {
        (angle / 2.0).sin() / angle
    } else {
        0.5
    };
    Quaternion {
        x: thx * s,
        y: thy * s,
        z: 0.0,
        w: (angle / 2.0).cos(),
    }
}

/// Where the needle tip is in the robot frame (m): its deflection in x-y,
/// scaled to the frame's own `tip_mm` so that its distance from the axis is
/// the device's, at the lever's height.
fn tip_point(f: &EstimateFrame, lever_mm: f32) -> Point {
    let d = &f.deflection;
    let lever = f64::from(lever_mm);
    let x = f64::from(d.dx_mm) + lever * f64::from(d.thy_rad);
    let y = f64::from(d.dy_mm) - lever * f64::from(d.thx_rad);
    let (norm, tip) = (x.hypot(y), f64::from(f.tip_mm));
    let (x, y) = if norm > 0.0 {
        (x / norm * tip, y / norm * tip)
    } else {
        (tip, 0.0)
    };
    vector(x / 1000.0, y / 1000.0, lever / 1000.0)
}

/// rcl_interfaces' level of a device log line.
fn log_level(level: LogLevel) -> u8 {
    match level {
        LogLevel::Trace | LogLevel::Debug => Log::DEBUG,
        LogLevel::Info => Log::INFO,
        LogLevel::Warn => Log::WARN,
        LogLevel::Error => Log::ERROR,
    }
}

/// `CompiledIn` → `compiled_in`.
fn snake(name: &str) -> String {
    let mut out = String::new();
    for (i, c) in name.chars().enumerate() {
        if c.is_uppercase() && i > 0 {
            out.push('_');
        }
        out.extend(c.to_lowercase());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_vector_to_quaternion() {
        let q = rotation(0.0, 0.0);
        assert_eq!((q.x, q.y, q.z, q.w), (0.0, 0.0, 0.0, 1.0));
        let q = rotation(0.3, -0.4);
        let angle = 2.0 * q.x.hypot(q.y).atan2(q.w);
        assert!((angle - 0.5).abs() < 1e-15);
        assert!((q.x / q.y + 0.75).abs() < 1e-15);
        assert!((q.x * q.x + q.y * q.y + q.w * q.w - 1.0).abs() < 1e-15);
        let q = rotation(f64::NAN, 0.0);
        assert!(q.x.is_nan() && q.w.is_nan(), "unknown stays unknown");
    }

    #[test]
    fn names_in_snake_case() {
        assert_eq!(snake("CompiledIn"), "compiled_in");
        assert_eq!(snake("LockupOrSoftware"), "lockup_or_software");
        assert_eq!(snake("None"), "none");
    }
}

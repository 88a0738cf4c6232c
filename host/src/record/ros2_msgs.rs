//! The standard ROS 2 message types the recording uses, as serde structs
//! whose fields are in their `.msg` order (CDR names no fields: the order
//! is the format), each with its `ros2msg` definition as a bag stores it.
//!
//! No crate fits both halves: the crates with the standard types on
//! crates.io come with a whole DDS stack, and none gives the definitions'
//! text that MCAP's `ros2msg` schemas need. So the types and their text
//! are here, the encoding is `cdr-encoding`'s (RustDDS's plain CDR, which
//! aligns each primitive to its size from the start of the body, as ROS 2's
//! XCDR1 does), and only the 4-byte encapsulation header, which RTPS keeps
//! outside the payload and so that crate leaves out, is written by hand.

use byteorder::LittleEndian;
use serde::Serialize;

/// The encapsulation header ROS 2 puts before every serialized message:
/// CDR, little-endian (`CDR_LE`), no options.
const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// A message type's `.msg` text (comments left out) and the types it uses.
pub struct Definition {
    /// `package/msg/Type`.
    pub name: &'static str,
    text: &'static str,
    uses: &'static [&'static Definition],
}

impl Definition {
    /// The text of an MCAP `ros2msg` schema: this type's definition, then
    /// each type it uses, however deeply, once, after a line of `=` and a
    /// `MSG: package/Type` line (the layout rosbag2 writes).
    pub fn schema_text(&self) -> String {
        let mut used: Vec<&Definition> = Vec::new();
        collect(self, &mut used);
        let mut text = self.text.to_string();
        for d in used {
            text += &"=".repeat(80);
            text += "\nMSG: ";
            text += &d.name.replacen("/msg/", "/", 1);
            text += "\n";
            text += d.text;
        }
        text
    }
}

fn collect(d: &Definition, used: &mut Vec<&'static Definition>) {
    for &u in d.uses {
        if !used.iter().any(|seen| seen.name == u.name) {
            used.push(u);
            collect(u, used);
        }
    }
}

/// A message of a standard type.
pub trait RosMessage: Serialize {
    /// Its type.
    const TYPE: &'static Definition;
}

/// `message` as ROS 2 serializes it: the encapsulation header, then the
/// plain CDR body.
pub fn cdr<M: RosMessage>(message: &M) -> Result<Vec<u8>, cdr_encoding::Error> {
    let mut out = Vec::with_capacity(128);
    out.extend_from_slice(&CDR_LE);
    cdr_encoding::to_writer::<_, LittleEndian, _>(&mut out, message)?;
    Ok(out)
}

macro_rules! message {
    ($rust:ident, $def:ident) => {
        impl RosMessage for $rust {
            const TYPE: &'static Definition = &$def;
        }
    };
}

static TIME: Definition = Definition {
    name: "builtin_interfaces/msg/Time",
    text: "int32 sec\nuint32 nanosec\n",
    uses: &[],
};
static HEADER: Definition = Definition {
    name: "std_msgs/msg/Header",
    text: "builtin_interfaces/Time stamp\nstring frame_id\n",
    uses: &[&TIME],
};
static VECTOR3: Definition = Definition {
    name: "geometry_msgs/msg/Vector3",
    text: "float64 x\nfloat64 y\nfloat64 z\n",
    uses: &[],
};
static WRENCH: Definition = Definition {
    name: "geometry_msgs/msg/Wrench",
    text: "Vector3 force\nVector3 torque\n",
    uses: &[&VECTOR3],
};
static WRENCH_STAMPED: Definition = Definition {
    name: "geometry_msgs/msg/WrenchStamped",
    text: "std_msgs/Header header\nWrench wrench\n",
    uses: &[&HEADER, &WRENCH],
};
static POINT: Definition = Definition {
    name: "geometry_msgs/msg/Point",
    text: "float64 x\nfloat64 y\nfloat64 z\n",
    uses: &[],
};
static POINT_STAMPED: Definition = Definition {
    name: "geometry_msgs/msg/PointStamped",
    text: "std_msgs/Header header\nPoint point\n",
    uses: &[&HEADER, &POINT],
};
static QUATERNION: Definition = Definition {
    name: "geometry_msgs/msg/Quaternion",
    text: "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    uses: &[],
};
static POSE: Definition = Definition {
    name: "geometry_msgs/msg/Pose",
    text: "Point position\nQuaternion orientation\n",
    uses: &[&POINT, &QUATERNION],
};
static POSE_STAMPED: Definition = Definition {
    name: "geometry_msgs/msg/PoseStamped",
    text: "std_msgs/Header header\nPose pose\n",
    uses: &[&HEADER, &POSE],
};
static BOOL: Definition = Definition {
    name: "std_msgs/msg/Bool",
    text: "bool data\n",
    uses: &[],
};
static FLOAT64: Definition = Definition {
    name: "std_msgs/msg/Float64",
    text: "float64 data\n",
    uses: &[],
};
static FLUID_PRESSURE: Definition = Definition {
    name: "sensor_msgs/msg/FluidPressure",
    text: "std_msgs/Header header\nfloat64 fluid_pressure\nfloat64 variance\n",
    uses: &[&HEADER],
};
static KEY_VALUE: Definition = Definition {
    name: "diagnostic_msgs/msg/KeyValue",
    text: "string key\nstring value\n",
    uses: &[],
};
static DIAGNOSTIC_STATUS: Definition = Definition {
    name: "diagnostic_msgs/msg/DiagnosticStatus",
    text: "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\nbyte level\nstring name\n\
           string message\nstring hardware_id\nKeyValue[] values\n",
    uses: &[&KEY_VALUE],
};
static DIAGNOSTIC_ARRAY: Definition = Definition {
    name: "diagnostic_msgs/msg/DiagnosticArray",
    text: "std_msgs/Header header\nDiagnosticStatus[] status\n",
    uses: &[&HEADER, &DIAGNOSTIC_STATUS],
};
static LOG: Definition = Definition {
    name: "rcl_interfaces/msg/Log",
    text: "byte DEBUG=10\nbyte INFO=20\nbyte WARN=30\nbyte ERROR=40\nbyte FATAL=50\n\
           builtin_interfaces/Time stamp\nuint8 level\nstring name\nstring msg\nstring file\n\
           string function\nuint32 line\n",
    uses: &[&TIME],
};

/// builtin_interfaces/msg/Time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Time {
    /// Seconds since the Unix epoch.
    pub sec: i32,
    /// And nanoseconds, below 10⁹.
    pub nanosec: u32,
}

impl Time {
    /// `ns` since the Unix epoch (seconds saturate in 2038, as ROS 2's do).
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: i32::try_from(ns / 1_000_000_000).unwrap_or(i32::MAX),
            // Below 10⁹: fits.
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// std_msgs/msg/Header.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Header {
    /// When.
    pub stamp: Time,
    /// In which frame (docs/ros2.md, "Frames").
    pub frame_id: String,
}

/// geometry_msgs/msg/Vector3.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// geometry_msgs/msg/Wrench.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Wrench {
    /// N.
    pub force: Vector3,
    /// N·m.
    pub torque: Vector3,
}

/// geometry_msgs/msg/WrenchStamped.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WrenchStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The wrench.
    pub wrench: Wrench,
}
message!(WrenchStamped, WRENCH_STAMPED);

/// geometry_msgs/msg/Point (the same layout as Vector3).
pub type Point = Vector3;

/// geometry_msgs/msg/PointStamped.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointStamped {
    /// Stamp and frame.
    pub header: Header,
    /// m.
    pub point: Point,
}
message!(PointStamped, POINT_STAMPED);

/// geometry_msgs/msg/Quaternion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// geometry_msgs/msg/Pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pose {
    /// m.
    pub position: Point,
    /// The rotation.
    pub orientation: Quaternion,
}

/// geometry_msgs/msg/PoseStamped.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}
message!(PoseStamped, POSE_STAMPED);

/// std_msgs/msg/Bool.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Bool {
    /// The value.
    pub data: bool,
}
message!(Bool, BOOL);

/// std_msgs/msg/Float64.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Float64 {
    /// The value.
    pub data: f64,
}
message!(Float64, FLOAT64);

/// sensor_msgs/msg/FluidPressure.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FluidPressure {
    /// Stamp and frame.
    pub header: Header,
    /// Absolute pressure, Pa.
    pub fluid_pressure: f64,
    /// Pa²; 0 is unknown.
    pub variance: f64,
}
message!(FluidPressure, FLUID_PRESSURE);

/// diagnostic_msgs/msg/KeyValue.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct KeyValue {
    /// What.
    pub key: String,
    /// Its value, as text.
    pub value: String,
}

/// diagnostic_msgs/msg/DiagnosticStatus.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct DiagnosticStatus {
    /// [`DiagnosticStatus::OK`] … [`DiagnosticStatus::ERROR`].
    pub level: u8,
    /// What is described.
    pub name: String,
    /// Its state in words.
    pub message: String,
    /// Which piece of hardware.
    pub hardware_id: String,
    /// The details.
    pub values: Vec<KeyValue>,
}

impl DiagnosticStatus {
    /// All is well.
    pub const OK: u8 = 0;
    /// Something is wrong.
    pub const ERROR: u8 = 2;
}

/// diagnostic_msgs/msg/DiagnosticArray.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct DiagnosticArray {
    /// Stamp (no frame).
    pub header: Header,
    /// One per thing described.
    pub status: Vec<DiagnosticStatus>,
}
message!(DiagnosticArray, DIAGNOSTIC_ARRAY);

/// rcl_interfaces/msg/Log: what `/rosout` carries, and Foxglove's Log
/// panel and rqt_console show.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Log {
    /// When.
    pub stamp: Time,
    /// [`Log::DEBUG`] … [`Log::ERROR`].
    pub level: u8,
    /// Who logged it.
    pub name: String,
    /// The line.
    pub msg: String,
    /// Source file (unknown: empty).
    pub file: String,
    /// Function (unknown: empty).
    pub function: String,
    /// Source line (unknown: 0).
    pub line: u32,
}
message!(Log, LOG);

impl Log {
    /// Detail.
    pub const DEBUG: u8 = 10;
    /// Normal operation.
    pub const INFO: u8 = 20;
    /// Something is off.
    pub const WARN: u8 = 30;
    /// Something failed.
    pub const ERROR: u8 = 40;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> Header {
        Header {
            stamp: Time {
                sec: 0x0102_0304,
                nanosec: 5,
            },
            frame_id: "otosense_robot".to_string(),
        }
    }

    #[test]
    fn wrench_stamped_bytes_are_ros2s() {
        let v = |x: f64| Vector3 { x, y: 0.0, z: 0.0 };
        let m = WrenchStamped {
            header: header(),
            wrench: Wrench {
                force: v(1.0),
                torque: v(-2.0),
            },
        };
        let bytes = cdr(&m).expect("encodes");
        let mut want = vec![0, 1, 0, 0, 4, 3, 2, 1, 5, 0, 0, 0, 15, 0, 0, 0];
        want.extend_from_slice(b"otosense_robot\0");
        // The body is 27 bytes so far: padding to 32, the first float64's
        // alignment counted from the body's start, not the header's.
        want.extend_from_slice(&[0; 5]);
        for x in [1.0f64, 0.0, 0.0, -2.0, 0.0, 0.0] {
            want.extend_from_slice(&x.to_le_bytes());
        }
        assert_eq!(bytes, want);
    }

    #[test]
    fn sequences_strings_and_bytes() {
        assert_eq!(cdr(&Bool { data: true }).expect("bool"), [0, 1, 0, 0, 1]);
        let m = DiagnosticArray {
            header: header(),
            status: vec![DiagnosticStatus {
                level: DiagnosticStatus::ERROR,
                name: "a".into(),
                message: String::new(),
                hardware_id: "b".into(),
                values: vec![KeyValue {
                    key: "k".into(),
                    value: "v".into(),
                }],
            }],
        };
        let bytes = cdr(&m).expect("encodes");
        let mut want = vec![0, 1, 0, 0, 4, 3, 2, 1, 5, 0, 0, 0, 15, 0, 0, 0];
        want.extend_from_slice(b"otosense_robot\0");
        // Sequence length, aligned to 4 (27 -> 28); then level 2, and each
        // string's length aligned to 4 in its turn.
        want.extend_from_slice(&[0, 1, 0, 0, 0, 2, 0, 0, 0, 2, 0, 0, 0]);
        want.extend_from_slice(b"a\0\0\0\x01\0\0\0\0\0\0\0\x02\0\0\0b\0\0\0");
        want.extend_from_slice(b"\x01\0\0\0\x02\0\0\0k\0\0\0\x02\0\0\0v\0");
        assert_eq!(bytes, want);
    }

    #[test]
    fn schema_text_lists_each_used_type_once() {
        let text = WrenchStamped::TYPE.schema_text();
        let sections: Vec<&str> = text.split(&"=".repeat(80)).collect();
        assert_eq!(sections[0], "std_msgs/Header header\nWrench wrench\n");
        let names: Vec<&str> = sections[1..]
            .iter()
            .map(|s| s.lines().nth(1).expect("MSG line"))
            .collect();
        assert_eq!(
            names,
            [
                "MSG: std_msgs/Header",
                "MSG: builtin_interfaces/Time",
                "MSG: geometry_msgs/Wrench",
                "MSG: geometry_msgs/Vector3"
            ]
        );
        let pose = PoseStamped::TYPE.schema_text();
        assert_eq!(pose.matches("MSG: geometry_msgs/Point\n").count(), 1);
    }

    #[test]
    fn time_splits_nanoseconds() {
        assert_eq!(
            Time::from_ns(1_700_000_000_123_456_789),
            Time {
                sec: 1_700_000_000,
                nanosec: 123_456_789
            }
        );
    }
}

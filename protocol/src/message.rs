//! The messages, as Rust types. Their postcard encoding is the wire format:
//! field order and variant order are part of the protocol (see
//! `docs/wire-format.md`), so reordering anything here is a version bump.

use heapless::{String, Vec};
use serde::{Deserialize, Serialize};

use crate::ResetCause;

/// What the host may change at run time: the estimator's own settings
/// value, in the device's precision.
pub type Settings = estimator_core::Settings<f32>;

/// Actuators a frame can carry: the paper's robot has 6, another may have up to 8.
pub const MAX_ACTUATORS: usize = 8;
/// Bytes of the firmware version string in [`DeviceMessage::Hello`].
pub const FIRMWARE_VERSION_MAX: usize = 16;
/// Bytes of text in one [`DeviceMessage::Log`]; longer text is the sender's to cut.
pub const LOG_TEXT_MAX: usize = 96;
/// Bytes of detail in [`RefuseReason::InvalidCalibration`] and
/// [`DeviceMessage::SettingsRefused`].
pub const REFUSE_DETAIL_MAX: usize = 64;
/// Bytes of calibration blob in one [`HostMessage::CalibrationChunk`].
pub const CHUNK_MAX: usize = 128;
/// Largest calibration blob an upload may carry.
pub const MAX_CALIBRATION_BYTES: usize = 16_384;

/// One value per actuator, actuator 1 first; the length is the robot's actuator count.
pub type PerActuator = Vec<f32, MAX_ACTUATORS>;

/// Device → host.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum DeviceMessage {
    /// Who is talking. Sent when streaming starts, when asked, and once at
    /// boot (so that a host still listening sees the restart). Its
    /// discriminant (0) and layout never change, so that peers of different
    /// versions can always read each other's version. [`DeviceMessage::State`]
    /// follows it.
    Hello(Hello),
    /// One estimator cycle.
    Estimate(EstimateFrame),
    /// The set of active device faults changed.
    Fault {
        /// Device time, µs since boot.
        t_us: u64,
        /// Bits that rose since the last `Fault`.
        raised: u32,
        /// Bits that fell since the last `Fault`.
        cleared: u32,
        /// The whole current set.
        status: u32,
    },
    /// A line of the device's log.
    Log {
        /// Device time, µs since boot.
        t_us: u64,
        /// How much it matters.
        level: LogLevel,
        /// The line, without a newline.
        text: String<LOG_TEXT_MAX>,
    },
    /// An uploaded calibration was accepted and is now in use.
    CalibrationAck {
        /// The accepted calibration's id.
        id: u32,
    },
    /// An upload step was refused; the upload is abandoned and must start again.
    CalibrationRefused {
        /// Why.
        reason: RefuseReason,
    },
    /// [`HostMessage::SetSettings`] was applied.
    SettingsAck,
    /// Answer to [`HostMessage::Ping`].
    Pong {
        /// The ping's nonce, echoed.
        nonce: u32,
    },
    /// [`HostMessage::SetSettings`] was refused; the settings in use are unchanged.
    SettingsRefused {
        /// Why, e.g. `"lever must be a finite number ≥ 0 mm"`.
        detail: String<REFUSE_DETAIL_MAX>,
    },
    /// What the device runs with: sent after every [`DeviceMessage::Hello`]
    /// and whenever it changes (settings or calibration accepted).
    State(DeviceState),
    /// [`HostMessage::RereferencePumps`] was done.
    PumpsRereferenced,
}

/// The frozen hello (see [`DeviceMessage::Hello`]).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Hello {
    /// The device's [`PROTOCOL_VERSION`](crate::PROTOCOL_VERSION).
    pub protocol_version: u16,
    /// Free text, e.g. `"0.1.0"`.
    pub firmware_version: String<FIRMWARE_VERSION_MAX>,
    /// Id of the calibration in use (0: none).
    pub calibration_id: u32,
    /// Actuators the device reads.
    pub n_actuators: u8,
}

/// The settings and calibration a device runs with, and why it last started.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DeviceState {
    /// Device time, µs since boot: going back, it says the device restarted.
    pub t_us: u64,
    /// The settings in use (the host draws and logs with these).
    pub settings: Settings,
    /// Id of the calibration in use (0: none).
    pub calibration_id: u32,
    /// Where that calibration came from.
    pub calibration_source: CalibrationSource,
    /// Why the device last started.
    pub reset_cause: ResetCause,
}

/// Where the calibration in use came from: an uploaded one is lost on reset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum CalibrationSource {
    /// None is usable: the device estimates nothing and keeps the alarm raised.
    None,
    /// Compiled into the firmware: survives every reset.
    CompiledIn,
    /// Uploaded since boot: gone at the next reset.
    Uploaded,
}

/// Host → device.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum HostMessage {
    /// Ask for a [`DeviceMessage::Hello`]. Discriminant 0, frozen like the answer.
    Hello,
    /// Ask for a [`DeviceMessage::Pong`] with the same nonce (link check, round-trip time).
    Ping {
        /// Any value; echoed.
        nonce: u32,
    },
    /// Start sending one [`DeviceMessage::Estimate`] per cycle.
    StartStream,
    /// Stop sending estimates. The device keeps estimating and alarming.
    StopStream,
    /// Replace the device's settings.
    SetSettings(Settings),
    /// Start a calibration upload (see [`UploadAssembler`](crate::UploadAssembler)).
    CalibrationBegin {
        /// Bytes of the whole blob.
        total_len: u32,
        /// CRC-32/ISO-HDLC of the whole blob.
        crc32: u32,
    },
    /// The next piece of the blob.
    CalibrationChunk {
        /// Where `data` starts in the blob; must equal the bytes sent so far.
        offset: u32,
        /// At most [`CHUNK_MAX`] bytes.
        data: Vec<u8, CHUNK_MAX>,
    },
    /// All chunks sent: check and apply the blob.
    CalibrationCommit,
    /// The operator has driven every plunger to its reference and set the
    /// controller's actual positions to 0 there: positions count from now,
    /// and a latched `pump_reset` clears.
    RereferencePumps,
}

/// The estimator's output for one cycle. A value that could not be computed is NaN.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EstimateFrame {
    /// Cycle counter since boot; a gap is a lost frame.
    pub seq: u32,
    /// Device time of the sample, µs since boot.
    pub t_us: u64,
    /// Fluid volume per actuator, µL.
    pub volumes_ul: PerActuator,
    /// Measured absolute pressure per actuator, kPa.
    pub pressures_kpa: PerActuator,
    /// Contact per actuator: bit i is actuator i + 1.
    pub contact: u8,
    /// Force per actuator, mN (0 where there is no contact).
    pub forces_mn: PerActuator,
    /// Wrench on the robot.
    pub wrench: Wrench,
    /// Deflection of the robot.
    pub deflection: Deflection,
    /// Needle-tip deflection at the target, mm.
    pub tip_mm: f32,
    /// The bound the true tip stays below with 95 % probability (one-sided), mm.
    pub tip_bound_mm: f32,
    /// Standard deviations of the wrench's components (same units).
    pub wrench_sd: Wrench,
    /// Standard deviations of the deflection's components (same units).
    pub deflection_sd: Deflection,
    /// The alarm output: the tip's bound at the settings' confidence beyond
    /// the admissible radius, or the estimate not trusted.
    pub alarm: bool,
    /// Flags: bits 0..15 from the estimator, 16..31 device faults. Their
    /// meanings belong to the estimator and firmware; the protocol only carries them.
    pub status: u32,
    /// Frames the device could not send since boot, so that the host can tell
    /// loss on the device (this count grows) from loss on the link (it does not).
    pub frames_dropped: u32,
}

/// Wrench `w = [fx, fy, tx, ty]` in the robot frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Wrench {
    /// Force along x, mN.
    pub fx_mn: f32,
    /// Force along y, mN.
    pub fy_mn: f32,
    /// Torque about x, N·mm.
    pub tx_nmm: f32,
    /// Torque about y, N·mm.
    pub ty_nmm: f32,
}

/// Deflection `u = [dx, dy, thx, thy]`; angles in radians on the wire (the host shows degrees).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Deflection {
    /// Translation along x, mm.
    pub dx_mm: f32,
    /// Translation along y, mm.
    pub dy_mm: f32,
    /// Rotation about x, rad.
    pub thx_rad: f32,
    /// Rotation about y, rad.
    pub thy_rad: f32,
}

/// Severity of a [`DeviceMessage::Log`] line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum LogLevel {
    /// Something failed.
    Error,
    /// Something is off but the device goes on.
    Warn,
    /// Normal operation.
    Info,
    /// Detail for development.
    Debug,
    /// Even more detail.
    Trace,
}

/// Why the device refused a calibration upload.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum RefuseReason {
    /// `total_len` is 0 or more than the device can hold, or the chunks overrun or fall short of it.
    BadLength,
    /// The assembled blob does not match the `crc32` of `CalibrationBegin`.
    BadCrc,
    /// A chunk or commit without a begin, or a chunk whose offset is not the next byte.
    OutOfOrder,
    /// The blob is not a calibration the firmware can decode.
    DecodeFailed,
    /// The calibration decoded but is not usable; the detail says why.
    InvalidCalibration(String<REFUSE_DETAIL_MAX>),
    /// The device cannot take a calibration now.
    Busy,
}

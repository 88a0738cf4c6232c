//! What the monitor knows about the device and the link, built from the
//! decoded messages alone, so that the dashboard, the status line and the
//! summary all tell the same story. Times are passed in, never read here,
//! so that tests can replay a stream at any pace.

use std::{
    collections::VecDeque,
    time::{Duration, Instant},
};

use estimator_core::Settings;
use protocol::{
    CalibrationSource, DecoderStats, DeviceMessage, DeviceState, EstimateFrame, LogLevel,
};

use crate::screen::display::printable;

/// Tip positions kept for the dashboard's trail.
const TRAIL_LEN: usize = 200;
/// Device log lines kept for the dashboard.
const LOG_LINES: usize = 3;
/// The frame rate counts the frames received within this window.
const RATE_WINDOW: Duration = Duration::from_secs(1);
/// Without a frame for this long, the last estimate is stale: not known safe.
const STALE_AFTER: Duration = Duration::from_millis(500);

/// Who the device says it is (its `Hello`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceInfo {
    /// Its wire protocol version.
    pub protocol_version: u16,
    /// Its firmware version text.
    pub firmware_version: String,
    /// The calibration in use (0: none).
    pub calibration_id: u32,
    /// Actuators it reads.
    pub n_actuators: u8,
}

/// Frames counted by sequence number.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameCounts {
    /// Estimate frames received.
    pub received: u64,
    /// Frames missing from the sequence (gaps in `seq`).
    pub lost: u64,
    /// Times the device restarted (`seq` or its clock went backwards).
    pub restarts: u64,
    /// Times the alarm rose (an alarm already up in the first frame counts).
    pub alarms: u64,
    /// Frames with the alarm up.
    pub alarm_frames: u64,
}

/// Damage seen on the link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkErrors {
    /// The decoder's counts.
    pub decoder: DecoderStats,
    /// Bytes of the frames that were refused, not counting their terminators.
    pub corrupted_bytes: u64,
}

impl LinkErrors {
    /// Frames refused for any reason.
    pub fn corrupted_frames(&self) -> u64 {
        let d = &self.decoder;
        [d.cobs_errors, d.crc_errors, d.overlong, d.decode_errors]
            .iter()
            .map(|&n| u64::from(n))
            .sum()
    }
}

/// Whether the port is open.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Connection {
    /// Reading from this port.
    Connected(String),
    /// Lost; retrying.
    Disconnected(String),
}

/// Everything shown live and summed up at the end.
#[derive(Debug, Clone)]
pub struct MonitorState {
    /// From the device's last `Hello`.
    pub device: Option<DeviceInfo>,
    /// What the device said it runs with, last.
    pub device_state: Option<DeviceState>,
    /// The calibration the operator wants in use (`monitor --calibration`):
    /// until the device reports it, nothing is shown as safe.
    pub expected_calibration: Option<u32>,
    /// The calibration changed under this session (a restart lost an
    /// upload, or someone else uploaded): what it was and what it became,
    /// the last time.
    pub calibration_changed: Option<(u32, u32)>,
    /// The last estimate.
    pub latest: Option<EstimateFrame>,
    /// When the last estimate arrived.
    pub latest_at: Option<Instant>,
    /// Device faults of the last `Fault` message.
    pub device_faults: u32,
    /// Recent tip positions (x, y in mm), oldest first.
    pub trail: VecDeque<[f32; 2]>,
    /// Recent device log lines, oldest first.
    pub log: VecDeque<(LogLevel, String)>,
    /// Frame counts.
    pub frames: FrameCounts,
    /// Link damage.
    pub link: LinkErrors,
    /// The port, once one was opened.
    pub connection: Option<Connection>,
    /// Times the port was reopened after a loss.
    pub reconnects: u64,
    arrivals: VecDeque<Instant>,
    last_seq: Option<u32>,
    /// The latest device time seen in any message.
    last_device_us: Option<u64>,
    /// A restart seen and not yet taken by [`MonitorState::take_restart`].
    restart_seen: bool,
}

impl Default for MonitorState {
    fn default() -> Self {
        Self {
            device: None,
            device_state: None,
            expected_calibration: None,
            calibration_changed: None,
            latest: None,
            latest_at: None,
            device_faults: 0,
            trail: VecDeque::with_capacity(TRAIL_LEN),
            log: VecDeque::with_capacity(LOG_LINES),
            frames: FrameCounts::default(),
            link: LinkErrors::default(),
            connection: None,
            reconnects: 0,
            arrivals: VecDeque::new(),
            last_seq: None,
            last_device_us: None,
            restart_seen: false,
        }
    }
}

impl MonitorState {
    /// Takes in one message received at `now`.
    pub fn apply(&mut self, message: &DeviceMessage, now: Instant) {
        if let Some(t_us) = device_time_us(message) {
            if self.last_device_us.is_some_and(|last| t_us < last) {
                self.frames.restarts += 1;
                self.restart_seen = true;
                self.last_seq = None;
            }
            self.last_device_us = Some(t_us);
        }
        match message {
            DeviceMessage::Hello(hello) => {
                self.device = Some(DeviceInfo {
                    protocol_version: hello.protocol_version,
                    firmware_version: printable(&hello.firmware_version),
                    calibration_id: hello.calibration_id,
                    n_actuators: hello.n_actuators,
                });
            }
            DeviceMessage::Estimate(frame) => self.estimate(frame, now),
            // The event's word also holds the estimator's flags of that
            // moment: keep only the device's, the frames say the rest.
            DeviceMessage::Fault { status, .. } => {
                self.device_faults = *status & protocol::status::Fault::all().bits();
            }
            DeviceMessage::Log { level, text, .. } => {
                if self.log.len() == LOG_LINES {
                    self.log.pop_front();
                }
                self.log.push_back((*level, printable(text)));
            }
            DeviceMessage::CalibrationAck { id } => {
                if let Some(device) = &mut self.device {
                    device.calibration_id = *id;
                }
            }
            DeviceMessage::State(state) => self.device_state(state),
            DeviceMessage::CalibrationRefused { .. }
            | DeviceMessage::SettingsAck
            | DeviceMessage::SettingsRefused { .. }
            | DeviceMessage::PumpsRereferenced
            | DeviceMessage::Pong { .. } => {}
        }
    }

    fn device_state(&mut self, state: &DeviceState) {
        // Not the upload this monitor makes, but one under it: a restart
        // that lost it, or someone else's.
        if let Some(before) = &self.device_state
            && before.calibration_id != state.calibration_id
            && self.expected_calibration != Some(state.calibration_id)
        {
            self.calibration_changed = Some((before.calibration_id, state.calibration_id));
        }
        if let Some(device) = &mut self.device {
            device.calibration_id = state.calibration_id;
        }
        self.device_state = Some(*state);
    }

    fn estimate(&mut self, frame: &EstimateFrame, now: Instant) {
        let f = &mut self.frames;
        if let Some(last) = self.last_seq
            && frame.seq > last
        {
            f.lost += u64::from(frame.seq - last - 1);
        }
        self.last_seq = Some(frame.seq);
        f.received += 1;
        let was_up = self.latest.as_ref().is_some_and(|l| l.alarm);
        if frame.alarm {
            f.alarm_frames += 1;
            f.alarms += u64::from(!was_up);
        }
        if self.trail.len() == TRAIL_LEN {
            self.trail.pop_front();
        }
        if let Some(tip) = tip_position(frame, self.settings().lever_mm) {
            self.trail.push_back(tip);
        }
        while self
            .arrivals
            .front()
            .is_some_and(|&t| now.saturating_duration_since(t) >= RATE_WINDOW)
        {
            self.arrivals.pop_front();
        }
        self.arrivals.push_back(now);
        self.latest = Some(frame.clone());
        self.latest_at = Some(now);
    }

    /// Frames received in the last second before `now`.
    pub fn frame_rate(&self, now: Instant) -> f64 {
        self.arrivals
            .iter()
            .filter(|&&t| now.saturating_duration_since(t) < RATE_WINDOW)
            .count() as f64
            / RATE_WINDOW.as_secs_f64()
    }

    /// The last estimate, if it is recent enough at `now` to be shown as
    /// current, and made with the calibration the operator asked for.
    pub fn current(&self, now: Instant) -> Option<&EstimateFrame> {
        let fresh = self
            .latest_at
            .is_some_and(|t| now.saturating_duration_since(t) < STALE_AFTER);
        let connected = matches!(self.connection, None | Some(Connection::Connected(_)));
        let verified = self.unverified().is_none();
        self.latest
            .as_ref()
            .filter(|_| fresh && connected && verified)
    }

    /// Why the device's estimates cannot be trusted whatever they say: it
    /// runs another calibration than the one asked for.
    pub fn unverified(&self) -> Option<String> {
        let wanted = self.expected_calibration?;
        let in_use = self.device_state.as_ref().map(|s| s.calibration_id);
        match in_use {
            Some(id) if id == wanted => None,
            Some(id) => Some(format!(
                "calibration {id:08x} in use, not {wanted:08x}: uploading"
            )),
            None => Some(format!("calibration {wanted:08x} not confirmed yet")),
        }
    }

    /// Whether the device restarted since the last call: its time went
    /// back (a restarted device has lost its stream and any upload).
    pub fn take_restart(&mut self) -> bool {
        std::mem::take(&mut self.restart_seen)
    }

    /// The settings the device runs with (the defaults until it says).
    pub fn settings(&self) -> Settings<f32> {
        self.device_state
            .as_ref()
            .map_or_else(Settings::default, |s| s.settings)
    }

    /// The calibration in use and where it came from, for the title.
    pub fn calibration_text(&self) -> String {
        let Some(s) = &self.device_state else {
            return match &self.device {
                Some(d) if d.calibration_id != 0 => format!("calibration {:08x}", d.calibration_id),
                _ => "calibration unknown".to_string(),
            };
        };
        match s.calibration_source {
            CalibrationSource::None => "NO CALIBRATION".to_string(),
            CalibrationSource::CompiledIn => {
                format!("calibration {:08x} (compiled in)", s.calibration_id)
            }
            CalibrationSource::Uploaded => {
                format!(
                    "calibration {:08x} (uploaded, lost on reset)",
                    s.calibration_id
                )
            }
        }
    }

    /// Every status bit now set: the last frame's, and the device faults of
    /// the last `Fault` message.
    pub fn status_word(&self) -> u32 {
        self.latest.as_ref().map_or(0, |f| f.status) | self.device_faults
    }

    /// The summary line of a run of `seconds`.
    pub fn summary(&self, seconds: f64) -> String {
        let f = &self.frames;
        let mut line = format!(
            "{} frames, {} lost, {} corrupted ({} bytes), {} alarms ({} frames)",
            f.received,
            f.lost,
            self.link.corrupted_frames(),
            self.link.corrupted_bytes,
            f.alarms,
            f.alarm_frames
        );
        if let Some(dropped) = self.latest.as_ref().map(|l| l.frames_dropped)
            && dropped > 0
        {
            line += &format!(", {dropped} dropped by the device");
        }
        if f.restarts > 0 {
            line += &format!(", {} device restarts", f.restarts);
        }
        if let Some((before, after)) = self.calibration_changed {
            line += &format!(", calibration changed from {before:08x} to {after:08x}");
        }
        if self.reconnects > 0 {
            line += &format!(", {} reconnections", self.reconnects);
        }
        if let Some(Connection::Disconnected(port)) = &self.connection {
            line += &format!(", disconnected from {port} at the end");
        }
        line + &format!(", {seconds:.1} s")
    }
}

/// The device time a message carries, if any.
fn device_time_us(message: &DeviceMessage) -> Option<u64> {
    match message {
        DeviceMessage::Estimate(f) => Some(f.t_us),
        DeviceMessage::Fault { t_us, .. } | DeviceMessage::Log { t_us, .. } => Some(*t_us),
        DeviceMessage::State(s) => Some(s.t_us),
        _ => None,
    }
}

/// Where the needle tip is (mm, in the robot's x-y plane), scaled to the
/// frame's own `tip_mm` so that the point sits outside the admissible circle
/// exactly when the device's tip does.
///
/// The direction is the core's tip vector with the device's lever.
fn tip_position(frame: &EstimateFrame, lever_mm: f32) -> Option<[f32; 2]> {
    let d = &frame.deflection;
    let u = nalgebra::Vector4::new(d.dx_mm, d.dy_mm, d.thx_rad, d.thy_rad);
    let [x, y] = estimator_core::tip_vector_mm(&u, lever_mm);
    let norm = x.hypot(y);
    let tip = frame.tip_mm;
    if !(tip.is_finite() && norm.is_finite()) {
        return None;
    }
    if norm > 0.0 {
        Some([x / norm * tip, y / norm * tip])
    } else {
        Some([tip, 0.0])
    }
}

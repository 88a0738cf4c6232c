//! The test vectors: written by `build.rs` on the host, read by the binary on
//! the M7. Both include this one file, so its layout is defined once; each
//! file in `OUT_DIR` is a plain sequence of postcard values.

use estimator_core::hysteresis::Branch;
use estimator_core::{
    Calibration, CalibrationError, ContactState, Deflection, Estimate, Filter, MAX_ACTUATORS,
    Preload, Reading, Real, Wrench,
};
use heapless::{String, Vec};
use protocol::{DeviceMessage, MAX_DEVICE_FRAME_LEN};
use serde::{Deserialize, Serialize};

/// Bytes of a vector's label.
pub const LABEL_MAX: usize = 40;
/// Bytes of a refused calibration's message.
pub const REFUSAL_MAX: usize = 160;

/// A calibration and what validating it gives on the host (`calibrations.postcard`).
#[derive(Debug, Serialize, Deserialize)]
pub struct CalibrationVector {
    /// What the case is.
    pub label: String<LABEL_MAX>,
    /// The calibration in the device's precision.
    pub calibration: Calibration<f32>,
    /// The host's `Calibration::<f32>::validate`.
    pub expected: Validation,
}

/// The outcome of a validation, comparable across machines.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Validation {
    /// Accepted: the rows of `Hᵀ` it built.
    Valid(Vec<[f32; 4], MAX_ACTUATORS>),
    /// Refused: the error as the user reads it.
    Refused(String<REFUSAL_MAX>),
}

impl Validation {
    /// Captures a validation's result; a refusal too long to keep is cut.
    pub fn of(result: &Result<estimator_core::Geometry<f32>, CalibrationError>) -> Self {
        match result {
            Ok(geometry) => Self::Valid(
                geometry
                    .rows()
                    .iter()
                    .map(|r| [r[0], r[1], r[2], r[3]])
                    .collect(),
            ),
            Err(e) => {
                let mut text = String::new();
                // A message longer than REFUSAL_MAX is cut alike on both sides.
                let _ = core::fmt::write(&mut text, format_args!("{e}"));
                Self::Refused(text)
            }
        }
    }
}

/// One step case (`steps.postcard`): the input and the host's answers.
#[derive(Debug, Serialize, Deserialize)]
pub struct StepVector {
    /// Where the reading comes from.
    pub label: String<LABEL_MAX>,
    /// Index of the calibration in `calibrations.postcard`.
    pub calibration: u8,
    /// The contact threshold setting (`None`: the noise floors).
    pub threshold_mn: Option<f32>,
    /// The actuators whose volumes moved lately (the step's `moving`).
    pub moving: u8,
    /// The reading, as the host parses it (f32).
    pub volumes_ul: [f32; MAX_ACTUATORS],
    /// The reading's pressures.
    pub pressures_kpa: [f32; MAX_ACTUATORS],
    /// The host's `Estimator::<f32>::step`.
    pub host: Outcome<f32>,
    /// The same step in f64, on the same numbers widened: the precision reference.
    pub reference: Outcome<f64>,
    /// The preloads learnt before this reading (the step's state).
    pub preload: Preload<f32>,
    /// The host's preloads after the step (it learns where all hold).
    pub preload_after: Preload<f32>,
    /// The contact history before this reading (the step's state).
    pub contact: ContactState,
    /// The host's contact history after the step.
    pub contact_after: ContactState,
    /// The filter's state before this reading, and the time since the last.
    pub filter: Filter<f32>,
    /// Microseconds since the reading before (the filter's step).
    pub elapsed_us: u32,
    /// The branches the step sees at this reading (its state).
    pub branch: Branch<f32>,
    /// The host's filter state after this reading.
    pub filter_after: Filter<f32>,
    /// The host's frame of [`frame`] for this estimate, as `protocol::encode` writes it.
    pub frame: Vec<u8, MAX_DEVICE_FRAME_LEN>,
}

impl StepVector {
    /// The reading to estimate.
    pub fn reading(&self) -> Reading<f32> {
        Reading {
            volumes_ul: self.volumes_ul,
            pressures_kpa: self.pressures_kpa,
        }
    }
}

/// An estimate's every field, in a form both sides can serialise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Real")]
pub struct Outcome<T: Real> {
    /// Contact bits.
    pub contact: u8,
    /// Actuator forces (mN).
    pub forces_mn: [T; MAX_ACTUATORS],
    /// `[fx mN, fy mN, tx N·mm, ty N·mm]`.
    pub wrench: [T; 4],
    /// `[dx mm, dy mm, thx rad, thy rad]`.
    pub deflection: [T; 4],
    /// Tip deflection (mm).
    pub tip_mm: T,
    /// Its 95 % bound (mm).
    pub tip_bound_mm: T,
    /// Its bound at the settings' alarm confidence (mm).
    pub alarm_bound_mm: T,
    /// Standard deviations of the wrench, as `wrench`.
    pub wrench_sd: [T; 4],
    /// Standard deviations of the deflection, as `deflection`.
    pub deflection_sd: [T; 4],
    /// The alarm.
    pub alarm: bool,
    /// Status bits.
    pub status: u16,
}

impl<T: Real> Outcome<T> {
    /// Captures `e`.
    pub fn of(e: &Estimate<T>) -> Self {
        let w = |w: &Wrench<T>| [w.fx_mn, w.fy_mn, w.tx_nmm, w.ty_nmm];
        let d = |d: &Deflection<T>| [d.dx_mm, d.dy_mm, d.thx_rad, d.thy_rad];
        Self {
            contact: e.contact,
            forces_mn: e.forces_mn,
            wrench: w(&e.wrench),
            deflection: d(&e.deflection),
            tip_mm: e.tip_mm,
            tip_bound_mm: e.tip_bound_mm,
            alarm_bound_mm: e.alarm_bound_mm,
            wrench_sd: w(&e.wrench_sd),
            deflection_sd: d(&e.deflection_sd),
            alarm: e.alarm,
            status: e.status.bits(),
        }
    }
}

/// The estimate frame of cycle `seq` (5 ms apart) for `n` actuators: what
/// the device loop sends for one step (the firmware's own frame builder).
pub fn frame(seq: u32, reading: &Reading<f32>, e: &Estimate<f32>, n: usize) -> DeviceMessage {
    let cycle = firmware::Cycle {
        seq,
        t_us: u64::from(seq) * 5_000,
        reading: *reading,
        estimate: *e,
        faults: protocol::status::Fault::empty(),
        alarm: e.alarm,
        sent: false,
    };
    DeviceMessage::Estimate(cycle.frame(n, 0))
}

//! Intrinsic force sensing for fluid-driven soft robots (Lindenroth et al.,
//! RA-L 2022): from each actuator's fluid volume and pressure to contact,
//! contact force, the wrench on the robot, its deflection and the needle-tip
//! deflection, with an alarm when the tip could leave the safe target.
//!
//! `no_std` and allocation-free: the Teensy runs this crate and the host runs
//! the very same code. The equations are fixed by docs/interfaces.md "The estimator"; every
//! one of them lives here once.
//!
//! The step's small helpers are `#[inline]`: every codegen unit that uses
//! one then has its own copy, so whether the step inlines it does not
//! depend on which unit rustc's partition puts it in (an unrelated field
//! in `Actuator` once moved one out and cost the M7 step 313 instructions).
//!
//! - [`geometry`]: the actuation matrix `H` from each actuator's angle and offset.
//! - [`curve`]: the functions of volume the calibration is made of.
//! - [`calibration`]: the per-actuator model and its validation.
//! - [`error_model`]: what calibration measured of the errors, per loading level.
//! - [`estimate`]: the step and its status flags.
//! - [`contact`]: contact decided with its history (a Schmitt trigger).
//! - [`bound`]: the errors carried through the step to the tip's bound.
//! - [`settings`]: the contact threshold and the alarm's geometry, checked.
//! - [`alarm`]: the alarm rule's latch, the same on the device and offline.
//! - [`zeroing`]: ambient pressure from a recording's zero-volume start.
//! - [`history`]: what the step keeps across readings, one type for all.
//! - [`filter`]: the rows' history: the estimates filtered in order.
//! - [`hysteresis`]: a membrane's branch off its mid-curve `P_int`.
//! - [`motion`]: which volumes moved lately (hysteresis in the bounds).
//! - [`preload`]: each actuator's preload, learnt while all hold.
//! - [`plausibility`]: readings well-formed but impossible (a frozen
//!   sensor, a pressure below the free-inflation curve), across cycles.
//! - [`fit`]: building a calibration from characterisation sweeps (host side).
#![no_std]
#![deny(missing_docs)]

pub mod alarm;
pub mod bound;
pub mod calibration;
pub mod contact;
pub mod curve;
pub mod error_model;
pub mod estimate;
pub mod filter;
pub mod fit;
pub mod geometry;
pub mod history;
pub mod hysteresis;
mod ldlt;
pub mod motion;
pub mod plausibility;
pub mod preload;
mod real;
pub mod settings;
pub mod zeroing;

pub use alarm::AlarmLatch;
pub use calibration::{Actuator, Calibration, CalibrationError};
pub use contact::ContactState;
pub use curve::Curve;
pub use error_model::ErrorLevel;
pub use estimate::{
    Deflection, Estimate, Estimator, Reading, Status, Wrench, tip_mm, tip_vector_mm,
};
pub use filter::Filter;
pub use geometry::Geometry;
pub use history::History;
pub use ldlt::Ldlt4;
pub use preload::Preload;
pub use real::Real;
pub use settings::{Settings, SettingsError};

/// Most actuators a robot may have (contact bits travel in a `u8`).
pub const MAX_ACTUATORS: usize = 8;
const _: () = assert!(MAX_ACTUATORS <= 8);

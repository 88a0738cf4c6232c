//! The `otosense` host tool: calibrate, estimate and evaluate offline, and
//! (at the rig) monitor, log, upload and simulate. Every equation it uses is
//! `estimator-core`'s; this crate reads, writes and drives.

pub mod calibration_file;
pub mod cmd;
pub mod error;
pub mod estimates;
pub mod flags;
pub mod input;
pub mod link;
pub mod progress;
pub mod pty;
pub mod record;
pub mod screen;
pub mod table;

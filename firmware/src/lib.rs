//! Device-side library of the otosense rig: the drivers the device loop
//! samples and commands through, generic over embedded-hal 1.0 I²C,
//! embedded-io serial and a [`Clock`], so the same code runs on the Teensy
//! and against the host's simulated parts.
//!
//! - [`mprls`]: Honeywell MPRLS0025PA pressure sensors, six of them behind a
//!   TCA9548A mux.
//! - [`mux`]: the TCA9548A, its selection read back before every
//!   transaction, a stuck bus recovered; the start-up scan.
//! - [`lpi2c`]: the Teensy's I²C controller's errors, classified by status bit.
//! - [`tmcl`]: the Trinamic TMCM-6214 pump controller's TMCL protocol.
//! - [`device`]: the device loop: sample → estimate → alarm → frame.
//! - [`alarm`]: the alarm's pins (the latch is `estimator_core`'s).
//! - [`link`]: framed messages to and from the host, never blocking.
//! - [`reset_cause`]: why the chip last reset, from its reset controller's bits.
//!
//! Nothing here blocks: every call is one bounded transfer or a poll that
//! returns `Pending`, and every wait has a deadline on the [`Clock`].
#![no_std]
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod alarm;
pub mod clock;
pub mod device;
pub mod link;
pub mod lpi2c;
pub mod mprls;
pub mod mux;
pub mod reset_cause;
pub mod tmcl;

pub use clock::Clock;
pub use device::{Cycle, Device, DeviceConfig};

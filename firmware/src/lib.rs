//! Device-side library of the otosense rig: the drivers the device loop
//! samples and commands through, generic over embedded-hal 1.0 I²C,
//! embedded-io serial and a [`Clock`], so the same code runs on the Teensy
//! and against the host's simulated parts.
//!
//! - [`mprls`]: Honeywell MPRLS0025PA pressure sensors, six of them behind a
//!   TCA9548A mux (via the `xca9548a` crate).
//! - [`tmcl`]: the Trinamic TMCM-6214 pump controller's TMCL protocol.
//! - [`fault`]: the device's faults and the names of every status bit.
//! - [`device`]: the device loop: sample → estimate → alarm → frame.
//! - [`alarm`]: the alarm latch with hysteresis, and its pins.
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
pub mod fault;
pub mod link;
pub mod mprls;
pub mod reset_cause;
pub mod tmcl;

pub use clock::Clock;
pub use device::{Cycle, Device, DeviceConfig};

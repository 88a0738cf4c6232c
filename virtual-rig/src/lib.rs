//! The rig without hardware. A robot in a lumen (the model of docs/interfaces.md
//! §2, with sensor noise, a scripted load and injectable faults) drives six
//! simulated MPRLS0025PA sensors behind a simulated TCA9548A and a simulated
//! TMCM-6214 answering TMCL; the firmware's own device loop runs against
//! them through the very traits it uses on the Teensy.
//!
//! - [`plant`]: the robot, its motion and its true forces.
//! - [`sensors`]: the I²C bus: mux and pressure sensors.
//! - [`pumps`]: the pump controller on its serial line.
//! - [`faults`]: every fault the rig can make, what the device must report.
//! - [`parts`]: the clock, pins and an in-memory host port.
//! - [`rig`]: all of it around a [`firmware::Device`].

pub mod faults;
pub mod parts;
pub mod plant;
pub mod pumps;
pub mod rig;
pub mod sensors;

pub use faults::Fault;
pub use parts::{MemoryPort, SimPin, SimTime};
pub use plant::{Plant, Script, Sweep, TruthSample};
pub use rig::{Injector, Rig};

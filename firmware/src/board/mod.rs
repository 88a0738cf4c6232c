//! The Teensy 4.0's side of each part the firmware library takes: every
//! module adapts one peripheral to the trait the device loop is generic
//! over, and holds no logic of the rig.

pub mod alarm;
pub mod clock;
pub mod gpio;
pub mod i2c;
pub mod reset;
pub mod tmcl_port;
pub mod usb;
pub mod watchdog;

//! The link to a device: finding and opening its port, and what the bytes
//! from it say. Kept apart from the port itself where it can be, so that
//! tests feed it bytes:
//!
//! - [`port`]: finding and opening the port, framing what is sent, the
//!   version check;
//! - [`session`]: bytes in, decoded messages out, [`state`] kept up to date;
//! - [`state`]: what is known of the device and the link, from the messages alone;
//! - [`exchange`]: requests and their answers, for the commands that tell
//!   the device something (`calibration upload`, `settings`, `pumps`).

pub mod exchange;
pub mod port;
pub mod session;
pub mod state;

pub use session::Session;
pub use state::MonitorState;

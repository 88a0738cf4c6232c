//! `otosense monitor`: the live link to the device. The pieces are kept
//! apart so that all but the port and the terminal run in tests:
//!
//! - [`session`]: bytes in, decoded messages out, [`state`] kept up to date;
//! - [`csv_log`] and [`mcap_log`]: the recordings, the MCAP file's
//!   messages in ROS 2's standard types ([`mcap_ros2`], [`ros2_msgs`],
//!   stamped by [`device_clock`]) or as JSON ([`mcap_json`]);
//! - [`dashboard`] and [`headless`]: what is shown, from the state alone;
//! - [`link`]: finding and opening the port, framing what is sent;
//! - [`exchange`]: requests and their answers, for the commands that tell
//!   the device something.

pub mod csv_log;
pub mod dashboard;
pub mod device_clock;
pub mod display;
pub mod exchange;
pub mod headless;
pub mod link;
pub mod mcap_json;
pub mod mcap_log;
pub mod mcap_ros2;
pub mod ros2_msgs;
pub mod session;
pub mod state;

pub use session::Session;
pub use state::MonitorState;

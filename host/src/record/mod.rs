//! What the monitor records: [`csv_log`], the estimates file with the raw
//! readings, and [`mcap_log`], every message in an MCAP file — ROS 2's
//! standard types ([`mcap_ros2`], [`ros2_msgs`], stamped by
//! [`device_clock`]) or JSON ([`mcap_json`]).

pub mod csv_log;
pub mod device_clock;
pub mod mcap_json;
pub mod mcap_log;
pub mod mcap_ros2;
pub mod ros2_msgs;

//! What the monitor records: [`csv_log`], the estimates file with the raw
//! readings, and [`mcap_log`], every message for Foxglove and ROS 2 tools.

pub mod csv_log;
pub mod mcap_log;

//! One module per subcommand.

pub mod calibrate;
pub mod estimate;
pub mod evaluate;
pub mod flash;
pub mod monitor;
pub mod plot;
pub mod upload;

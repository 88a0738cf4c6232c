//! One module per subcommand.

pub mod calibrate;
pub mod estimate;
pub mod evaluate;

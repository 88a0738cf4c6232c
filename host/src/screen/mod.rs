//! What the monitor shows, drawn from the link's state alone:
//!
//! - [`dashboard`]: the live terminal dashboard;
//! - [`headless`]: one status line a second, without a terminal;
//! - [`display`]: numbers, status words and device text made printable.

pub mod dashboard;
pub mod display;
pub mod headless;

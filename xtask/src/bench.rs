//! `cargo xtask bench`: the speed table.

use anyhow::Result;

use crate::workspace::Workspace;

pub fn run(_ws: &Workspace) -> Result<bool> {
    Ok(true)
}

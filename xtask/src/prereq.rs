//! What `cargo xtask qemu` needs from the machine, checked up front. Nothing
//! is installed here: a missing tool is named with the command that brings it.

use std::{path::Path, process::Command};

use anyhow::{Result, bail};

use crate::workspace::{DEVICE_TARGET, Workspace};

/// The emulator's program name.
pub const QEMU: &str = "qemu-system-arm";

/// Fails unless `qemu-system-arm` runs.
pub fn qemu() -> Result<()> {
    let runs = Command::new(QEMU)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !runs {
        bail!(
            "{QEMU} not found: install Debian's package qemu-system-arm (apt-get install qemu-system-arm)"
        );
    }
    Ok(())
}

/// Fails unless the toolchain the workspace uses has the device target.
pub fn device_target(ws: &Workspace) -> Result<()> {
    let rustc = std::env::var_os("RUSTC").unwrap_or_else(|| "rustc".into());
    let sysroot = Command::new(rustc)
        .args(["--print", "sysroot"])
        .current_dir(&ws.root)
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    let Some(sysroot) = sysroot else {
        bail!("rustc not found");
    };
    let lib = Path::new(&sysroot)
        .join("lib/rustlib")
        .join(DEVICE_TARGET)
        .join("lib");
    if !lib.is_dir() {
        bail!(
            "the Rust target {DEVICE_TARGET} is not installed: rustup target add {DEVICE_TARGET}"
        );
    }
    Ok(())
}

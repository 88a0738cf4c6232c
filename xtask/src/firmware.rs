//! The firmware's flash and static RAM, measured on its real ELF, built as
//! it ships: `cargo build -p firmware --release --target thumbv7em-none-eabihf
//! --features board --bin firmware`. Until the package declares that feature
//! and binary there is nothing to measure, and the budgets say `missing`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};

use crate::{
    elf::{self, Sizes},
    workspace::{DEVICE_TARGET, Workspace},
};

const PACKAGE: &str = "firmware";
const FEATURE: &str = "board";
const BINARY: &str = "firmware";

/// The firmware image, or why there is none.
pub enum Firmware {
    /// The board binary is not declared yet.
    Missing(String),
    /// Built and measured.
    Measured {
        /// The ELF.
        path: PathBuf,
        /// Its sizes.
        sizes: Sizes,
    },
}

/// Builds and measures the firmware if it declares its board binary; a
/// declared binary that fails to build, or was not compiled for the M7, is
/// an error.
pub fn measure(ws: &Workspace) -> Result<Firmware> {
    if let Err(why) = ws.has_feature_and_bin(PACKAGE, FEATURE, BINARY) {
        return Ok(Firmware::Missing(why));
    }
    ws.cargo(&[
        "build",
        "-p",
        PACKAGE,
        "--release",
        "--target",
        DEVICE_TARGET,
        "--features",
        FEATURE,
        "--bin",
        BINARY,
    ])?;
    let path = ws.device_binary(BINARY);
    let data = std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let at = || path.display().to_string();
    elf::cpu(&data)
        .and_then(|cpu| cpu.require_cortex_m7())
        .with_context(at)?;
    let sizes = elf::sizes(&data, elf::TEENSY_FLASH).with_context(at)?;
    if sizes.flash == 0 {
        bail!(
            "{}: nothing is stored in the Teensy's flash at 0x6000_0000: not a Teensy image",
            at()
        );
    }
    Ok(Firmware::Measured { path, sizes })
}

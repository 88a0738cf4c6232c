//! `cargo xtask soak --simulated-s S`: the soak of `tests/src/bin/soak.rs`
//! (the device loop, the virtual rig, the host's decoder and loggers in one
//! process on a simulated clock, faults injected at random), built with
//! optimisations unless `--dev`. It prints
//! `soak SIMULATED_S FRAMES LOST RSS_START_KB RSS_END_KB` and fails unless
//! nothing was lost, memory stayed flat, the logs read back and every
//! fault was reported.

use anyhow::Result;

use crate::workspace::Workspace;

/// Runs the soak for `simulated_s` seconds of rig time.
pub fn run(ws: &Workspace, simulated_s: u64, seed: Option<u64>, dev: bool) -> Result<bool> {
    let simulated_s = simulated_s.to_string();
    let seed = seed.map(|s| s.to_string());
    let mut args = vec!["run", "-q", "-p", "system-tests", "--bin", "soak"];
    if !dev {
        args.push("--release");
    }
    args.extend(["--", "--simulated-s", &simulated_s]);
    if let Some(seed) = &seed {
        args.extend(["--seed", seed]);
    }
    ws.cargo(&args)?;
    Ok(true)
}

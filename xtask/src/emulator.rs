//! Running an m7 image under QEMU's mps2-an500 Cortex-M7, with semihosting
//! for its output and exit code and `-icount shift=0` for exact,
//! repeatable instruction counts (one instruction per virtual nanosecond).

use std::{
    io::Read,
    path::Path,
    process::{Command, ExitStatus, Stdio},
    time::{Duration, Instant},
};

use anyhow::{Context, Result, bail};

use crate::prereq::QEMU;

/// What the image printed and how it exited.
pub struct Run {
    /// Its standard output.
    pub stdout: String,
    /// Its exit: semihosting's exit code.
    pub status: ExitStatus,
}

/// Runs `elf`, killing it after `timeout`.
pub fn run(elf: &Path, timeout: Duration) -> Result<Run> {
    let mut child = Command::new(QEMU)
        .args(["-M", "mps2-an500", "-cpu", "cortex-m7", "-nographic"])
        .args(["-semihosting-config", "enable=on,target=native"])
        .args(["-icount", "shift=0", "-kernel"])
        .arg(elf)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()
        .with_context(|| format!("cannot start {QEMU}"))?;
    let mut pipe = child.stdout.take().context("no QEMU output")?;
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        pipe.read_to_string(&mut text).map(|_| text)
    });
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break status;
        }
        if started.elapsed() > timeout {
            // Ours to end: the child we started.
            let _ = child.kill();
            let _ = child.wait();
            bail!("{QEMU} did not finish within {} s", timeout.as_secs());
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let stdout = reader
        .join()
        .map_err(|_| anyhow::anyhow!("QEMU output reader failed"))?
        .context("QEMU output is not text")?;
    Ok(Run { stdout, status })
}

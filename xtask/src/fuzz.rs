//! `cargo xtask fuzz --seconds N`: every cargo-fuzz target in `fuzz/`
//! (`cargo fuzz list`) for N seconds each, on the stable toolchain
//! (`--sanitizer none`: libFuzzer's coverage guidance, no sanitizer; with
//! debug assertions, so that an arithmetic overflow is a crash too), from
//! its seed corpus in `fuzz/corpus/TARGET`. New inputs go to a scratch
//! corpus under the target directory, so the seeds stay as committed.
//! Fails on any crash; libFuzzer leaves the input in `fuzz/artifacts/`.

use std::{fs, path::Path, process::Command, time::Instant};

use anyhow::{Context, Result, bail};

use crate::workspace::Workspace;

/// What one target's run did.
struct Outcome {
    target: String,
    seconds: f64,
    runs: Option<u64>,
    crashed: bool,
}

/// Runs the targets (all, or `only`) for `seconds` each; `Ok(false)` if any crashed.
pub fn run(ws: &Workspace, seconds: u64, only: Option<&str>) -> Result<bool> {
    cargo_fuzz_present(ws)?;
    let mut targets = list(ws)?;
    if let Some(only) = only {
        if !targets.iter().any(|t| t == only) {
            bail!(
                "no fuzz target `{only}`: cargo fuzz list names {}",
                targets.join(", ")
            );
        }
        targets.retain(|t| t == only);
    }
    ws.cargo(&["fuzz", "build", "--sanitizer", "none", "--debug-assertions"])?;
    let logs = ws.target_dir.join("fuzz-logs");
    fs::create_dir_all(&logs).context("cannot make the fuzz log directory")?;
    let mut outcomes = Vec::new();
    for target in &targets {
        let outcome = run_one(ws, target, seconds, &logs)?;
        println!(
            "fuzz {target}: {:.0} s, {} runs, {}",
            outcome.seconds,
            outcome.runs.map_or("?".to_string(), |r| r.to_string()),
            if outcome.crashed {
                "CRASHED"
            } else {
                "no crash"
            }
        );
        outcomes.push(outcome);
    }
    let crashed: Vec<&str> = outcomes
        .iter()
        .filter(|o| o.crashed)
        .map(|o| o.target.as_str())
        .collect();
    if !crashed.is_empty() {
        eprintln!(
            "fuzz: crashes in {} (inputs in fuzz/artifacts/, logs in {})",
            crashed.join(", "),
            logs.display()
        );
    }
    Ok(crashed.is_empty())
}

fn cargo_fuzz_present(ws: &Workspace) -> Result<()> {
    let runs = Command::new(ws.cargo_program())
        .args(["fuzz", "--version"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !runs {
        bail!("cargo-fuzz not found: cargo install cargo-fuzz --locked");
    }
    Ok(())
}

/// The targets `cargo fuzz list` names.
fn list(ws: &Workspace) -> Result<Vec<String>> {
    let output = Command::new(ws.cargo_program())
        .args(["fuzz", "list"])
        .current_dir(&ws.root)
        .output()
        .context("cannot run cargo fuzz list")?;
    if !output.status.success() {
        bail!(
            "cargo fuzz list failed: {}",
            String::from_utf8_lossy(&output.stderr).trim()
        );
    }
    let targets: Vec<String> = String::from_utf8_lossy(&output.stdout)
        .lines()
        .map(|l| l.trim().to_string())
        .filter(|l| !l.is_empty())
        .collect();
    if targets.is_empty() {
        bail!("cargo fuzz list names no target");
    }
    Ok(targets)
}

fn run_one(ws: &Workspace, target: &str, seconds: u64, logs: &Path) -> Result<Outcome> {
    let scratch = ws.target_dir.join("fuzz-corpus").join(target);
    fs::create_dir_all(&scratch).context("cannot make the scratch corpus")?;
    let seeds = ws.root.join("fuzz/corpus").join(target);
    let log_path = logs.join(format!("{target}.log"));
    let log = fs::File::create(&log_path).context("cannot create the fuzz log")?;
    let started = Instant::now();
    let status = Command::new(ws.cargo_program())
        .args([
            "fuzz",
            "run",
            "--sanitizer",
            "none",
            "--debug-assertions",
            target,
        ])
        .arg(&scratch)
        .arg(&seeds)
        .arg("--")
        .arg(format!("-max_total_time={seconds}"))
        .arg("-rss_limit_mb=2048")
        .current_dir(&ws.root)
        .stdout(log.try_clone().context("cannot share the fuzz log")?)
        .stderr(log)
        .status()
        .context("cannot run cargo fuzz run")?;
    let seconds = started.elapsed().as_secs_f64();
    let text = fs::read_to_string(&log_path).unwrap_or_default();
    if !status.success() {
        let tail: Vec<&str> = text.lines().rev().take(30).collect();
        for line in tail.iter().rev() {
            eprintln!("{target}: {line}");
        }
    }
    Ok(Outcome {
        target: target.to_string(),
        seconds,
        runs: runs(&text),
        crashed: !status.success(),
    })
}

/// libFuzzer's closing `Done N runs in S second(s)`.
fn runs(log: &str) -> Option<u64> {
    log.lines()
        .rev()
        .find_map(|l| l.strip_prefix("Done "))
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|n| n.parse().ok())
}

#[cfg(test)]
mod tests {
    #[test]
    fn runs_are_read_from_the_closing_line() {
        let log = "#1 INITED\n#900336\tDONE   cov: 2303\nDone 900336 runs in 61 second(s)\n";
        assert_eq!(super::runs(log), Some(900_336));
        assert_eq!(super::runs("crash-1234\n"), None);
    }
}

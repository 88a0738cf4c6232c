//! `cargo xtask bench`: the whole speed story in one table. The host step
//! and `otosense estimate` by criterion, the whole `otosense estimate`
//! process on a trial with its reference columns, the numpy + pandas peer on the same
//! generated trial (checked against otosense's output, so that the ratio
//! compares equal work), the M7 instruction counts from the QEMU run, and
//! the firmware's flash and RAM, with the machine it ran on.

use std::{
    path::{Path, PathBuf},
    process::Command,
};

use anyhow::{Context, Result, bail};
use serde_json::Value;

use crate::{
    budget,
    firmware::{self, Firmware},
    m7::{self, Report, Variant},
    prereq,
    whole_process::{self, Whole},
    workspace::Workspace,
};

/// Runs the benchmarks and prints the table.
pub fn run(ws: &Workspace) -> Result<bool> {
    let dir = ws.target_dir.join("otosense-bench");
    ws.cargo(&["bench", "-p", "estimator-core", "--bench", "step"])?;
    ws.cargo_with(
        &["bench", "-p", "host", "--bench", "estimate"],
        &[("OTOSENSE_BENCH_DIR", &dir)],
    )?;
    let criterion = ws.target_dir.join("criterion");
    let f32_ns = mean_ns(&criterion.join("step/f32"))?;
    let f64_ns = mean_ns(&criterion.join("step/f64"))?;
    let estimate = criterion.join("estimate/csv_1m_rows");
    let rows_per_s = elements(&estimate)? / (mean_ns(&estimate)? * 1e-9);
    let whole = whole_process::measure(ws, &dir);
    let peer = numpy_peer(ws, &dir);
    let device = device(ws);

    println!();
    println!("machine: {}", machine());
    println!("host step, criterion mean (target < 1 µs):");
    println!("  f32  {f32_ns:>8.1} ns");
    println!("  f64  {f64_ns:>8.1} ns");
    println!(
        "otosense estimate --zero off, 1,000,000-row CSV in and out, criterion (target ≥ 1 M rows/s):"
    );
    println!("  {:>8.3} M rows/s", rows_per_s / 1e6);
    print_whole(&whole);
    match peer {
        Ok(peer) => {
            println!("numpy + pandas peer, same file, read + estimate + write:");
            println!(
                "  {:>8.3} M rows/s   otosense is {:.1}x faster; output check: {}",
                peer.rows_per_s / 1e6,
                rows_per_s / peer.rows_per_s,
                if peer.agrees { "agrees" } else { "DISAGREES" }
            );
        }
        Err(e) => println!("numpy + pandas peer: not run: {e:#}"),
    }
    match device {
        Ok((report, firmware)) => print_device(&report, &firmware),
        Err(e) => println!("Cortex-M7 under QEMU: not run: {e:#}"),
    }
    Ok(true)
}

fn print_whole(whole: &Result<Whole>) {
    match whole {
        Ok(w) => {
            println!(
                "otosense estimate, the whole process (release binary, default settings), 1,000,000-row {}-column trial with its reference columns (target ≥ 1 M rows/s):",
                w.columns
            );
            println!(
                "  {:>8.3} M rows/s   best of {} runs: {:.3} s; load average {} before",
                w.rows_per_s / 1e6,
                whole_process::RUNS,
                w.best_s,
                w.load
            );
        }
        Err(e) => println!("otosense estimate, the whole process: not run: {e:#}"),
    }
}

/// Criterion's mean time per iteration (ns) of the benchmark in `dir`.
fn mean_ns(dir: &Path) -> Result<f64> {
    let v = json(&dir.join("new/estimates.json"))?;
    v["mean"]["point_estimate"]
        .as_f64()
        .with_context(|| format!("{}: no mean", dir.display()))
}

/// The elements per iteration criterion recorded for the benchmark in `dir`.
fn elements(dir: &Path) -> Result<f64> {
    let v = json(&dir.join("new/benchmark.json"))?;
    v["throughput"]["Elements"]
        .as_f64()
        .with_context(|| format!("{}: no element throughput", dir.display()))
}

fn json(path: &Path) -> Result<Value> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))
}

/// The peer's speed and its check against otosense.
struct Peer {
    rows_per_s: f64,
    agrees: bool,
}

/// Runs `bench/numpy_estimate.py` on the generated trial, checking its
/// output against otosense's estimates of it.
fn numpy_peer(ws: &Workspace, dir: &Path) -> Result<Peer> {
    let python = Command::new("python3").arg("--version").output();
    if !python.is_ok_and(|o| o.status.success()) {
        bail!(
            "python3 not found: install python3 (Debian's python3), then pip install numpy pandas"
        );
    }
    for module in ["numpy", "pandas"] {
        let found = Command::new("python3")
            .args(["-c", &format!("import {module}")])
            .output()
            .is_ok_and(|o| o.status.success());
        if !found {
            bail!("python3 has no {module}: pip install {module}");
        }
    }
    let script = ws.root.join("bench/numpy_estimate.py");
    let out: PathBuf = dir.join("numpy-estimates.csv");
    let output = Command::new("python3")
        .arg(&script)
        .arg("--calibration")
        .arg(ws.root.join("data/sample/calibration.toml"))
        .arg("--input")
        .arg(dir.join("trial-1m.csv"))
        .arg("-o")
        .arg(&out)
        .arg("--check")
        .arg(dir.join("otosense-estimates.csv"))
        .output()
        .context("cannot run python3")?;
    let stdout = String::from_utf8_lossy(&output.stdout);
    print!("{stdout}");
    let rows_per_s = stdout.lines().find_map(|l| {
        l.strip_suffix(" rows/s")?
            .rsplit(' ')
            .next()?
            .parse::<f64>()
            .ok()
    });
    match rows_per_s {
        Some(rows_per_s) => Ok(Peer {
            rows_per_s,
            agrees: output.status.success(),
        }),
        None => bail!(
            "numpy_estimate.py failed: {}",
            String::from_utf8_lossy(&output.stderr).trim()
        ),
    }
}

/// The M7 figures from the QEMU run and the firmware's sizes.
fn device(ws: &Workspace) -> Result<(Report, Firmware)> {
    prereq::qemu()?;
    prereq::device_target(ws)?;
    let (report, _) = m7::run(ws, Variant::Core)?;
    Ok((report, firmware::measure(ws)?))
}

fn print_device(r: &Report, firmware: &Firmware) {
    let count = |name: &str| r.counts.get(name).map_or("-".to_string(), u64::to_string);
    let stack = |name: &str| r.stack_of(name).map_or("-".to_string(), |b| b.to_string());
    println!("Cortex-M7 under QEMU (mps2-an500, -icount shift=0), instructions:");
    println!(
        "  step     {:>7} typical ({}), {} worst (limit {})",
        count("step_typical"),
        r.typical,
        count("step_worst"),
        budget::STEP_INSNS
    );
    println!(
        "  validate {:>7}   upload (decode in place + Estimator::load) {}   encode one frame {}",
        count("validate"),
        count("upload"),
        count("encode")
    );
    println!(
        "  stack: step {} B, encode {} B, validate {} B (limit {} B), upload {} B, first upload {} B (limit {} B), boot {} B (limit {} B)",
        stack("step"),
        stack("encode"),
        stack("validate"),
        budget::STACK_BYTES,
        stack("upload"),
        stack("upload_first"),
        budget::UPLOAD_STACK_BYTES,
        stack("boot"),
        budget::BOOT_STACK_BYTES
    );
    match firmware {
        Firmware::Measured { sizes, .. } => println!(
            "firmware: flash {} B (limit {}), static RAM {} B (limit {}), reserved stack {} B, heap {} B",
            sizes.flash,
            budget::FLASH_BYTES,
            sizes.static_ram,
            budget::STATIC_RAM_BYTES,
            sizes.stack_reserved,
            sizes.heap_reserved
        ),
        Firmware::Missing(why) => println!("firmware: flash and static RAM not measured: {why}"),
    }
}

/// CPU model and core count, from /proc/cpuinfo.
fn machine() -> String {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let model = info
        .lines()
        .find_map(|l| {
            l.strip_prefix("model name")?
                .split_once(':')
                .map(|(_, m)| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!("{model}, {cores} cores")
}

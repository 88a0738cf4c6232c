//! The whole `otosense estimate` process as a user runs it: the release
//! binary as a child process, default settings (ambient zeroing on), on a
//! 1,000,000-row trial that carries its reference columns as a lab's
//! recordings do (the sample's `rot_1`, F/T and tracking included), timed
//! from spawn to exit. The criterion line measures `estimate` in-process,
//! with `--zero off`, on the estimate's columns alone.

use std::{
    io::{BufWriter, Read, Write},
    path::{Path, PathBuf},
    process::Command,
    time::Instant,
};

use anyhow::{Context, Result, bail};

use crate::workspace::Workspace;

/// Rows of the generated trial.
const ROWS: usize = 1_000_000;
/// Runs timed; the best is reported, the one least disturbed by the machine.
pub const RUNS: usize = 5;
/// The trial whose rows are repeated: a rotation, with every reference column.
const SAMPLE: &str = "data/sample/rot_1.csv.gz";

/// What the runs measured.
pub struct Whole {
    /// Columns of the trial.
    pub columns: usize,
    /// Rows per second of the best run.
    pub rows_per_s: f64,
    /// The best run's wall time.
    pub best_s: f64,
    /// The 1-minute load average before the runs.
    pub load: String,
}

/// Builds the release binary, writes the trial (once, into `dir`) and
/// times `RUNS` runs of `otosense estimate` on it.
pub fn measure(ws: &Workspace, dir: &Path) -> Result<Whole> {
    ws.cargo(&["build", "--release", "-p", "host", "--bin", "otosense"])?;
    let binary = ws.target_dir.join("release").join("otosense");
    std::fs::create_dir_all(dir).with_context(|| format!("cannot make {}", dir.display()))?;
    let trial = dir.join("trial-1m-references.csv");
    let columns = if trial.exists() {
        header_width(&trial)?
    } else {
        generate(&ws.root.join(SAMPLE), &trial)?
    };
    let output: PathBuf = dir.join("otosense-estimates-references.csv");
    let load = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|l| l.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "unknown".into());
    let mut best_s = f64::INFINITY;
    for _ in 0..RUNS {
        let started = Instant::now();
        let run = Command::new(&binary)
            .arg("estimate")
            .arg("--calibration")
            .arg(ws.root.join("data/sample/calibration.toml"))
            .arg("--input")
            .arg(&trial)
            .arg("-o")
            .arg(&output)
            .output()
            .with_context(|| format!("cannot run {}", binary.display()))?;
        let elapsed = started.elapsed().as_secs_f64();
        let stderr = String::from_utf8_lossy(&run.stderr);
        if !run.status.success() {
            bail!("otosense estimate failed: {}", stderr.trim());
        }
        if !stderr.contains(&format!("estimate: {ROWS} rows")) {
            bail!(
                "otosense estimate did not estimate {ROWS} rows: {}",
                stderr.trim()
            );
        }
        best_s = best_s.min(elapsed);
    }
    Ok(Whole {
        columns,
        rows_per_s: ROWS as f64 / best_s,
        best_s,
        load,
    })
}

/// Writes `SAMPLE`'s rows, repeated to `ROWS` with `t_s` going on at
/// 100 Hz, to `path`; returns the number of columns.
fn generate(sample: &Path, path: &Path) -> Result<usize> {
    let mut text = String::new();
    let file =
        std::fs::File::open(sample).with_context(|| format!("cannot open {}", sample.display()))?;
    flate2::read::GzDecoder::new(file)
        .read_to_string(&mut text)
        .with_context(|| format!("cannot read {}", sample.display()))?;
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header = lines.next().context("the sample has no header")?;
    if !header.starts_with("t_s,") {
        bail!("{}: t_s is not the first column", sample.display());
    }
    // Each row without its t_s.
    let rows: Vec<&str> = lines
        .filter_map(|l| l.split_once(','))
        .map(|(_, r)| r)
        .collect();
    if rows.is_empty() {
        bail!("{}: no rows", sample.display());
    }
    let tmp = path.with_extension("partial");
    let mut out = BufWriter::new(
        std::fs::File::create(&tmp).with_context(|| format!("cannot write {}", tmp.display()))?,
    );
    writeln!(out, "{header}")?;
    for (k, row) in rows.iter().cycle().take(ROWS).enumerate() {
        writeln!(out, "{}.{:02},{row}", k / 100, k % 100)?;
    }
    out.flush()?;
    drop(out);
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(header.split(',').count())
}

/// The number of columns of `path`'s header.
fn header_width(path: &Path) -> Result<usize> {
    let mut head = vec![0; 4096];
    let n = std::fs::File::open(path)
        .and_then(|mut f| f.read(&mut head))
        .with_context(|| format!("cannot read {}", path.display()))?;
    let head = head.get(..n).unwrap_or_default();
    let line = head.split(|&b| b == b'\n').next().unwrap_or_default();
    Ok(line.split(|&b| b == b',').count())
}

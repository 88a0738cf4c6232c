//! `otosense estimate --zero off` end to end, CSV in and CSV out, on a
//! 1,000,000-row trial: `data/sample/trans_1.csv.gz`'s volumes and
//! pressures tiled with increasing `t_s` (100 Hz), written once. Throughput
//! in rows. Target: at least 1 M rows/s on a 2-core machine.
//!
//! `OTOSENSE_BENCH_DIR=DIR` keeps the generated trial as `DIR/trial-1m.csv`
//! (made there if missing) and otosense's estimates of it as
//! `DIR/otosense-estimates.csv`, so that `cargo xtask bench` runs the numpy
//! + pandas peer on the very same file and checks it against these.

use std::{
    io::{BufWriter, Read, Write},
    path::{Path, PathBuf},
    time::Duration,
};

use criterion::{Criterion, SamplingMode, Throughput, criterion_group, criterion_main};
use otosense::cmd::estimate::{Zero, run};

const ROWS: usize = 1_000_000;
/// The columns `estimate` reads (INTERFACES.md §3.3), without references.
const COLUMNS: [&str; 13] = [
    "t_s", "v1_ul", "v2_ul", "v3_ul", "v4_ul", "v5_ul", "v6_ul", "p1_kpa", "p2_kpa", "p3_kpa",
    "p4_kpa", "p5_kpa", "p6_kpa",
];

fn sample(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../data/sample")
        .join(name)
}

/// Writes the tiled trial to `path`.
fn generate(path: &Path) -> std::io::Result<()> {
    let mut text = String::new();
    let file = std::fs::File::open(sample("trans_1.csv.gz"))?;
    flate2::read::GzDecoder::new(file).read_to_string(&mut text)?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let index: Vec<usize> = COLUMNS[1..]
        .iter()
        .map(|c| {
            header
                .iter()
                .position(|h| h == c)
                .expect("trans_1 has the trial columns")
        })
        .collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let mut out = BufWriter::new(std::fs::File::create(path)?);
    writeln!(out, "{}", COLUMNS.join(","))?;
    for (k, row) in rows.iter().cycle().take(ROWS).enumerate() {
        write!(out, "{}.{:02}", k / 100, k % 100)?;
        for &i in &index {
            write!(out, ",{}", row[i])?;
        }
        writeln!(out)?;
    }
    out.flush()
}

fn estimate(c: &mut Criterion) {
    let temporary = tempfile::tempdir().expect("a temporary directory");
    let dir = std::env::var_os("OTOSENSE_BENCH_DIR")
        .map_or(temporary.path().to_path_buf(), PathBuf::from);
    std::fs::create_dir_all(&dir).expect("cannot make the bench directory");
    let trial = dir.join("trial-1m.csv");
    if !trial.exists() {
        generate(&trial).expect("cannot write the generated trial");
    }
    let calibration = sample("calibration.toml");
    let output = dir.join("otosense-estimates.csv");
    let settings = estimator_core::Settings::default();
    let summary = run(&calibration, &trial, &output, &settings, Zero::Off).expect("estimate runs");
    assert_eq!(summary.rows, ROWS as u64);

    let mut group = c.benchmark_group("estimate");
    group
        .throughput(Throughput::Elements(ROWS as u64))
        .sampling_mode(SamplingMode::Flat)
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(8));
    group.bench_function("csv_1m_rows", |b| {
        b.iter(|| run(&calibration, &trial, &output, &settings, Zero::Off).expect("estimate runs"))
    });
    group.finish();
}

criterion_group!(benches, estimate);
criterion_main!(benches);

//! The trial and recording CSV readers, plain and gzip: `Table::read`
//! (calibrate, evaluate, plot) and `estimate` on any bytes. Either reads
//! them or refuses them as bad input; `estimate`'s output has a row per
//! row it counted.
#![no_main]

use std::{io::Write, path::Path};

use estimator_core::Settings;
use libfuzzer_sys::fuzz_target;
use otosense::{
    cmd::estimate::{Zero, estimate},
    error::Error,
    table::Table,
};

fuzz_target!(|data: &[u8]| {
    let Some((&mode, body)) = data.split_first() else {
        return;
    };
    let bytes = if mode & 1 == 1 {
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        e.write_all(body).expect("in memory");
        e.finish().expect("in memory")
    } else {
        body.to_vec()
    };
    let dir = tempfile::tempdir().expect("a temporary directory");
    let trial = dir.path().join("trial.csv");
    std::fs::write(&trial, &bytes).expect("written");
    let bad_input = |e: &Error| matches!(e, Error::Input { .. });
    match Table::read(&trial) {
        Ok(table) => {
            for row in 0..table.len() {
                for field in 0..table.header.len() {
                    let _ = table.cell(row, field);
                }
            }
        }
        Err(e) => assert!(bad_input(&e), "{e}"),
    }
    let calibration = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/sample/calibration.toml");
    let out = dir.path().join("estimates.csv");
    let zero = if mode & 2 == 2 { Zero::Auto } else { Zero::Off };
    match estimate(&calibration, &trial, &out, &Settings::default(), zero) {
        Ok(summary) => {
            let text = std::fs::read(&out).expect("the estimates were written");
            let lines = text.iter().filter(|&&b| b == b'\n').count() as u64;
            assert_eq!(lines, summary.rows + 1);
        }
        Err(e) => {
            assert!(bad_input(&e), "{e}");
            assert!(!out.exists(), "no estimates are left after bad input");
        }
    }
});

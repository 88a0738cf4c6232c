//! The rig side of `otosense`: the monitor's session, recordings and
//! dashboard, and the commands that talk to a device (over a real
//! pseudo-terminal), flash it, or plot what it recorded.

mod dashboard;
mod fake;
mod flash;
mod monitor;
mod plot;
mod recordings;
mod session;
mod settings;
mod upload;

use std::{
    path::Path,
    process::{Command, Output},
};

/// The `otosense` binary under test.
pub fn otosense() -> Command {
    Command::new(env!("CARGO_BIN_EXE_otosense"))
}

/// stderr of a finished command, as text.
pub fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// A CSV file's header and rows, every row parsed (the file must be whole).
pub fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read(path).expect("csv readable");
    assert!(
        text.is_empty() || text.ends_with(b"\n"),
        "{} ends in a cut line",
        path.display()
    );
    let mut reader = csv::Reader::from_path(path).expect("csv opens");
    let header = reader
        .headers()
        .expect("header")
        .iter()
        .map(String::from)
        .collect();
    let rows = reader
        .records()
        .map(|r| {
            r.expect("every row parses")
                .iter()
                .map(String::from)
                .collect()
        })
        .collect();
    (header, rows)
}

/// The value of `column` in `row`.
pub fn cell<'a>(header: &[String], row: &'a [String], column: &str) -> &'a str {
    let i = header
        .iter()
        .position(|h| h == column)
        .unwrap_or_else(|| panic!("no column {column}"));
    &row[i]
}

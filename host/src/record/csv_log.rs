//! `monitor --log`: the estimates file (docs/interfaces.md, "Estimates")
//! with the frame's `seq` and the raw volumes and pressures, `t_s` in
//! device time.
//! The shared columns are written by [`crate::estimates`], so a live log and
//! an offline `estimate` of the same samples read alike.

use std::{
    fs::File,
    io::{BufWriter, Write},
    path::{Path, PathBuf},
};

use protocol::{EstimateFrame, MAX_ACTUATORS};

use crate::{
    error::{Error, Result},
    estimates::{self, push_fixed},
};

/// Device time is whole microseconds.
const TIME_DECIMALS: u32 = 6;

/// Appends a raw reading exactly as the device had it: the shortest text
/// that reads back as the same `f32`, so that `estimate` on the log
/// reproduces the device's estimate and alarm bit for bit; empty if unknown.
fn push_exact(out: &mut Vec<u8>, x: f32) {
    if x.is_finite() {
        // Writing into a Vec cannot fail.
        let _ = write!(out, "{x}");
    }
}

/// The live estimates log. The header waits for the actuator count (from
/// the device's `Hello` or its first frame); every row has that many
/// actuator columns, padded with empty cells if a frame brings fewer.
pub struct CsvLog {
    out: BufWriter<File>,
    path: PathBuf,
    actuators: Option<usize>,
    line: Vec<u8>,
}

impl CsvLog {
    /// Creates (truncates) the file at `path`.
    pub fn create(path: &Path) -> Result<Self> {
        let file = File::create(path).map_err(|e| Error::io(path, e))?;
        Ok(Self {
            out: BufWriter::with_capacity(1 << 16, file),
            path: path.to_path_buf(),
            actuators: None,
            line: Vec::with_capacity(512),
        })
    }

    /// Fixes the actuator count and writes the header, unless already done.
    pub fn set_actuators(&mut self, n: usize) -> Result<()> {
        if self.actuators.is_some() {
            return Ok(());
        }
        let n = n.min(MAX_ACTUATORS);
        self.actuators = Some(n);
        let mut columns = vec!["seq".to_string(), "t_s".to_string()];
        columns.extend((1..=n).map(|i| format!("v{i}_ul")));
        columns.extend((1..=n).map(|i| format!("p{i}_kpa")));
        columns.extend(estimates::header_columns(n));
        let header = columns.join(",") + "\n";
        self.out
            .write_all(header.as_bytes())
            .map_err(|e| Error::io(&self.path, e))
    }

    /// Appends one frame's row (buffered: see [`CsvLog::flush`]).
    pub fn write(&mut self, frame: &EstimateFrame) -> Result<()> {
        self.set_actuators(frame.forces_mn.len())?;
        let n = self.actuators.unwrap_or(0);
        let cell = |values: &[f32], i: usize| values.get(i).copied().unwrap_or(f32::NAN);
        let line = &mut self.line;
        line.clear();
        line.extend_from_slice(itoa::Buffer::new().format(frame.seq).as_bytes());
        line.push(b',');
        push_fixed(line, frame.t_us as f64 / 1e6, TIME_DECIMALS);
        for i in 0..n {
            line.push(b',');
            push_exact(line, cell(&frame.volumes_ul, i));
        }
        for i in 0..n {
            line.push(b',');
            push_exact(line, cell(&frame.pressures_kpa, i));
        }
        estimates::push_row(line, frame, n);
        line.push(b'\n');
        self.out
            .write_all(line)
            .map_err(|e| Error::io(&self.path, e))
    }

    /// Hands everything written so far to the operating system, so that
    /// the file is complete up to here whatever happens to this process.
    pub fn flush(&mut self) -> Result<()> {
        self.out.flush().map_err(|e| Error::io(&self.path, e))
    }
}

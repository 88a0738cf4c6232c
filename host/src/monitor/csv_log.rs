//! `monitor --log`: the estimates file of INTERFACES.md §3.4 with the
//! frame's `seq` and the raw volumes and pressures, `t_s` in device time.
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
    estimates::{self, Row, push_fixed},
};

/// Decimals of the raw readings: those of the trial files (§3.3).
const VOLUME_DECIMALS: u32 = 3;
const PRESSURE_DECIMALS: u32 = 4;
/// Device time is whole microseconds.
const TIME_DECIMALS: u32 = 6;

impl<'a> From<&'a EstimateFrame> for Row<'a> {
    fn from(f: &'a EstimateFrame) -> Self {
        let (w, d) = (&f.wrench, &f.deflection);
        Self {
            contact: f.contact,
            forces_mn: &f.forces_mn,
            wrench: [w.fx_mn, w.fy_mn, w.tx_nmm, w.ty_nmm],
            deflection: [d.dx_mm, d.dy_mm, d.thx_rad, d.thy_rad],
            tip_mm: f.tip_mm,
            alarm: f.alarm,
            status: f.status,
        }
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
        let padded = |values: &[f32]| {
            let mut out = [f32::NAN; MAX_ACTUATORS];
            for (o, v) in out.iter_mut().zip(values) {
                *o = *v;
            }
            out
        };
        let (volumes, pressures, forces) = (
            padded(&frame.volumes_ul),
            padded(&frame.pressures_kpa),
            padded(&frame.forces_mn),
        );
        let line = &mut self.line;
        line.clear();
        line.extend_from_slice(itoa::Buffer::new().format(frame.seq).as_bytes());
        line.push(b',');
        push_fixed(line, frame.t_us as f64 / 1e6, TIME_DECIMALS);
        for &v in &volumes[..n] {
            line.push(b',');
            push_fixed(line, f64::from(v), VOLUME_DECIMALS);
        }
        for &p in &pressures[..n] {
            line.push(b',');
            push_fixed(line, f64::from(p), PRESSURE_DECIMALS);
        }
        let row = Row {
            forces_mn: &forces[..n],
            ..Row::from(frame)
        };
        estimates::push_row(line, &row);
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

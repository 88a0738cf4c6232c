//! `otosense estimate`: a trial in, one estimate per row out (docs/interfaces.md,
//! "Trial" → "Estimates").
//!
//! The file is read whole and cut into chunks at line ends; chunks are
//! parsed, estimated and formatted in parallel and written in order. The
//! alarm column is the device's rule and latch ([`AlarmLatch`]) with the
//! given settings, applied row by row as the chunks are written, so that a
//! recording of the device replays to the device's alarm frame for frame;
//! a recording's `status` column (the monitor's log) brings the device
//! faults it saw into the rule, as they were on the device.

use std::{io::Write, path::Path, time::Instant};

use estimator_core::{
    AlarmLatch, Estimator, MAX_ACTUATORS, Reading, Settings,
    plausibility::{self, Plausibility},
    zeroing::AmbientZeroing,
};
use protocol::{
    EstimateFrame,
    status::{Fault, parse_status_names},
};
use rayon::prelude::*;

use crate::{
    calibration_file,
    error::{Error, Result},
    estimates,
    progress::Progress,
    table::{Header, malformed, parse_cell, read_input, split_header},
};

/// How ambient pressure is found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Zero {
    /// From the trial's leading zero-volume samples, where it has them.
    Auto,
    /// As calibrated.
    Off,
}

/// What one run did, for the summary line.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Rows estimated.
    pub rows: u64,
    /// Rows whose status is not `ok`.
    pub faults: u64,
    /// Rows with the alarm raised.
    pub alarms: u64,
    /// Rows at the start used for ambient zeroing.
    pub zeroed: u64,
}

/// Column indices of a trial.
struct Columns {
    t: usize,
    v: [usize; MAX_ACTUATORS],
    p: [usize; MAX_ACTUATORS],
    /// A recording's device status, if it has one.
    status: Option<usize>,
    n: usize,
    width: usize,
}

impl Columns {
    fn find(header: &Header, n: usize) -> Result<Self> {
        let mut v = [0; MAX_ACTUATORS];
        let mut p = [0; MAX_ACTUATORS];
        for i in 0..n {
            v[i] = header.require(&format!("v{}_ul", i + 1))?;
            p[i] = header.require(&format!("p{}_kpa", i + 1))?;
        }
        Ok(Self {
            t: header.require("t_s")?,
            v,
            p,
            status: header.find("status"),
            n,
            width: header.len(),
        })
    }
}

/// Where each cell of a data line ends (the comma after it, or the line's
/// end). Trial files are plain numbers (docs/interfaces.md "Files": no units, nothing
/// to quote), so cutting at commas is exact and several times cheaper than
/// a general CSV reader; a quoted cell reads as a malformed number and is
/// reported as one.
fn cut(line: &[u8], ends: &mut Vec<usize>) {
    ends.clear();
    ends.extend(memchr::memchr_iter(b',', line));
    ends.push(line.len());
}

/// Cell `i` of a line cut by [`cut`].
fn field<'a>(bytes: &'a [u8], ends: &[usize], i: usize) -> &'a [u8] {
    let start = match i.checked_sub(1) {
        Some(before) => ends.get(before).map_or(0, |e| e + 1),
        None => 0,
    };
    bytes
        .get(start..ends.get(i).copied().unwrap_or(start))
        .unwrap_or_default()
}

/// One row of a trial: the reading, and the device faults a recording's
/// `status` cell names (and any status bit this version does not know).
struct Row {
    reading: Reading<f32>,
    recorded: Fault,
}

/// Parses one row cut by [`cut`]; `line` is only for errors.
fn parse_row(
    bytes: &[u8],
    ends: &[usize],
    cols: &Columns,
    header: &Header,
    path: &Path,
    line: u64,
) -> Result<Row> {
    if ends.len() != cols.width {
        let message = format!(
            "row has {} fields, the header has {}",
            ends.len(),
            cols.width
        );
        return Err(Error::input(path, Some(line), None, message));
    }
    let cell = |i: usize| {
        let text = field(bytes, ends, i);
        parse_cell::<f32>(text).map_err(|_| malformed(path, line, i, header, text))
    };
    if cell(cols.t)?.is_none() {
        let message = "empty cell in column 't_s'";
        return Err(Error::input(
            path,
            Some(line),
            Some(cols.t as u64 + 1),
            message,
        ));
    }
    let mut reading = Reading::default();
    for i in 0..cols.n {
        reading.volumes_ul[i] = cell(cols.v[i])?.unwrap_or(f32::NAN);
        reading.pressures_kpa[i] = cell(cols.p[i])?.unwrap_or(f32::NAN);
    }
    let recorded = match cols.status {
        Some(i) => {
            let text = field(bytes, ends, i);
            let word = std::str::from_utf8(text)
                .ok()
                .and_then(parse_status_names)
                .ok_or_else(|| {
                    let message = format!(
                        "'{}' is not a status (ok, or flags joined by ';')",
                        String::from_utf8_lossy(text)
                    );
                    Error::input(path, Some(line), Some(i as u64 + 1), message)
                })?;
            // The estimator's own flags are computed anew; keep the rest.
            let estimator = u32::from(estimator_core::Status::all().bits());
            Fault::from_bits_retain(word & !estimator)
        }
        None => Fault::empty(),
    };
    Ok(Row { reading, recorded })
}

/// The data lines of `chunk` with their 1-based line numbers within it,
/// without line endings; blank lines are skipped.
fn lines(chunk: &[u8]) -> impl Iterator<Item = (u64, &[u8])> {
    let ends = memchr::memchr_iter(b'\n', chunk).chain(std::iter::once(chunk.len()));
    let mut start = 0;
    ends.enumerate().filter_map(move |(k, end)| {
        let line = chunk.get(start..end).unwrap_or_default();
        start = end + 1;
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        (!line.trim_ascii().is_empty()).then_some((k as u64 + 1, line))
    })
}

/// Runs `estimate` with the device's `settings`.
pub fn run(
    calibration: &Path,
    input: &Path,
    output: &Path,
    settings: &Settings<f32>,
    zero: Zero,
) -> Result<Summary> {
    let started = Instant::now();
    let mut estimator = load_estimator(calibration)?;
    let data = read_input(input)?;
    let trial = Trial::parse(input, &data, estimator.len())?;
    let zeroed = match zero {
        Zero::Auto => trial.zero_ambient(&mut estimator)?,
        Zero::Off => 0,
    };
    let summary = Summary {
        zeroed,
        ..trial.estimate_into(output, &estimator, settings)?
    };
    eprintln!(
        "estimate: {} rows, {} faults, {} alarms, {} rows zeroed, {:.2} s",
        summary.rows,
        summary.faults,
        summary.alarms,
        summary.zeroed,
        started.elapsed().as_secs_f64()
    );
    Ok(summary)
}

/// The calibration as the device uses it (in `f32`).
fn load_estimator(calibration: &Path) -> Result<Estimator<f32>> {
    let reference = calibration_file::read(calibration)?;
    Estimator::<f32>::new(reference.calibration().cast()).map_err(|e| {
        Error::input(
            calibration,
            None,
            None,
            format!("invalid calibration in single precision: {e}"),
        )
    })
}

/// A trial read whole: its header, columns and data lines.
struct Trial<'a> {
    path: &'a Path,
    data: &'a [u8],
    head: &'a [u8],
    body: &'a [u8],
    header: Header,
    cols: Columns,
}

impl<'a> Trial<'a> {
    fn parse(path: &'a Path, data: &'a [u8], n: usize) -> Result<Self> {
        let (head, body) = split_header(data);
        let header = Header::parse(path, head)?;
        let cols = Columns::find(&header, n)?;
        if body.iter().all(|b| b.is_ascii_whitespace()) {
            return Err(Error::input(
                path,
                Some(2),
                None,
                "no data rows after the header",
            ));
        }
        Ok(Self {
            path,
            data,
            head,
            body,
            header,
            cols,
        })
    }

    /// Takes ambient from the leading zero-volume rows; returns how many.
    fn zero_ambient(&self, estimator: &mut Estimator<f32>) -> Result<u64> {
        let mut zeroing = AmbientZeroing::default();
        let mut ends = Vec::new();
        let mut zeroed = 0;
        for (k, line) in lines(self.body) {
            cut(line, &mut ends);
            let row = parse_row(line, &ends, &self.cols, &self.header, self.path, 1 + k)?;
            if !zeroing.push(estimator.calibration(), &row.reading) {
                break;
            }
            zeroed += 1;
        }
        let ambient = zeroing.ambient_kpa(estimator.calibration());
        estimator.set_ambient_kpa(&ambient);
        Ok(zeroed)
    }

    /// The estimates file's header line.
    fn header_line(&self) -> String {
        let t = self.header.names().get(self.cols.t).cloned();
        let mut line = t.unwrap_or_default();
        for c in estimates::header_columns(self.cols.n) {
            line.push(',');
            line.push_str(&c);
        }
        line.push('\n');
        line
    }

    /// Estimates every row into `output`: chunks in parallel, written and
    /// latched in order.
    fn estimate_into(
        &self,
        output: &Path,
        estimator: &Estimator<f32>,
        settings: &Settings<f32>,
    ) -> Result<Summary> {
        let chunks = split_lines(self.body, (self.body.len() / 64).max(1 << 18));
        let progress = Progress::new("estimate", chunks.len() as u64);
        let header_line = self.header_line();
        // Written beside the output and renamed at the end: bad input found
        // half-way leaves no half-written file, and an earlier one stands.
        let dir = output.parent().filter(|d| !d.as_os_str().is_empty());
        let tmp = tempfile::NamedTempFile::new_in(dir.unwrap_or(Path::new(".")))
            .map_err(|e| Error::io(output, e))?;
        let (tx, rx) = std::sync::mpsc::channel();
        let totals = std::thread::scope(|scope| {
            // The writer puts chunks out in order while later ones are estimated.
            let writer = scope.spawn(|| {
                let mut out = Output::new(tmp.as_file(), output, *settings);
                out.write(header_line.as_bytes())?;
                out.write_in_order(rx)
            });
            chunks
                .par_iter()
                .enumerate()
                .for_each_with(tx, |tx, (i, &(offset, chunk))| {
                    let lead = lead_in(self.body, offset, plausibility::HISTORY);
                    let out = self
                        .estimate_chunk(lead, chunk, estimator, settings)
                        .map_err(|e| relocate(e, self.data, self.head.len() + 1 + offset));
                    progress.inc();
                    // A writer that stopped at an error needs no more chunks.
                    let _ = tx.send((i, out));
                });
            writer
                .join()
                .unwrap_or_else(|_| Err(Error::Device("the output writer stopped".into())))
        })?;
        progress.finish();
        tmp.persist(output)
            .map_err(|e| Error::io(output, e.error))?;
        Ok(totals)
    }

    /// Estimates `chunk`'s rows, after `lead`, the rows before it that the
    /// plausibility flags depend on (already checked, in the chunk before).
    fn estimate_chunk(
        &self,
        lead: &[u8],
        chunk: &[u8],
        estimator: &Estimator<f32>,
        settings: &Settings<f32>,
    ) -> Result<Chunk> {
        let cols = &self.cols;
        let mut out = Vec::with_capacity(chunk.len() * 3);
        let mut verdicts = Vec::new();
        let mut ends = Vec::with_capacity(cols.width);
        let mut plausibility = Plausibility::default();
        for (line, bytes) in lines(lead) {
            cut(bytes, &mut ends);
            if let Ok(row) = parse_row(bytes, &ends, cols, &self.header, self.path, line) {
                plausibility.check(estimator, &row.reading);
            }
        }
        // Lines within the chunk are 1-based; `relocate` adds what precedes it.
        for (line, bytes) in lines(chunk) {
            cut(bytes, &mut ends);
            let row = parse_row(bytes, &ends, cols, &self.header, self.path, line)?;
            let mut e = estimator.step(settings, &row.reading);
            e.flag(plausibility.check(estimator, &row.reading));
            // The alarm is latched by the writer, in order.
            let frame = EstimateFrame::of_estimate(&row.reading, &e, cols.n, row.recorded, false);
            out.extend_from_slice(field(bytes, &ends, cols.t).trim_ascii());
            let alarm_at = estimates::push_row(&mut out, &frame, cols.n);
            out.push(b'\n');
            verdicts.push(Verdict {
                alarm_at,
                unsafe_or_untrusted: e.alarm || !row.recorded.is_empty(),
                tip_mm: e.tip_mm,
                faulty: frame.status != 0,
            });
        }
        Ok(Chunk { out, verdicts })
    }
}

/// What the latch needs of one row, and where its alarm cell is.
struct Verdict {
    alarm_at: usize,
    unsafe_or_untrusted: bool,
    tip_mm: f32,
    faulty: bool,
}

/// One chunk's estimates file rows, the alarm cells still to latch.
struct Chunk {
    out: Vec<u8>,
    verdicts: Vec<Verdict>,
}

/// The estimates file being written, with the alarm latch across rows.
struct Output<'a> {
    out: std::io::BufWriter<&'a std::fs::File>,
    path: &'a Path,
    latch: AlarmLatch,
    settings: Settings<f32>,
    totals: Summary,
}

impl<'a> Output<'a> {
    fn new(file: &'a std::fs::File, path: &'a Path, settings: Settings<f32>) -> Self {
        Self {
            out: std::io::BufWriter::with_capacity(1 << 20, file),
            path,
            latch: AlarmLatch::default(),
            settings,
            totals: Summary::default(),
        }
    }

    fn write(&mut self, bytes: &[u8]) -> Result<()> {
        self.out
            .write_all(bytes)
            .map_err(|e| Error::io(self.path, e))
    }

    /// Latches and writes each chunk as its turn comes, holding back those
    /// that finish early; returns the rows' totals.
    fn write_in_order(
        mut self,
        chunks: std::sync::mpsc::Receiver<(usize, Result<Chunk>)>,
    ) -> Result<Summary> {
        let mut waiting = std::collections::BTreeMap::new();
        let mut next = 0;
        for (i, chunk) in chunks {
            waiting.insert(i, chunk);
            while let Some(chunk) = waiting.remove(&next) {
                let mut chunk = chunk?;
                self.latch_alarms(&mut chunk);
                self.write(&chunk.out)?;
                next += 1;
            }
        }
        self.out.flush().map_err(|e| Error::io(self.path, e))?;
        Ok(self.totals)
    }

    /// The device's latch over the chunk's rows, in order.
    fn latch_alarms(&mut self, chunk: &mut Chunk) {
        for v in &chunk.verdicts {
            let alarm = self
                .latch
                .update(v.unsafe_or_untrusted, v.tip_mm, &self.settings);
            if let Some(cell) = chunk.out.get_mut(v.alarm_at) {
                *cell = if alarm { b'1' } else { b'0' };
            }
            self.totals.rows += 1;
            self.totals.faults += u64::from(v.faulty);
            self.totals.alarms += u64::from(alarm);
        }
    }
}

/// The last `n` lines of `body` before `offset` (a line start).
fn lead_in(body: &[u8], offset: usize, n: usize) -> &[u8] {
    let before = body.get(..offset).unwrap_or_default();
    // The newline ending the line before `offset` is the first one found.
    let start = memchr::memrchr_iter(b'\n', before)
        .nth(n)
        .map_or(0, |i| i + 1);
    before.get(start..).unwrap_or_default()
}

/// Cuts `body` into pieces of about `target` bytes that end at line ends,
/// each with its byte offset.
fn split_lines(body: &[u8], target: usize) -> Vec<(usize, &[u8])> {
    let mut chunks = Vec::new();
    let mut start = 0;
    while start < body.len() {
        let end = match body
            .get(start + target..)
            .and_then(|rest| memchr::memchr(b'\n', rest))
        {
            Some(i) => start + target + i + 1,
            None => body.len(),
        };
        chunks.push((start, &body[start..end]));
        start = end;
    }
    chunks
}

/// Gives an error found in a chunk its line in the whole file.
fn relocate(e: Error, data: &[u8], chunk_offset: usize) -> Error {
    match e {
        Error::Input {
            path,
            line: Some(l),
            column,
            message,
        } => {
            let before = memchr::memchr_iter(b'\n', &data[..chunk_offset.min(data.len())]).count();
            Error::Input {
                path,
                line: Some(l + before as u64),
                column,
                message,
            }
        }
        other => other,
    }
}

//! `otosense estimate`: a trial in, one estimate per row out (§3.3 → §3.4).
//!
//! The file is read whole and cut into chunks at line ends; chunks are
//! parsed, estimated and formatted in parallel and written in order.

use std::{io::Write, path::Path, time::Instant};

use estimator_core::{Estimator, MAX_ACTUATORS, Reading, Settings, zeroing::AmbientZeroing};
use rayon::prelude::*;

use crate::{
    calfile,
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
            n,
            width: header.len(),
        })
    }
}

/// Where each cell of a data line ends (the comma after it, or the line's
/// end). Trial files are plain numbers (INTERFACES.md §3: no units, nothing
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

/// Parses one row cut by [`cut`]; `line` is only for errors.
fn parse_row(
    bytes: &[u8],
    ends: &[usize],
    cols: &Columns,
    header: &Header,
    path: &Path,
    line: u64,
) -> Result<Reading<f32>> {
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
    Ok(reading)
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

/// Runs `estimate`.
pub fn run(
    calibration: &Path,
    input: &Path,
    output: &Path,
    contact_threshold_mn: Option<f64>,
    zero: Zero,
) -> Result<Summary> {
    let started = Instant::now();
    let reference = calfile::read(calibration)?;
    let mut estimator = Estimator::<f32>::new(reference.calibration().cast()).map_err(|e| {
        Error::input(
            calibration,
            None,
            None,
            format!("invalid calibration in single precision: {e}"),
        )
    })?;
    let settings = Settings::<f32> {
        contact_threshold_mn: contact_threshold_mn.map(|x| x as f32),
        ..Settings::default()
    };
    settings
        .validate()
        .map_err(|e| Error::Device(format!("--contact-threshold-mn: {e}")))?;

    let data = read_input(input)?;
    let (head, body) = split_header(&data);
    let header = Header::parse(input, head)?;
    let cols = Columns::find(&header, estimator.len())?;
    if body.iter().all(|b| b.is_ascii_whitespace()) {
        return Err(Error::input(
            input,
            Some(2),
            None,
            "no data rows after the header",
        ));
    }

    let mut summary = Summary::default();
    if zero == Zero::Auto {
        let mut zeroing = AmbientZeroing::default();
        let mut ends = Vec::new();
        for (k, line) in lines(body) {
            cut(line, &mut ends);
            let reading = parse_row(line, &ends, &cols, &header, input, 1 + k)?;
            if !zeroing.push(estimator.calibration(), &reading) {
                break;
            }
            summary.zeroed += 1;
        }
        let ambient = zeroing.ambient_kpa(estimator.calibration());
        estimator.set_ambient_kpa(&ambient);
    }

    let chunks = split_lines(body, (body.len() / 64).max(1 << 18));
    let progress = Progress::new("estimate", chunks.len() as u64);
    let mut header_line = header.names().get(cols.t).cloned().unwrap_or_default();
    for c in estimates::header_columns(cols.n) {
        header_line.push(',');
        header_line.push_str(&c);
    }
    header_line.push('\n');
    // Written beside the output and renamed at the end: bad input found
    // half-way leaves no half-written file, and an earlier one stands.
    let dir = output.parent().filter(|d| !d.as_os_str().is_empty());
    let tmp = tempfile::NamedTempFile::new_in(dir.unwrap_or(Path::new(".")))
        .map_err(|e| Error::io(output, e))?;
    let (tx, rx) = std::sync::mpsc::channel();
    let totals = std::thread::scope(|scope| {
        // The writer puts chunks out in order while later ones are estimated.
        let writer = scope.spawn(|| write_in_order(tmp.as_file(), &header_line, rx, output));
        chunks
            .par_iter()
            .enumerate()
            .for_each_with(tx, |tx, (i, &(offset, chunk))| {
                let out = estimate_chunk(chunk, &estimator, &settings, &cols, &header, input)
                    .map_err(|e| relocate(e, &data, head.len() + 1 + offset));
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
    summary.rows = totals.rows;
    summary.faults = totals.faults;
    summary.alarms = totals.alarms;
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

/// One chunk's estimates file rows, and their totals.
type Chunk = (Vec<u8>, Summary);

/// Writes the header, then each chunk's rows as its turn comes, holding
/// back those that finish early; returns the rows' totals.
fn write_in_order(
    file: &std::fs::File,
    header_line: &str,
    chunks: std::sync::mpsc::Receiver<(usize, Result<Chunk>)>,
    output: &Path,
) -> Result<Summary> {
    let write_err = |e| Error::io(output, e);
    let mut out = std::io::BufWriter::with_capacity(1 << 20, file);
    out.write_all(header_line.as_bytes()).map_err(write_err)?;
    let mut waiting = std::collections::BTreeMap::new();
    let mut next = 0;
    let mut totals = Summary::default();
    for (i, chunk) in chunks {
        waiting.insert(i, chunk);
        while let Some(chunk) = waiting.remove(&next) {
            let (bytes, s) = chunk?;
            out.write_all(&bytes).map_err(write_err)?;
            totals.rows += s.rows;
            totals.faults += s.faults;
            totals.alarms += s.alarms;
            next += 1;
        }
    }
    out.flush().map_err(write_err)?;
    Ok(totals)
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

fn estimate_chunk(
    chunk: &[u8],
    estimator: &Estimator<f32>,
    settings: &Settings<f32>,
    cols: &Columns,
    header: &Header,
    path: &Path,
) -> Result<Chunk> {
    let mut out = Vec::with_capacity(chunk.len() * 3);
    let mut summary = Summary::default();
    let mut ends = Vec::with_capacity(cols.width);
    // Lines within the chunk are 1-based; `relocate` adds what precedes it.
    for (line, bytes) in lines(chunk) {
        cut(bytes, &mut ends);
        let reading = parse_row(bytes, &ends, cols, header, path, line)?;
        let e = estimator.step(settings, &reading);
        out.extend_from_slice(field(bytes, &ends, cols.t).trim_ascii());
        estimates::push_row(&mut out, &estimates::Row::of_estimate(&e, cols.n));
        out.push(b'\n');
        summary.rows += 1;
        summary.faults += u64::from(!e.status.is_empty());
        summary.alarms += u64::from(e.alarm);
    }
    Ok((out, summary))
}

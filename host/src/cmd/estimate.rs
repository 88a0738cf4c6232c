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
    table::{Header, csv_error, malformed, parse_cell, read_input, split_header},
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

/// Parses one row; `line` is only for errors.
fn parse_row(
    record: &csv::ByteRecord,
    cols: &Columns,
    header: &Header,
    path: &Path,
    line: u64,
) -> Result<Reading<f32>> {
    if record.len() != cols.width {
        let message = format!(
            "row has {} fields, the header has {}",
            record.len(),
            cols.width
        );
        return Err(Error::input(path, Some(line), None, message));
    }
    let cell = |field: usize| {
        let bytes = record.get(field).unwrap_or_default();
        parse_cell(bytes).map_err(|_| malformed(path, line, field, header, bytes))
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
        reading.volumes_ul[i] = cell(cols.v[i])?.map_or(f32::NAN, |x| x as f32);
        reading.pressures_kpa[i] = cell(cols.p[i])?.map_or(f32::NAN, |x| x as f32);
    }
    Ok(reading)
}

fn chunk_reader(bytes: &[u8]) -> csv::Reader<&[u8]> {
    csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(bytes)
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
        let mut reader = chunk_reader(body);
        let mut record = csv::ByteRecord::new();
        while reader
            .read_byte_record(&mut record)
            .map_err(|e| csv_error(input, &e))?
        {
            let line = 1 + record.position().map_or(0, |p| p.line());
            let reading = parse_row(&record, &cols, &header, input, line)?;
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
    let results: Vec<Result<(Vec<u8>, Summary)>> = chunks
        .par_iter()
        .map(|&(offset, chunk)| {
            let out = estimate_chunk(chunk, &estimator, &settings, &cols, &header, input);
            progress.inc();
            out.map_err(|e| relocate(e, &data, head.len() + 1 + offset))
        })
        .collect();
    progress.finish();

    let file = std::fs::File::create(output).map_err(|e| Error::io(output, e))?;
    let mut out = std::io::BufWriter::with_capacity(1 << 20, file);
    let mut line = header.names().get(cols.t).cloned().unwrap_or_default();
    for c in estimates::header_columns(cols.n) {
        line.push(',');
        line.push_str(&c);
    }
    line.push('\n');
    let write_err = |e| Error::io(output, e);
    out.write_all(line.as_bytes()).map_err(write_err)?;
    for result in results {
        let (bytes, s) = result?;
        out.write_all(&bytes).map_err(write_err)?;
        summary.rows += s.rows;
        summary.faults += s.faults;
        summary.alarms += s.alarms;
    }
    out.flush().map_err(write_err)?;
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
) -> Result<(Vec<u8>, Summary)> {
    let mut out = Vec::with_capacity(chunk.len() * 3);
    let mut summary = Summary::default();
    let mut reader = chunk_reader(chunk);
    let mut record = csv::ByteRecord::new();
    loop {
        let more = reader.read_byte_record(&mut record);
        // Lines within the chunk are 1-based; `relocate` adds what precedes it.
        let line = record.position().map_or(0, |p| p.line());
        match more {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => {
                let line = e.position().map(|p| p.line());
                return Err(Error::input(
                    path,
                    line,
                    None,
                    format!("not valid CSV: {e}"),
                ));
            }
        }
        let reading = parse_row(&record, cols, header, path, line)?;
        let e = estimator.step(settings, &reading);
        out.extend_from_slice(record.get(cols.t).unwrap_or_default().trim_ascii());
        estimates::push_row(&mut out, &estimates::Row::of_estimate(&e, cols.n));
        out.push(b'\n');
        summary.rows += 1;
        summary.faults += u64::from(!e.status.is_empty());
        summary.alarms += u64::from(e.alarm);
    }
    Ok((out, summary))
}

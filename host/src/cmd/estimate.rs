//! `otosense estimate`: a trial in, one estimate per row out (docs/interfaces.md,
//! "Trial" → "Estimates").
//!
//! The file is read as a stream of pieces of whole lines (a few at a time,
//! so memory does not grow with the trial); pieces are parsed, estimated
//! and formatted in parallel and written in order. The
//! alarm column is the device's rule and latch ([`AlarmLatch`]) with the
//! given settings, applied row by row as the chunks are written, so that a
//! recording of the device replays to the device's alarm frame for frame;
//! a recording's `status` column (the monitor's log) brings the device
//! faults it saw into the rule, as they were on the device. With the
//! filter on, the writer filters and latches each stepped piece in order
//! (cheap) and gives it back to the pool to be formatted in parallel.

use std::{collections::BTreeMap, io::Write, path::Path, time::Instant};

use estimator_core::{
    AlarmLatch, Calibration, Estimate, Estimator, Filter, MAX_ACTUATORS, Reading, Settings, filter,
    history, zeroing::AmbientZeroing,
};
use protocol::{
    EstimateFrame,
    status::{Fault, parse_status_names, status_word},
};
use rayon::prelude::*;

use crate::{
    calibration_file,
    error::{Error, Result},
    estimates,
    input::{self, Block, Input},
    progress::Progress,
    table::{Header, malformed, parse_cell},
};

pub mod columns;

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
    /// Cells of a row up to the last of these: those [`cut`] finds.
    used: usize,
}

impl Columns {
    fn find(header: &Header, n: usize) -> Result<Self> {
        let mut v = [0; MAX_ACTUATORS];
        let mut p = [0; MAX_ACTUATORS];
        for i in 0..n {
            v[i] = header.require(&format!("v{}_ul", i + 1))?;
            p[i] = header.require(&format!("p{}_kpa", i + 1))?;
        }
        let t = header.require("t_s")?;
        let status = header.find("status");
        let last = v.iter().chain(&p).chain(&status).fold(t, |a, &b| a.max(b));
        Ok(Self {
            t,
            v,
            p,
            status,
            n,
            width: header.len(),
            used: last + 1,
        })
    }
}

/// Where each of the first `used` cells of a data line ends (the comma
/// after it, or the line's end); returns how many cells the line has.
/// Trial files are plain numbers (docs/interfaces.md "Files": no units,
/// nothing to quote), so cutting at commas is exact and several times
/// cheaper than a general CSV reader; a quoted cell reads as a malformed
/// number and is reported as one. Commas are found eight bytes at a time:
/// cells are a few bytes long, too short for a search call per cell to
/// pay; past the cells used (a lab's reference columns) they are only
/// counted.
fn cut(line: &[u8], ends: &mut Vec<usize>, used: usize) -> usize {
    ends.clear();
    let mut words = line.chunks_exact(8);
    for (k, word) in (&mut words).enumerate() {
        let mut found = commas(word);
        while found != 0 {
            ends.push(8 * k + found.trailing_zeros() as usize / 8);
            found &= found - 1;
        }
        if ends.len() >= used {
            break;
        }
    }
    // The sum of the bytes' high bits, in the top byte (a popcount
    // without the instruction, which the baseline x86-64 lacks).
    let sum = |found: u64| (found >> 7).wrapping_mul(0x0101_0101_0101_0101) >> 56;
    let mut counted = (&mut words).map(|w| sum(commas(w)) as usize).sum::<usize>();
    let tail = line.len() - words.remainder().len();
    for (i, _) in words
        .remainder()
        .iter()
        .enumerate()
        .filter(|&(_, &b)| b == b',')
    {
        if ends.len() < used {
            ends.push(tail + i);
        } else {
            counted += 1;
        }
    }
    let cells = ends.len() + counted + 1;
    ends.push(line.len());
    ends.truncate(used);
    cells
}

/// The high bit of each byte of `word` that is a comma, exactly (no carry
/// crosses a byte, unlike the classic has-zero trick).
fn commas(word: &[u8]) -> u64 {
    const COMMAS: u64 = u64::from_ne_bytes([b','; 8]);
    const LOW7: u64 = u64::from_ne_bytes([0x7f; 8]);
    let mut bytes = [0; 8];
    bytes.copy_from_slice(word);
    // Zero where a comma is; then the high bit of each zero byte.
    let t = u64::from_le_bytes(bytes) ^ COMMAS;
    !(((t & LOW7) + LOW7) | t | LOW7)
}

/// Cell `i` (below the cells used) of a line cut by [`cut`].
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
    /// The row's time (s).
    t_s: f64,
    reading: Reading<f32>,
    recorded: Fault,
}

/// Parses one row, cut into `ends` by [`cut`]; `line` is only for errors.
fn parse_row(
    bytes: &[u8],
    ends: &mut Vec<usize>,
    cols: &Columns,
    header: &Header,
    path: &Path,
    line: u64,
) -> Result<Row> {
    let cells = cut(bytes, ends, cols.used);
    let ends = ends.as_slice();
    if cells != cols.width {
        let message = format!("row has {cells} fields, the header has {}", cols.width);
        return Err(Error::input(path, Some(line), None, message));
    }
    let cell = |i: usize| {
        let text = field(bytes, ends, i);
        parse_cell::<f32>(text).map_err(|_| malformed(path, line, i, header, text))
    };
    let t_text = field(bytes, ends, cols.t);
    let t_s =
        parse_cell::<f64>(t_text).map_err(|_| malformed(path, line, cols.t, header, t_text))?;
    let Some(t_s) = t_s else {
        let message = "empty cell in column 't_s'";
        return Err(Error::input(
            path,
            Some(line),
            Some(cols.t as u64 + 1),
            message,
        ));
    };
    let mut reading = Reading::default();
    for i in 0..cols.n {
        reading.volumes_ul[i] = cell(cols.v[i])?.unwrap_or(f32::NAN);
        reading.pressures_kpa[i] = cell(cols.p[i])?.unwrap_or(f32::NAN);
    }
    let recorded = match cols.status {
        Some(i) => recorded_faults(field(bytes, ends, i), path, Some(line), i)?,
        None => Fault::empty(),
    };
    Ok(Row {
        t_s,
        reading,
        recorded,
    })
}

/// The device faults a recording's `status` cell (`text`, in column
/// `field` of `line`) names, and any bit this version does not know.
fn recorded_faults(text: &[u8], path: &Path, line: Option<u64>, field: usize) -> Result<Fault> {
    let word = std::str::from_utf8(text)
        .ok()
        .and_then(parse_status_names)
        .ok_or_else(|| {
            let message = format!(
                "'{}' is not a status (ok, or flags joined by ';')",
                String::from_utf8_lossy(text)
            );
            Error::input(path, line, Some(field as u64 + 1), message)
        })?;
    // The estimator's own flags are computed anew; keep the rest.
    let estimator = u32::from(estimator_core::Status::all().bits());
    Ok(Fault::from_bits_retain(word & !estimator))
}

/// Bytes of a trial estimated as one piece at least: some 4,500 rows of a
/// trial with its reference columns.
const BLOCK_BYTES: usize = 1 << 20;
/// A piece is at least this many times its lead-in (which it reads and
/// tracks again), so that the lead-in stays a small share of the work
/// whatever [`history::LEAD_IN`] and the row's width. With a 2,200-row
/// lead-in through the whole step, 8 kept a 27-column trial to 0.96 s
/// (1 MiB pieces: 1.27 s); 16 cost more in fresh memory (110 MB) than it
/// saved. With the lead-in's steps mostly skipped ([`History::lead_in`]),
/// 16 saves no time.
const LEAD_SHARE: usize = 8;
/// Bytes of the leading zero-volume rows kept while ambient is taken from
/// them, to be estimated without reading them again; past this the file is
/// opened a second time instead.
const MAX_HELD_BYTES: usize = 8 << 20;

/// Pieces read, being estimated or waiting to be written at once: enough to
/// keep every thread busy, few enough that memory stays a few tens of MB
/// (each piece is about twice its text with its estimates).
fn in_flight() -> usize {
    (2 * rayon::current_num_threads()).clamp(4, 16)
}

/// The text buffers of the pieces written, for the next pieces' estimates:
/// taken afresh for each piece, their memory was handed back to the system
/// and faulted in again. No more are kept than there are pieces in flight.
#[derive(Default)]
struct Spare(std::sync::Mutex<Vec<Vec<u8>>>);

impl Spare {
    /// An empty buffer.
    fn take(&self) -> Vec<u8> {
        let buffer = self.0.lock().ok().and_then(|mut kept| kept.pop());
        buffer.unwrap_or_default()
    }

    /// Keeps `buffer` for another piece.
    fn keep(&self, mut buffer: Vec<u8>) {
        buffer.clear();
        if let Ok(mut kept) = self.0.lock()
            && kept.len() < in_flight()
        {
            kept.push(buffer);
        }
    }
}

/// Runs `estimate` with the device's `settings`, and prints its summary line.
pub fn run(
    calibration: &Path,
    input: &Path,
    output: &Path,
    settings: &Settings<f32>,
    zero: Zero,
) -> Result<Summary> {
    let started = Instant::now();
    let summary = estimate(calibration, input, output, settings, zero)?;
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

/// Estimates `input` into `output`, silently.
pub fn estimate(
    calibration: &Path,
    input: &Path,
    output: &Path,
    settings: &Settings<f32>,
    zero: Zero,
) -> Result<Summary> {
    let reference = calibration_file::read(calibration)?;
    let estimator = single_precision(reference.calibration(), calibration)?;
    estimate_with(estimator, input, output, settings, zero)
}

/// Estimates `input` into `output` with `estimator` (its ambient as
/// calibrated), silently.
pub fn estimate_with(
    mut estimator: Estimator<f32>,
    input: &Path,
    output: &Path,
    settings: &Settings<f32>,
    zero: Zero,
) -> Result<Summary> {
    let mut trial = Trial::open(input, estimator.len())?;
    let (zeroed, held) = match zero {
        Zero::Auto => trial.zero_ambient(&mut estimator)?,
        Zero::Off => (0, Vec::new()),
    };
    Ok(Summary {
        zeroed,
        ..trial.estimate_into(output, &estimator, settings, held)?
    })
}

/// The calibration as the device uses it (in `f32`); `path` names it in errors.
pub fn single_precision(calibration: &Calibration<f64>, path: &Path) -> Result<Estimator<f32>> {
    Estimator::<f32>::new(calibration.cast()).map_err(|e| {
        Error::input(
            path,
            None,
            None,
            format!("invalid calibration in single precision: {e}"),
        )
    })
}

/// A trial being read: its header and columns, and the rest of the file.
struct Trial<'a> {
    path: &'a Path,
    input: Input,
    header: Header,
    cols: Columns,
}

/// What the pool does: step a piece (and, with the filter off, format
/// it), or format a piece the writer has filtered and latched.
enum Task {
    Step(Work),
    Format(Filtered),
}

/// What the reader and the pool tell the writer.
enum Done {
    /// A piece stepped: formatted with the filter off, else to filter.
    Stepped(usize, Result<Chunk>),
    /// A filtered piece's rows as text, and how far into the file it ends.
    Formatted(usize, Vec<u8>, u64),
    /// The reader has read this many pieces, all there are.
    End(usize),
}

/// One piece of the trial to estimate: its lines, and the lines before
/// them that the plausibility flags depend on.
struct Work {
    index: usize,
    block: Block,
    lead: Vec<u8>,
}

impl<'a> Trial<'a> {
    fn open(path: &'a Path, n: usize) -> Result<Self> {
        let mut input = Input::open(path)?;
        let head = input.line()?.unwrap_or_default();
        let header = Header::parse(path, &head)?;
        let cols = Columns::find(&header, n)?;
        Ok(Self {
            path,
            input,
            header,
            cols,
        })
    }

    /// Takes ambient from the leading zero-volume rows; returns how many,
    /// and the pieces read for it, to be estimated first.
    fn zero_ambient(&mut self, estimator: &mut Estimator<f32>) -> Result<(u64, Vec<Block>)> {
        let mut zeroing = AmbientZeroing::default();
        let mut ends = Vec::new();
        let mut zeroed = 0;
        let (mut held, mut held_bytes, mut reopen) = (Vec::new(), 0, false);
        while zeroing.is_leading() {
            let Some(block) = self.input.block(BLOCK_BYTES)? else {
                break;
            };
            for (line, bytes) in block.lines() {
                let row = parse_row(bytes, &mut ends, &self.cols, &self.header, self.path, line)?;
                if !zeroing.push(estimator.calibration(), &row.reading) {
                    break;
                }
                zeroed += 1;
            }
            held_bytes += block.text.len();
            held.push(block);
            if held_bytes > MAX_HELD_BYTES {
                held.clear();
                reopen = true;
            }
        }
        let ambient = zeroing.ambient_kpa(estimator.calibration());
        estimator.set_ambient_kpa(&ambient);
        if reopen {
            *self = Self::open(self.path, self.cols.n)?;
        }
        Ok((zeroed, held))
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

    /// Estimates every row into `output`, `held` (the first pieces, read
    /// already) then the rest of the file: pieces are read in turn,
    /// estimated in parallel, and latched and written in order.
    fn estimate_into(
        &mut self,
        output: &Path,
        estimator: &Estimator<f32>,
        settings: &Settings<f32>,
        held: Vec<Block>,
    ) -> Result<Summary> {
        let size = std::fs::metadata(self.path).map_or(0, |m| m.len());
        let progress = Progress::new("estimate", size);
        let header_line = self.header_line();
        // Written beside the output and renamed at the end: bad input found
        // half-way leaves no half-written file, and an earlier one stands.
        let dir = output.parent().filter(|d| !d.as_os_str().is_empty());
        let tmp = tempfile::NamedTempFile::new_in(dir.unwrap_or(Path::new(".")))
            .map_err(|e| Error::io(output, e))?;
        // A piece is read only with a credit, which the writer gives back
        // once it has written one: at most `in_flight` are held at once.
        let slots = in_flight();
        let (credit_tx, credit_rx) = std::sync::mpsc::sync_channel(slots);
        for _ in 0..slots {
            let _ = credit_tx.send(());
        }
        // Each piece is a task at most once at a time, so neither the
        // reader nor the writer ever waits to send one.
        let (task_tx, task_rx) = std::sync::mpsc::sync_channel::<Task>(slots);
        let (done_tx, done_rx) = std::sync::mpsc::channel();
        let from_boot = self.header.find("seq").is_some();
        let (header, cols, path) = (&self.header, &self.cols, self.path);
        let input = &mut self.input;
        let spare = &Spare::default();
        let restep = |block: &Block, start: End| {
            step_block(header, cols, path, block, start, estimator, settings, spare)
        };
        let restep = &restep;
        let totals = std::thread::scope(|scope| {
            let format_tx = task_tx.clone();
            let writer = scope.spawn(|| {
                let mut out = Output::new(tmp.as_file(), output, *settings, from_boot, spare);
                out.write(header_line.as_bytes())?;
                out.write_in_order(done_rx, format_tx, credit_tx, &progress, restep)
            });
            let reader_done = done_tx.clone();
            scope.spawn(move || {
                let mut held = held.into_iter();
                let mut lead = Vec::new();
                for index in 0.. {
                    let next_block = match held.next() {
                        Some(block) => Some(Ok(block)),
                        None => input
                            .block(BLOCK_BYTES.max(LEAD_SHARE * lead.len()))
                            .transpose(),
                    };
                    let Some(block) = next_block else {
                        let _ = reader_done.send(Done::End(index));
                        return;
                    };
                    // The writer stopped at an error.
                    if credit_rx.recv().is_err() {
                        return;
                    }
                    let block = match block {
                        Ok(block) => block,
                        Err(e) => {
                            let _ = reader_done.send(Done::Stepped(index, Err(e)));
                            return;
                        }
                    };
                    let next = next_lead(&lead, &block.text, history::LEAD_IN);
                    let work = Work {
                        index,
                        block,
                        lead: std::mem::replace(&mut lead, next),
                    };
                    if task_tx.send(Task::Step(work)).is_err() {
                        return;
                    }
                }
            });
            task_rx
                .into_iter()
                .par_bridge()
                .for_each_with(done_tx, |tx, task| {
                    let done = match task {
                        Task::Step(work) => Done::Stepped(
                            work.index,
                            estimate_chunk(header, cols, path, work, estimator, settings, spare),
                        ),
                        Task::Format(filtered) => filtered.format(cols.n, spare),
                    };
                    // A writer that stopped at an error needs no more chunks.
                    let _ = tx.send(done);
                });
            writer
                .join()
                .unwrap_or_else(|_| Err(Error::Device("the output writer stopped".into())))
        })?;
        progress.finish();
        if totals.rows == 0 {
            return Err(Error::input(
                self.path,
                Some(2),
                None,
                "no data rows after the header",
            ));
        }
        tmp.persist(output)
            .map_err(|e| Error::io(output, e.error))?;
        Ok(totals)
    }
}

/// Estimates a piece's rows, after its lead-in, the rows before it that
/// the plausibility flags and the volumes' motion depend on (already
/// estimated, in the piece before); where the lead-in cannot know a
/// branch (a lingering play it did not settle), the piece is left to the
/// writer, to be stepped from the history the piece before ended with.
fn estimate_chunk(
    header: &Header,
    cols: &Columns,
    path: &Path,
    work: Work,
    estimator: &Estimator<f32>,
    settings: &Settings<f32>,
    spare: &Spare,
) -> Result<Chunk> {
    let mut ends = Vec::with_capacity(cols.width);
    // Estimated already, with the piece before: taken as the device took it.
    let (mut lead, mut elapsed_us, mut lines) = (Vec::new(), Vec::new(), 0);
    let mut last_t_s = None;
    for (line, bytes) in input::lines(&work.lead, 0) {
        lines += 1;
        if let Ok(row) = parse_row(bytes, &mut ends, cols, header, path, line) {
            elapsed_us.push(filter::elapsed_us(last_t_s, row.t_s));
            last_t_s = Some(row.t_s);
            lead.push(row.reading);
        }
    }
    let mut history = History::default();
    // A lead-in shorter than the most taken starts the file.
    let exact =
        history.lead_in(estimator, settings, &lead, &elapsed_us) || lines < history::LEAD_IN;
    if !exact {
        return Ok(Chunk {
            out: Vec::new(),
            verdicts: Vec::new(),
            stepped: Vec::new(),
            consumed: work.block.consumed,
            end: Box::default(),
            deferred: Some(work.block),
        });
    }
    let start = End {
        history,
        t_s: last_t_s,
    };
    step_block(
        header,
        cols,
        path,
        &work.block,
        start,
        estimator,
        settings,
        spare,
    )
}

/// Steps a piece's rows from `start`, the history (and time) the rows
/// before it left.
#[allow(clippy::too_many_arguments)]
fn step_block(
    header: &Header,
    cols: &Columns,
    path: &Path,
    block: &Block,
    start: End,
    estimator: &Estimator<f32>,
    settings: &Settings<f32>,
    spare: &Spare,
) -> Result<Chunk> {
    // With the filter on, only the rows' times, a few bytes each.
    let mut out = if settings.filter {
        Vec::new()
    } else {
        spare.take()
    };
    let mut verdicts = Vec::new();
    let mut stepped = Vec::new();
    let mut ends = Vec::with_capacity(cols.width);
    let End {
        mut history,
        t_s: mut last_t_s,
    } = start;
    for (line, bytes) in block.lines() {
        let row = parse_row(bytes, &mut ends, cols, header, path, line)?;
        let time = field(bytes, &ends, cols.t).trim_ascii();
        let elapsed_us = filter::elapsed_us(last_t_s, row.t_s);
        last_t_s = Some(row.t_s);
        let estimate = history.step(estimator, settings, &row.reading, elapsed_us);
        if settings.filter {
            // Filtered, latched and written in order.
            let start = out.len();
            out.extend_from_slice(time);
            stepped.push(Stepped {
                row,
                time: start..out.len(),
                estimate,
            });
            continue;
        }
        let (frame, verdict) = finish_row(&row, &estimate, cols.n);
        out.extend_from_slice(time);
        let alarm_at = estimates::push_row(&mut out, &frame, cols.n);
        out.push(b'\n');
        verdicts.push(Verdict {
            alarm_at,
            ..verdict
        });
    }
    Ok(Chunk {
        out,
        verdicts,
        stepped,
        consumed: block.consumed,
        end: Box::new(End {
            history,
            t_s: last_t_s,
        }),
        deferred: None,
    })
}

/// Where the rows before a piece left the step: its history and the last
/// row's time.
#[derive(Default, Clone)]
struct End {
    history: History,
    t_s: Option<f64>,
}

/// A row stepped in parallel, to be filtered, latched and written in order.
struct Stepped {
    row: Row,
    /// Its time cell's text, in the chunk's `out`.
    time: std::ops::Range<usize>,
    estimate: Estimate<f32>,
}

/// A row's estimate (with its plausibility flags, filtered or not) as the
/// frame the device sends (its alarm still to latch), and the verdict the
/// latch needs (`alarm_at` 0).
fn finish_row(row: &Row, e: &Estimate<f32>, n: usize) -> (EstimateFrame, Verdict) {
    (frame(row, e, n), verdict(row, e))
}

/// A row's frame, its alarm still to latch.
fn frame(row: &Row, e: &Estimate<f32>, n: usize) -> EstimateFrame {
    // The alarm is latched afterwards, in order.
    EstimateFrame::of_estimate(&row.reading, e, n, row.recorded, false)
}

/// What the latch needs of a row's estimate, without its frame (the
/// in-order writer needs only this; the pool makes the frame).
fn verdict(row: &Row, e: &Estimate<f32>) -> Verdict {
    Verdict {
        alarm_at: 0,
        unsafe_or_untrusted: e.alarm || !row.recorded.is_empty(),
        tip_mm: e.tip_mm,
        // The frame's status word.
        faulty: status_word(e.status, row.recorded) != 0,
    }
}

/// What a row's estimate depends on of the rows before it, kept as the
/// device keeps it.
type History = estimator_core::History<f32>;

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
    /// With the filter on, the rows to filter, and `out` their times only.
    stepped: Vec<Stepped>,
    /// How far into the file its piece ends, for progress.
    consumed: u64,
    /// Where its last row left the step (boxed: a history is some
    /// 1,400 bytes, and chunks move through channels).
    end: Box<End>,
    /// A piece not stepped: its lead-in could not know a branch.
    deferred: Option<Block>,
}

/// Steps a deferred piece from the history the piece before ended with.
type Restep<'a> = dyn Fn(&Block, End) -> Result<Chunk> + 'a;

/// A piece filtered and latched in order, to be formatted.
struct Filtered {
    index: usize,
    /// The rows, filtered, their times' text in `times`.
    rows: Vec<Stepped>,
    /// Each row's latched alarm.
    alarms: Vec<bool>,
    times: Vec<u8>,
    consumed: u64,
}

impl Filtered {
    /// The piece's estimates file rows.
    fn format(self, n: usize, spare: &Spare) -> Done {
        // Room for a row of six actuators (some 210 bytes), so the text
        // is not moved as it grows.
        let mut out = spare.take();
        out.reserve(self.rows.len() * 256);
        for (s, &alarm) in self.rows.iter().zip(&self.alarms) {
            let mut frame = frame(&s.row, &s.estimate, n);
            frame.alarm = alarm;
            out.extend_from_slice(self.times.get(s.time.clone()).unwrap_or_default());
            estimates::push_row(&mut out, &frame, n);
            out.push(b'\n');
        }
        Done::Formatted(self.index, out, self.consumed)
    }
}

/// The device's filter and alarm latch across the rows, in order, with
/// the totals.
struct Latch {
    latch: AlarmLatch,
    settings: Settings<f32>,
    totals: Summary,
    filter: Filter<f32>,
    /// The time of the row before (s).
    last_t_s: Option<f64>,
}

impl Latch {
    /// `from_boot`: the input is a device's recording (it has `seq`), whose
    /// latch starts as the device's, raised at boot; a trial's starts
    /// lowered, judged from its first row on.
    fn new(settings: Settings<f32>, from_boot: bool) -> Self {
        Self {
            latch: if from_boot {
                AlarmLatch::default()
            } else {
                AlarmLatch::lowered()
            },
            settings,
            totals: Summary::default(),
            filter: Filter::default(),
            last_t_s: None,
        }
    }

    /// Filters the next row's estimate as the device does, after the step
    /// and before the latch: a recorded device fault is never smoothed.
    fn filter(&mut self, row: &Row, e: &mut Estimate<f32>) {
        let elapsed_us = filter::elapsed_us(self.last_t_s, row.t_s);
        self.last_t_s = Some(row.t_s);
        if row.recorded.is_empty() {
            self.filter.apply(&self.settings, elapsed_us, e);
        } else {
            self.filter.reset();
        }
    }

    /// The next row's alarm.
    fn next(&mut self, v: &Verdict) -> bool {
        let alarm = self
            .latch
            .update(v.unsafe_or_untrusted, v.tip_mm, &self.settings);
        self.totals.rows += 1;
        self.totals.faults += u64::from(v.faulty);
        self.totals.alarms += u64::from(alarm);
        alarm
    }
}

/// The estimates file being written, with the alarm latch across rows.
struct Output<'a> {
    out: std::io::BufWriter<&'a std::fs::File>,
    path: &'a Path,
    latch: Latch,
    /// Where the text of the pieces written goes.
    spare: &'a Spare,
    /// Where the piece before left the step.
    end: End,
}

impl<'a> Output<'a> {
    /// `from_boot`: as for [`Latch::new`].
    fn new(
        file: &'a std::fs::File,
        path: &'a Path,
        settings: Settings<f32>,
        from_boot: bool,
        spare: &'a Spare,
    ) -> Self {
        Self {
            out: std::io::BufWriter::with_capacity(1 << 20, file),
            path,
            latch: Latch::new(settings, from_boot),
            spare,
            end: End::default(),
        }
    }

    fn write(&mut self, bytes: &[u8]) -> Result<()> {
        self.out
            .write_all(bytes)
            .map_err(|e| Error::io(self.path, e))
    }

    /// Filters and latches each stepped piece as its turn comes (handing
    /// it to the pool to format), writes each formatted piece as its turn
    /// comes, holding back those that finish early, and gives a credit
    /// back for each written; returns the rows' totals once the reader's
    /// last piece is written.
    fn write_in_order(
        mut self,
        done: std::sync::mpsc::Receiver<Done>,
        format: std::sync::mpsc::SyncSender<Task>,
        credits: std::sync::mpsc::SyncSender<()>,
        progress: &Progress,
        restep: &Restep<'_>,
    ) -> Result<Summary> {
        let (mut stepped, mut formatted) = (BTreeMap::new(), BTreeMap::new());
        let (mut to_filter, mut to_write, mut pieces) = (0, 0, None);
        for message in done {
            match message {
                Done::Stepped(i, chunk) => _ = stepped.insert(i, chunk),
                Done::Formatted(i, text, consumed) => _ = formatted.insert(i, (text, consumed)),
                Done::End(n) => pieces = Some(n),
            }
            while let Some(chunk) = stepped.remove(&to_filter) {
                let mut chunk = chunk?;
                if let Some(block) = chunk.deferred.take() {
                    chunk = restep(&block, std::mem::take(&mut self.end))?;
                }
                self.end = (*chunk.end).clone();
                if chunk.stepped.is_empty() {
                    self.latch_alarms(&mut chunk);
                    formatted.insert(to_filter, (chunk.out, chunk.consumed));
                } else {
                    let filtered = self.filter(to_filter, chunk);
                    // The pool runs until this writer ends.
                    let _ = format.send(Task::Format(filtered));
                }
                to_filter += 1;
            }
            while let Some((text, consumed)) = formatted.remove(&to_write) {
                self.write(&text)?;
                self.spare.keep(text);
                progress.set(consumed);
                to_write += 1;
                // The reader may have ended: nobody to give it to.
                let _ = credits.send(());
            }
            if pieces == Some(to_write) {
                break;
            }
        }
        self.out.flush().map_err(|e| Error::io(self.path, e))?;
        Ok(self.latch.totals)
    }

    /// The device's filter and latch over a stepped piece's rows, in
    /// order: the rows filtered in place and their alarms, to be formatted.
    fn filter(&mut self, index: usize, mut chunk: Chunk) -> Filtered {
        let alarms = chunk.stepped.iter_mut().map(|s| {
            self.latch.filter(&s.row, &mut s.estimate);
            self.latch.next(&verdict(&s.row, &s.estimate))
        });
        Filtered {
            index,
            alarms: alarms.collect(),
            rows: chunk.stepped,
            times: chunk.out,
            consumed: chunk.consumed,
        }
    }

    /// The device's latch over a formatted piece's rows, in order.
    fn latch_alarms(&mut self, chunk: &mut Chunk) {
        for v in &chunk.verdicts {
            let alarm = self.latch.next(v);
            if let Some(cell) = chunk.out.get_mut(v.alarm_at) {
                *cell = if alarm { b'1' } else { b'0' };
            }
        }
    }
}

/// The last `n` lines of `lead` followed by `text` (whole lines): the
/// lead-in of the piece after `text`.
fn next_lead(lead: &[u8], text: &[u8], n: usize) -> Vec<u8> {
    // The newline ending the last line is the first one found.
    match memchr::memrchr_iter(b'\n', text).nth(n) {
        Some(i) => text.get(i + 1..).unwrap_or_default().to_vec(),
        None => {
            let mut all = lead.to_vec();
            all.extend_from_slice(text);
            let start = memchr::memrchr_iter(b'\n', &all)
                .nth(n)
                .map_or(0, |i| i + 1);
            all.split_off(start)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cut_finds_every_comma_used_and_counts_them_all_at_every_offset() {
        // A `-` after a comma, bytes with the high bit set, and commas in
        // every position of an eight-byte word and of the tail after it.
        let pattern: &[u8] = b",-1.5,,\xac\xff,0,\x2d,x,,";
        for start in 0..pattern.len() {
            for len in 0..=pattern.len() * 2 - start {
                let line: Vec<u8> = pattern
                    .iter()
                    .cycle()
                    .skip(start)
                    .take(len)
                    .copied()
                    .collect();
                let commas = line.iter().enumerate().filter(|&(_, &b)| b == b',');
                let expected: Vec<usize> = commas
                    .map(|(i, _)| i)
                    .chain(std::iter::once(line.len()))
                    .collect();
                for used in 1..expected.len() + 2 {
                    let mut ends = vec![99];
                    let cells = cut(&line, &mut ends, used);
                    let shown = String::from_utf8_lossy(&line);
                    assert_eq!(cells, expected.len(), "{shown:?}");
                    let kept = expected.get(..used).unwrap_or(&expected);
                    assert_eq!(ends, kept, "{shown:?}, {used} used");
                }
            }
        }
    }
}

//! `estimate` over a trial given as columns (a program's arrays, as a
//! [`Table::from_columns`]): the rows, the core, the zeroing, the
//! plausibility flags and the latch of the file's `estimate`, into columns
//! instead of text. Pieces of rows are estimated in parallel, each after
//! its lead-in, and latched in order, as the file's are.

use estimator_core::{
    Estimate, Estimator, Reading, Settings, filter, history, zeroing::AmbientZeroing,
};
use protocol::status::Fault;
use rayon::prelude::*;

use super::{Columns, History, Latch, Row, Summary, Verdict, Zero, finish_row, recorded_faults};
use crate::{
    error::{Error, Result},
    estimates::{self, Cell},
    table::Table,
};

/// Rows of one piece estimated at a time.
const PIECE_ROWS: usize = 16 * 1024;
/// Pieces estimated (in parallel) between two reports of progress.
const PIECES_PER_REPORT: usize = 16;

/// A trial's estimates as columns.
#[derive(Debug)]
pub struct Estimates {
    /// The estimates file's header: `t_s`, then [`estimates::header_columns`].
    pub names: Vec<String>,
    /// Every column but `status`, in that order, each cell the number that
    /// reading the file's cell gives (NaN for an empty one; contact and
    /// alarm 0 or 1).
    pub numbers: Vec<Vec<f64>>,
    /// The `status` column's words.
    pub status: Vec<u32>,
    /// The totals of the file's summary line.
    pub summary: Summary,
}

/// Estimates the trial `table` with `estimator` (its ambient as
/// calibrated, zeroed here with `zero` as the file's `estimate` does);
/// `progress` is told the rows done so far now and then.
pub fn estimate(
    mut estimator: Estimator<f32>,
    table: &Table,
    settings: &Settings<f32>,
    zero: Zero,
    progress: &mut dyn FnMut(u64),
) -> Result<Estimates> {
    let cols = Columns::find(&table.header, estimator.len())?;
    let rows = table.len();
    let zeroed = match zero {
        Zero::Auto => zero_ambient(&mut estimator, table, &cols)?,
        Zero::Off => 0,
    };
    let names: Vec<String> = std::iter::once("t_s".to_string())
        .chain(estimates::header_columns(cols.n))
        .collect();
    let alarm_at = names.iter().position(|c| c == "alarm").unwrap_or(0);
    let mut numbers = vec![vec![0.0; rows]; names.len() - 1];
    let mut status = vec![0; rows];
    // Each piece's rows of every column, disjoint.
    let mut pieces: Vec<Vec<&mut [f64]>> = (0..rows.div_ceil(PIECE_ROWS))
        .map(|_| Vec::with_capacity(numbers.len() + 1))
        .collect();
    for column in &mut numbers {
        for (piece, slice) in pieces.iter_mut().zip(column.chunks_mut(PIECE_ROWS)) {
            piece.push(slice);
        }
    }
    let mut status_pieces: Vec<&mut [u32]> = status.chunks_mut(PIECE_ROWS).collect();
    let mut latch = Latch::new(*settings, table.header.find("seq").is_some());
    let mut done = 0;
    let report = PIECE_ROWS * PIECES_PER_REPORT;
    // Where the piece before left the step.
    let mut end = History::default();
    for (wave, (pieces, status)) in pieces
        .chunks_mut(PIECES_PER_REPORT)
        .zip(status_pieces.chunks_mut(PIECES_PER_REPORT))
        .enumerate()
    {
        let verdicts: Vec<Result<(Stepped, History)>> = pieces
            .par_iter_mut()
            .zip(status.par_iter_mut())
            .enumerate()
            .map(|(k, (columns, status))| {
                let start = wave * report + k * PIECE_ROWS;
                let piece = Piece {
                    table,
                    cols: &cols,
                    estimator: &estimator,
                    settings,
                };
                piece.estimate(start, columns, status, None)
            })
            .collect();
        for (k, piece) in verdicts.into_iter().enumerate() {
            let start = wave * report + k * PIECE_ROWS;
            let (mut stepped, mut ended) = piece?;
            if matches!(stepped, Stepped::Deferred) {
                let piece = Piece {
                    table,
                    cols: &cols,
                    estimator: &estimator,
                    settings,
                };
                let from = std::mem::take(&mut end);
                (stepped, ended) = piece.estimate(start, &mut pieces[k], status[k], Some(from))?;
            }
            end = ended;
            let verdicts = match stepped {
                Stepped::Deferred => Vec::new(),
                Stepped::Done(verdicts) => verdicts,
                // The filter runs in order, as on the device.
                Stepped::Rows(rows) => {
                    let (columns, status) = (&mut pieces[k], &mut status[k]);
                    let mut verdicts = Vec::with_capacity(rows.len());
                    for (i, ((row, mut e), word)) in
                        rows.into_iter().zip(status.iter_mut()).enumerate()
                    {
                        latch.filter(&row, &mut e);
                        let (frame, verdict) = finish_row(&row, &e, cols.n);
                        put_row(columns, i, row.t_s, &frame, cols.n, word);
                        verdicts.push(verdict);
                    }
                    verdicts
                }
            };
            for (i, v) in verdicts.iter().enumerate() {
                let alarm = latch.next(v);
                if let Some(cell) = pieces[k].get_mut(alarm_at).and_then(|c| c.get_mut(i)) {
                    *cell = f64::from(u8::from(alarm));
                }
                done = start + i + 1;
            }
        }
        progress(done as u64);
    }
    Ok(Estimates {
        names,
        numbers,
        status,
        summary: Summary {
            zeroed,
            ..latch.totals
        },
    })
}

/// Takes ambient from the leading zero-volume rows; returns how many.
fn zero_ambient(estimator: &mut Estimator<f32>, table: &Table, cols: &Columns) -> Result<u64> {
    let mut zeroing = AmbientZeroing::default();
    let mut zeroed = 0;
    for r in 0..table.len() {
        let row = read_row(table, cols, r)?;
        if !zeroing.push(estimator.calibration(), &row.reading) {
            break;
        }
        zeroed += 1;
    }
    let ambient = zeroing.ambient_kpa(estimator.calibration());
    estimator.set_ambient_kpa(&ambient);
    Ok(zeroed)
}

/// Row `r` of the trial, read as the file's `estimate` reads a line.
fn read_row(table: &Table, cols: &Columns, r: usize) -> Result<Row> {
    let line = table.line(r);
    let Some(t_s) = table.cell_as::<f64>(r, cols.t)? else {
        let message = "empty cell in column 't_s'";
        return Err(Error::input(
            &table.path,
            line,
            Some(cols.t as u64 + 1),
            message,
        ));
    };
    let mut reading = Reading::default();
    for i in 0..cols.n {
        reading.volumes_ul[i] = table.cell_as(r, cols.v[i])?.unwrap_or(f32::NAN);
        reading.pressures_kpa[i] = table.cell_as(r, cols.p[i])?.unwrap_or(f32::NAN);
    }
    let recorded = match cols.status {
        Some(i) => recorded_faults(table.text(r, i), &table.path, line, i)?,
        None => Fault::empty(),
    };
    Ok(Row {
        t_s,
        reading,
        recorded,
    })
}

/// A piece's rows: done (cells and verdicts), or, with the filter on,
/// stepped only, to be filtered and written in order; or not stepped, its
/// lead-in unable to know a branch, to be stepped in order from the
/// history the piece before ended with.
enum Stepped {
    Done(Vec<Verdict>),
    Rows(Vec<(Row, Estimate<f32>)>),
    Deferred,
}

/// Row `i` of a piece's columns (`t_s`, then every estimate column but
/// `status`, the alarm still to latch) and its status word.
fn put_row(
    columns: &mut [&mut [f64]],
    i: usize,
    t_s: f64,
    frame: &protocol::EstimateFrame,
    n: usize,
    word: &mut u32,
) {
    let mut cells = columns.iter_mut().map(|c| c.get_mut(i));
    if let Some(Some(cell)) = cells.next() {
        *cell = t_s;
    }
    estimates::cells(frame, n, |c| {
        let value = match c {
            Cell::Status(w) => {
                *word = w;
                return;
            }
            Cell::Contact(c) => c.map_or(f64::NAN, |c| f64::from(u8::from(c))),
            Cell::Fixed(x, decimals) => estimates::fixed_value(x, decimals),
            // Latched afterwards, in order.
            Cell::Alarm(_) => 0.0,
        };
        if let Some(Some(cell)) = cells.next() {
            *cell = value;
        }
    });
}

/// What estimating a piece needs.
struct Piece<'a> {
    table: &'a Table,
    cols: &'a Columns,
    estimator: &'a Estimator<f32>,
    settings: &'a Settings<f32>,
}

impl Piece<'_> {
    /// Estimates the rows from `start` into `columns` (`t_s`, then every
    /// estimate column but `status`) and `status`, after the lead-in the
    /// plausibility flags depend on, or from `from`, the history the rows
    /// before left; returns the rows' verdicts and the history they leave.
    fn estimate(
        &self,
        start: usize,
        columns: &mut [&mut [f64]],
        status: &mut [u32],
        from: Option<History>,
    ) -> Result<(Stepped, History)> {
        let time = |r: usize| read_row(self.table, self.cols, r).ok().map(|row| row.t_s);
        let mut last_t_s = start.checked_sub(1).and_then(time);
        let mut history = match from {
            Some(history) => history,
            None => {
                let first = start.saturating_sub(history::LEAD_IN);
                let (mut lead, mut elapsed_us, mut t_s) = (Vec::new(), Vec::new(), None);
                for row in (first..start).filter_map(|r| read_row(self.table, self.cols, r).ok()) {
                    elapsed_us.push(filter::elapsed_us(t_s, row.t_s));
                    t_s = Some(row.t_s);
                    lead.push(row.reading);
                }
                let mut history = History::default();
                // A lead-in from the first row is the whole's.
                let exact = history.lead_in(self.estimator, self.settings, &lead, &elapsed_us);
                if !(exact || first == 0) {
                    return Ok((Stepped::Deferred, History::default()));
                }
                history
            }
        };
        let mut elapsed = |t_s: f64| {
            let us = filter::elapsed_us(last_t_s, t_s);
            last_t_s = Some(t_s);
            us
        };
        if self.settings.filter {
            let rows = (start..start + status.len()).map(|r| {
                let row = read_row(self.table, self.cols, r)?;
                let us = elapsed(row.t_s);
                let e = history.step(self.estimator, self.settings, &row.reading, us);
                Ok((row, e))
            });
            let rows = rows.collect::<Result<_>>()?;
            return Ok((Stepped::Rows(rows), history));
        }
        let mut verdicts = Vec::with_capacity(status.len());
        for (i, word) in status.iter_mut().enumerate() {
            let row = read_row(self.table, self.cols, start + i)?;
            let us = elapsed(row.t_s);
            let e = history.step(self.estimator, self.settings, &row.reading, us);
            let (frame, verdict) = finish_row(&row, &e, self.cols.n);
            put_row(columns, i, row.t_s, &frame, self.cols.n, word);
            verdicts.push(verdict);
        }
        Ok((Stepped::Done(verdicts), history))
    }
}

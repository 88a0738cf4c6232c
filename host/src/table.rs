//! Reading the contract's CSV files (docs/interfaces.md "Files"): one header line,
//! columns found by name, numbers parsed with their place named on error.
//! Cells are cut at commas: the contract's cells are plain numbers and
//! names, with nothing to quote.

use std::path::{Path, PathBuf};

use estimator_core::tip_mm;
use nalgebra::Vector4;

use crate::{
    error::{Error, Result},
    input::{Input, MAX_CELL_BYTES, MAX_COLUMNS},
};

/// A CSV header: column names in file order.
#[derive(Debug, Clone)]
pub struct Header {
    path: PathBuf,
    names: Vec<String>,
}

impl Header {
    /// Parses the header line of `path` from its raw bytes.
    pub fn parse(path: &Path, line: &[u8]) -> Result<Self> {
        let text = std::str::from_utf8(line).map_err(|_| {
            Error::input(
                path,
                Some(1),
                None,
                "not a CSV file: the header is not text",
            )
        })?;
        if text.trim().is_empty() {
            return Err(Error::input(
                path,
                Some(1),
                None,
                "empty file: no header line",
            ));
        }
        if text.contains('\0') {
            return Err(Error::input(
                path,
                Some(1),
                None,
                "not a CSV file: binary data",
            ));
        }
        let names: Vec<String> = text.split(',').map(|s| s.trim().to_string()).collect();
        if names.len() > MAX_COLUMNS {
            let message = format!("more than {MAX_COLUMNS} columns");
            return Err(Error::input(
                path,
                Some(1),
                Some(MAX_COLUMNS as u64 + 1),
                message,
            ));
        }
        if let Some(i) = names.iter().position(|n| n.len() > MAX_CELL_BYTES) {
            let message = format!("a column name longer than {MAX_CELL_BYTES} bytes");
            return Err(Error::input(path, Some(1), Some(i as u64 + 1), message));
        }
        Ok(Self {
            path: path.to_path_buf(),
            names,
        })
    }

    /// Index of the column `name`, if present.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Index of the column `name`, or an error naming the file.
    pub fn require(&self, name: &str) -> Result<usize> {
        self.find(name).ok_or_else(|| {
            Error::input(
                &self.path,
                Some(1),
                None,
                format!("missing column '{name}'"),
            )
        })
    }

    /// Column count.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Whether the header has no columns (never, once parsed).
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// The column names.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The number of actuators the `v1_ul..`/`p1_kpa..` columns describe.
    pub fn actuator_columns(&self) -> usize {
        (1..)
            .take_while(|i| self.find(&format!("p{i}_kpa")).is_some())
            .count()
    }
}

/// A number kept from a column of `f64`.
pub trait Cast {
    /// Integers below this are exact in `Self` (2 to the precision).
    const EXACT_BELOW: u64;
    /// Powers of ten up to this are exact in `Self`.
    const EXACT_POWER_OF_TEN: usize;
    /// `x` as `Self`, rounded to nearest.
    fn of(x: f64) -> Self;
}

impl Cast for f64 {
    const EXACT_BELOW: u64 = 1 << 53;
    const EXACT_POWER_OF_TEN: usize = 22;
    fn of(x: f64) -> Self {
        x
    }
}

impl Cast for f32 {
    const EXACT_BELOW: u64 = 1 << 24;
    const EXACT_POWER_OF_TEN: usize = 10;
    fn of(x: f64) -> Self {
        x as f32
    }
}

/// A cell that is not a number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Malformed;

/// Parses a numeric cell (as `f32` straight from the decimal, where that is
/// what is kept, to round once); an empty cell is `None`.
pub fn parse_cell<T: fast_float2::FastFloat + Cast>(
    bytes: &[u8],
) -> std::result::Result<Option<T>, Malformed> {
    let trimmed = bytes.trim_ascii();
    if trimmed.is_empty() {
        return Ok(None);
    }
    match short_decimal::<T>(trimmed) {
        Some(x) => Ok(Some(T::of(x))),
        None => general(trimmed).map(Some),
    }
}

/// The general parser, apart: inlined, its frame made every cell's call
/// dearer, though a trial's cells never need it.
#[cold]
#[inline(never)]
fn general<T: fast_float2::FastFloat>(text: &[u8]) -> std::result::Result<T, Malformed> {
    fast_float2::parse::<T, _>(text).map_err(|_| Malformed)
}

/// Most digits [`short_decimal`] reads: their integer is below 2^53, exact
/// in an `f64`, and so is 10 to the power of as many decimals.
const SHORT_DIGITS: usize = 15;

/// `-?digits(.digits)?` of at most [`SHORT_DIGITS`] digits, the way a
/// trial's cells are written, whose digits as an integer `m` and whose
/// `10^decimals` are both exact in `T`: then `m / 10^decimals` is the
/// correctly rounded `T` (Clinger's fast path, as the general parser's
/// own first step). It is divided in `f64`, and for `f32` rounded again:
/// the quotient of two `f32`s rounded to 53 bits and then to 24 is the
/// quotient rounded once (53 ≥ 2·24 + 2; Figueroa 1995). Anything else is
/// `None`, for the general parser.
fn short_decimal<T: Cast>(text: &[u8]) -> Option<f64> {
    const POW10: [f64; SHORT_DIGITS + 1] = [
        1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
    ];
    let (negative, digits) = match text.split_first() {
        Some((b'-', rest)) => (true, rest),
        _ => (false, text),
    };
    // Digits and a point: no more than SHORT_DIGITS digits, so `m` is exact.
    if digits.len() > SHORT_DIGITS + 1 {
        return None;
    }
    let (mut m, mut point) = (0u64, None);
    for (i, &b) in digits.iter().enumerate() {
        let d = b.wrapping_sub(b'0');
        if d <= 9 {
            m = m * 10 + u64::from(d);
        } else if b == b'.' && point.is_none() {
            point = Some(i);
        } else {
            return None;
        }
    }
    let decimals = match point {
        // Digits on both sides of the point.
        Some(p) if p > 0 && p + 1 < digits.len() => digits.len() - p - 1,
        None if !digits.is_empty() && digits.len() <= SHORT_DIGITS => 0,
        _ => return None,
    };
    if m >= T::EXACT_BELOW || decimals > T::EXACT_POWER_OF_TEN {
        return None;
    }
    let x = m as f64 / POW10.get(decimals)?;
    Some(if negative { -x } else { x })
}

/// The error for a malformed cell.
pub fn malformed(path: &Path, line: u64, field: usize, header: &Header, bytes: &[u8]) -> Error {
    let name = header.names().get(field).map(String::as_str).unwrap_or("?");
    let shown = String::from_utf8_lossy(bytes);
    let shown: String = shown.chars().take(32).collect();
    Error::input(
        path,
        Some(line),
        Some(field as u64 + 1),
        format!("malformed number '{shown}' in column '{name}'"),
    )
}

/// Most bytes of rows a [`Table`] holds: calibrate, evaluate and plot keep
/// the whole file. The sample characterisations are under 1 MiB; this is
/// about 20 minutes of a monitor log at 200 Hz, 1.5 times as much memory.
/// A longer trial is estimated as a stream by `estimate`, which has no
/// such bound.
pub const MAX_TABLE_BYTES: usize = 64 << 20;

/// Bytes read at a time.
const BLOCK_BYTES: usize = 1 << 20;

/// A whole CSV file (characterisation, reference, estimates) in memory,
/// its cells' text end to end; or the same table given as columns (a
/// program's arrays), read through the same checks.
#[derive(Debug)]
pub struct Table {
    /// Where it came from (for columns, a name for them).
    pub path: PathBuf,
    /// Its header.
    pub header: Header,
    /// Every cell's bytes, row after row.
    text: Vec<u8>,
    /// Where each cell ends in `text`, `header.len()` per row.
    ends: Vec<u32>,
    /// Each row's 1-based line number and where it starts in `text`.
    rows: Vec<(u64, u32)>,
    /// The columns, when the table was given as columns (then `text`,
    /// `ends` and `rows` are empty).
    columns: Vec<Column>,
    /// Rows of `columns`.
    column_rows: usize,
}

/// One column of a table given as columns.
#[derive(Debug, Clone)]
pub enum Column {
    /// Numbers; NaN is an empty cell.
    Numbers(Vec<f64>),
    /// Cells as text, read as a file's cells are.
    Text(Vec<String>),
}

impl Column {
    fn len(&self) -> usize {
        match self {
            Self::Numbers(v) => v.len(),
            Self::Text(v) => v.len(),
        }
    }
}

impl Table {
    /// Reads `path`; an empty file, a header with no rows, rows of the
    /// wrong width, or more than [`MAX_TABLE_BYTES`] of them are errors.
    pub fn read(path: &Path) -> Result<Self> {
        let mut input = Input::open(path)?;
        let first = input.line()?.unwrap_or_default();
        let header = Header::parse(path, &first)?;
        let mut table = Self {
            path: path.to_path_buf(),
            header,
            text: Vec::new(),
            ends: Vec::new(),
            rows: Vec::new(),
            columns: Vec::new(),
            column_rows: 0,
        };
        while let Some(block) = input.block(BLOCK_BYTES)? {
            if table.text.len() + block.text.len() > MAX_TABLE_BYTES {
                let message = format!(
                    "more than {} MiB of rows: calibrate, evaluate and plot hold the whole file",
                    MAX_TABLE_BYTES >> 20
                );
                return Err(Error::input(path, Some(block.first_line), None, message));
            }
            for (line, bytes) in block.lines() {
                table.push(line, bytes)?;
            }
        }
        if table.rows.is_empty() {
            return Err(Error::input(
                path,
                Some(2),
                None,
                "no data rows after the header",
            ));
        }
        Ok(table)
    }

    /// A table of `columns` (name, cells), all of one length, called
    /// `name` in errors. Row `r` is named as line `r + 2`, where it would
    /// be in the CSV file of these columns; no rows is an error, as for a file.
    pub fn from_columns(name: &Path, columns: Vec<(String, Column)>) -> Result<Self> {
        let rows = columns.first().map_or(0, |(_, c)| c.len());
        if let Some((other, c)) = columns.iter().find(|(_, c)| c.len() != rows) {
            let first = columns.first().map(|(n, _)| n.as_str()).unwrap_or_default();
            let message = format!(
                "column '{other}' has {} rows, '{first}' has {rows}",
                c.len()
            );
            return Err(Error::input(name, None, None, message));
        }
        let (names, columns): (Vec<String>, Vec<Column>) = columns.into_iter().unzip();
        if names.is_empty() {
            return Err(Error::input(name, Some(1), None, "no columns"));
        }
        if rows == 0 {
            return Err(Error::input(
                name,
                Some(2),
                None,
                "no data rows after the header",
            ));
        }
        Ok(Self {
            path: name.to_path_buf(),
            header: Header {
                path: name.to_path_buf(),
                names,
            },
            text: Vec::new(),
            ends: Vec::new(),
            rows: Vec::new(),
            columns,
            column_rows: rows,
        })
    }

    fn push(&mut self, line: u64, bytes: &[u8]) -> Result<()> {
        let width = self.header.len();
        let fields = memchr::memchr_iter(b',', bytes).count() + 1;
        if fields != width {
            let message = format!("row has {fields} fields, the header has {width}");
            return Err(Error::input(&self.path, Some(line), None, message));
        }
        // MAX_TABLE_BYTES is far below u32::MAX.
        let offset = |text: &Vec<u8>| u32::try_from(text.len()).unwrap_or(u32::MAX);
        self.rows.push((line, offset(&self.text)));
        for (i, cell) in bytes.split(|&b| b == b',').enumerate() {
            if cell.len() > MAX_CELL_BYTES {
                let message = format!("a cell longer than {MAX_CELL_BYTES} bytes");
                return Err(Error::input(
                    &self.path,
                    Some(line),
                    Some(i as u64 + 1),
                    message,
                ));
            }
            self.text.extend_from_slice(cell);
            self.ends.push(offset(&self.text));
        }
        Ok(())
    }

    /// Rows.
    pub fn len(&self) -> usize {
        self.rows.len().max(self.column_rows)
    }

    /// Whether there are no rows (never, once read).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Row `row`'s 1-based line in the file (for columns, in their CSV file).
    pub fn line(&self, row: usize) -> Option<u64> {
        if !self.columns.is_empty() {
            return (row < self.column_rows).then_some(row as u64 + 2);
        }
        self.rows.get(row).map(|r| r.0)
    }

    /// The text of column `field` in row `row` (empty if there is none, or
    /// if the column is numbers).
    pub fn text(&self, row: usize, field: usize) -> &[u8] {
        if let Some(column) = self.columns.get(field) {
            return match column {
                Column::Text(cells) => cells.get(row).map_or(&[], |c| c.as_bytes()),
                Column::Numbers(_) => &[],
            };
        }
        let width = self.header.len();
        let Some(&(_, row_start)) = self.rows.get(row) else {
            return &[];
        };
        if field >= width {
            return &[];
        }
        let at = row * width + field;
        let start = match field {
            0 => row_start,
            _ => self.ends.get(at - 1).copied().unwrap_or(row_start),
        };
        let end = self.ends.get(at).copied().unwrap_or(start);
        self.text
            .get(start as usize..end as usize)
            .unwrap_or_default()
    }

    /// The numbers of column `field` in row `row`; empty is `None`.
    pub fn cell(&self, row: usize, field: usize) -> Result<Option<f64>> {
        self.cell_as(row, field)
    }

    /// Like [`Table::cell`], in `T`: a cell of text is parsed as `T`
    /// straight from its decimal (as [`parse_cell`]), one of numbers cast.
    pub fn cell_as<T: fast_float2::FastFloat + Cast>(
        &self,
        row: usize,
        field: usize,
    ) -> Result<Option<T>> {
        let Some(line) = self.line(row) else {
            return Ok(None);
        };
        if let Some(Column::Numbers(cells)) = self.columns.get(field) {
            return Ok(cells.get(row).filter(|x| !x.is_nan()).map(|&x| T::of(x)));
        }
        let bytes = self.text(row, field);
        parse_cell::<T>(bytes).map_err(|_| malformed(&self.path, line, field, &self.header, bytes))
    }

    /// Like [`Table::cell`], but an empty cell is an error.
    pub fn number(&self, row: usize, field: usize) -> Result<f64> {
        self.cell(row, field)?.ok_or_else(|| {
            let name = self.header.names().get(field).cloned().unwrap_or_default();
            Error::input(
                &self.path,
                self.line(row),
                Some(field as u64 + 1),
                format!("empty cell in column '{name}'"),
            )
        })
    }

    /// The reference tip deflection of every row, from the reference
    /// deflection columns (`dx_mm`, `dy_mm`, `thx_deg`, `thy_deg`) with a
    /// lever of `lever_mm`; `None` if a column is missing, an empty cell
    /// where one of a row's is.
    pub fn tip_from_deflection(&self, lever_mm: f64) -> Result<Option<Vec<Option<f64>>>> {
        let mut fields = [0; 4];
        for (f, name) in fields
            .iter_mut()
            .zip(["dx_mm", "dy_mm", "thx_deg", "thy_deg"])
        {
            match self.header.find(name) {
                Some(i) => *f = i,
                None => return Ok(None),
            }
        }
        (0..self.len())
            .map(|r| {
                let [dx, dy, thx, thy] = [
                    self.cell(r, fields[0])?,
                    self.cell(r, fields[1])?,
                    self.cell(r, fields[2])?,
                    self.cell(r, fields[3])?,
                ];
                Ok((|| {
                    let u = Vector4::new(dx?, dy?, thx?.to_radians(), thy?.to_radians());
                    Some(tip_mm(&u, lever_mm))
                })())
            })
            .collect::<Result<_>>()
            .map(Some)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What the general parser makes of `text`, as bits.
    fn general<T: fast_float2::FastFloat + Into<f64>>(text: &str) -> Option<u64> {
        fast_float2::parse::<T, _>(text)
            .ok()
            .map(|x| x.into().to_bits())
    }

    fn fast<T: fast_float2::FastFloat + Cast + Into<f64>>(text: &str) -> Option<u64> {
        parse_cell::<T>(text.as_bytes())
            .ok()
            .flatten()
            .map(|x| x.into().to_bits())
    }

    #[test]
    fn short_decimals_parse_as_the_general_parser_does() {
        let mut texts: Vec<String> = [
            "0",
            "-0",
            "-0.000",
            "0.01",
            "16777217",
            "16777217.5",
            "123456789012345",
            "1234567890123456",
            "9007199254740993",
            "0.000000000000001",
            "3.4028236e38",
            "1.",
            ".5",
            "-",
            "+1",
            "1e3",
            "--1",
            "1.2.3",
            "-.5",
            "1,5",
            "nan",
            "inf",
            "0x10",
        ]
        .map(String::from)
        .to_vec();
        // Every shape a trial's cells take: up to 9 digits before the point
        // and 10 after, signs, leading zeros.
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        for _ in 0..200_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let whole = (state % 1_000_000_000) >> ((state >> 40) & 31);
            let decimals = ((state >> 45) & 15) as usize % 11;
            let fraction = (state >> 50) % 10u64.pow(decimals as u32);
            let sign = if state >> 63 == 1 { "-" } else { "" };
            texts.push(match decimals {
                0 => format!("{sign}{whole}"),
                d => format!("{sign}{whole}.{fraction:0d$}"),
            });
        }
        for text in &texts {
            assert_eq!(fast::<f32>(text), general::<f32>(text), "{text} in f32");
            assert_eq!(fast::<f64>(text), general::<f64>(text), "{text} in f64");
        }
        // The cells of a trial take the short way.
        for text in ["141.2437", "-0.000004", "595.956", "12.34"] {
            assert!(short_decimal::<f32>(text.as_bytes()).is_some(), "{text}");
        }
    }

    fn place(e: Error) -> (Option<u64>, Option<u64>, String) {
        let (line, column, message) = e.input_place().expect("bad input");
        (line, column, message.to_string())
    }

    #[test]
    fn columns_read_as_their_csv_file_would() {
        let table = Table::from_columns(
            Path::new("<t>"),
            vec![
                ("a".into(), Column::Numbers(vec![1.5, f64::NAN, 3.0])),
                (
                    "b".into(),
                    Column::Text(vec!["2".into(), "".into(), "x".into()]),
                ),
            ],
        )
        .unwrap();
        assert_eq!(table.len(), 3);
        assert_eq!(table.cell(0, 0).unwrap(), Some(1.5));
        assert_eq!(table.cell(1, 0).unwrap(), None, "NaN is an empty cell");
        assert_eq!(table.cell_as::<f32>(0, 1).unwrap(), Some(2.0));
        assert_eq!(table.cell(1, 1).unwrap(), None);
        assert_eq!(table.text(2, 1), b"x");
        // Row r is line r + 2 of the CSV file.
        let (line, column, message) = place(table.cell(2, 1).unwrap_err());
        assert_eq!((line, column), (Some(4), Some(2)));
        assert_eq!(message, "malformed number 'x' in column 'b'");
        let (line, column, message) = place(table.number(1, 0).unwrap_err());
        assert_eq!(
            (line, column, message.as_str()),
            (Some(3), Some(1), "empty cell in column 'a'")
        );
    }

    #[test]
    fn columns_of_different_lengths_or_no_rows_are_refused() {
        let numbers = |n: usize| Column::Numbers(vec![0.0; n]);
        let e = Table::from_columns(
            Path::new("<t>"),
            vec![("a".into(), numbers(2)), ("b".into(), numbers(1))],
        );
        assert_eq!(place(e.unwrap_err()).2, "column 'b' has 1 rows, 'a' has 2");
        let e = Table::from_columns(Path::new("<t>"), vec![("a".into(), numbers(0))]);
        assert_eq!(
            place(e.unwrap_err()),
            (Some(2), None, "no data rows after the header".into())
        );
    }

    #[test]
    fn a_reference_tip_from_columns() {
        let column = |x: f64| Column::Numbers(vec![x, f64::NAN]);
        let table = Table::from_columns(
            Path::new("<r>"),
            ["dx_mm", "dy_mm", "thx_deg", "thy_deg"]
                .iter()
                .zip([column(0.3), column(0.4), column(0.0), column(0.0)])
                .map(|(n, c)| (n.to_string(), c))
                .collect(),
        )
        .unwrap();
        let tips = table.tip_from_deflection(10.0).unwrap().unwrap();
        assert_eq!(tips.len(), 2);
        assert!((tips[0].unwrap() - 0.5).abs() < 1e-12);
        assert_eq!(tips[1], None);
    }
}

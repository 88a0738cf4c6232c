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

/// A cell that is not a number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Malformed;

/// Parses a numeric cell (as `f32` straight from the decimal, where that is
/// what is kept, to round once); an empty cell is `None`.
pub fn parse_cell<T: fast_float2::FastFloat>(
    bytes: &[u8],
) -> std::result::Result<Option<T>, Malformed> {
    let trimmed = bytes.trim_ascii();
    if trimmed.is_empty() {
        return Ok(None);
    }
    match fast_float2::parse::<T, _>(trimmed) {
        Ok(x) => Ok(Some(x)),
        Err(_) => Err(Malformed),
    }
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
/// its cells' text end to end.
#[derive(Debug)]
pub struct Table {
    /// Where it came from.
    pub path: PathBuf,
    /// Its header.
    pub header: Header,
    /// Every cell's bytes, row after row.
    text: Vec<u8>,
    /// Where each cell ends in `text`, `header.len()` per row.
    ends: Vec<u32>,
    /// Each row's 1-based line number and where it starts in `text`.
    rows: Vec<(u64, u32)>,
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
        self.rows.len()
    }

    /// Whether there are no rows (never, once read).
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// Row `row`'s 1-based line in the file.
    pub fn line(&self, row: usize) -> Option<u64> {
        self.rows.get(row).map(|r| r.0)
    }

    /// The text of column `field` in row `row` (empty if there is none).
    pub fn text(&self, row: usize, field: usize) -> &[u8] {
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
        let Some(line) = self.line(row) else {
            return Ok(None);
        };
        let bytes = self.text(row, field);
        parse_cell::<f64>(bytes)
            .map_err(|_| malformed(&self.path, line, field, &self.header, bytes))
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
        (0..self.rows.len())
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

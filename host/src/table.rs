//! Reading the contract's CSV files (docs/interfaces.md "Files"): one header line,
//! columns found by name, numbers parsed with their place named on error.

use std::path::{Path, PathBuf};

use estimator_core::tip_mm;
use nalgebra::Vector4;

use crate::error::{Error, Result};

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
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .from_reader(text.as_bytes());
        let mut record = csv::StringRecord::new();
        match reader.read_record(&mut record) {
            Ok(true) => {}
            _ => return Err(Error::input(path, Some(1), None, "not a CSV header")),
        }
        Ok(Self {
            path: path.to_path_buf(),
            names: record.iter().map(|s| s.trim().to_string()).collect(),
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

/// A whole small CSV file (characterisation, reference, estimates) in memory.
#[derive(Debug)]
pub struct Table {
    /// Where it came from.
    pub path: PathBuf,
    /// Its header.
    pub header: Header,
    /// Data rows with their 1-based line numbers.
    pub rows: Vec<(u64, csv::ByteRecord)>,
}

impl Table {
    /// Reads `path`; an empty file, a header with no rows, or rows of the
    /// wrong width are errors.
    pub fn read(path: &Path) -> Result<Self> {
        let data = read_input(path)?;
        let (first, _) = split_header(&data);
        let header = Header::parse(path, first)?;
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(true)
            .from_reader(data.as_slice());
        let mut rows = Vec::new();
        let mut record = csv::ByteRecord::new();
        loop {
            match reader.read_byte_record(&mut record) {
                Ok(false) => break,
                Ok(true) => {
                    let line = record.position().map_or(0, |p| p.line());
                    rows.push((line, record.clone()));
                }
                Err(e) => return Err(csv_error(path, &e)),
            }
        }
        if rows.is_empty() {
            return Err(Error::input(
                path,
                Some(2),
                None,
                "no data rows after the header",
            ));
        }
        Ok(Self {
            path: path.to_path_buf(),
            header,
            rows,
        })
    }

    /// The numbers of column `field` in row `row`; empty is `None`.
    pub fn cell(&self, row: usize, field: usize) -> Result<Option<f64>> {
        let Some((line, record)) = self.rows.get(row) else {
            return Ok(None);
        };
        let bytes = record.get(field).unwrap_or_default();
        parse_cell::<f64>(bytes)
            .map_err(|_| malformed(&self.path, *line, field, &self.header, bytes))
    }

    /// Like [`Table::cell`], but an empty cell is an error.
    pub fn number(&self, row: usize, field: usize) -> Result<f64> {
        self.cell(row, field)?.ok_or_else(|| {
            let line = self.rows.get(row).map(|r| r.0);
            let name = self.header.names().get(field).cloned().unwrap_or_default();
            Error::input(
                &self.path,
                line,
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

/// Reads a whole input file, decompressing it if it is gzip (recordings
/// are often kept compressed; the sample set in this repository is).
pub fn read_input(path: &Path) -> Result<Vec<u8>> {
    let data = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    if !data.starts_with(&[0x1f, 0x8b]) {
        return Ok(data);
    }
    let mut out = Vec::with_capacity(data.len() * 4);
    std::io::Read::read_to_end(
        &mut flate2::read::MultiGzDecoder::new(data.as_slice()),
        &mut out,
    )
    .map_err(|e| Error::input(path, None, None, format!("corrupt gzip data: {e}")))?;
    Ok(out)
}

/// Splits raw CSV bytes into the header line (without its line ending) and the rest.
pub fn split_header(data: &[u8]) -> (&[u8], &[u8]) {
    match memchr::memchr(b'\n', data) {
        Some(i) => {
            let head = &data[..i];
            (head.strip_suffix(b"\r").unwrap_or(head), &data[i + 1..])
        }
        None => (data, &[]),
    }
}

/// A csv crate error as one line with its place.
pub fn csv_error(path: &Path, e: &csv::Error) -> Error {
    let line = e.position().map(|p| p.line());
    let message = match e.kind() {
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => {
            format!("row has {len} fields, the header has {expected_len}")
        }
        csv::ErrorKind::Utf8 { .. } => "not text (invalid UTF-8)".to_string(),
        _ => format!("not valid CSV: {e}"),
    };
    Error::input(path, line, None, message)
}

//! Bytes from outside, read with bounds. Every file `otosense` reads comes
//! through here: plain or gzip (told by its content), a block of whole
//! lines at a time, so that what is held never grows with the file. A line,
//! a run of blank lines or a gzip stream past its bound is refused with the
//! contract's one-line error (file, line, column; exit 3) as soon as the
//! bound is crossed, whatever follows: `/dev/zero`, a gzip bomb or a 50 MB
//! line cost the same few blocks of memory as a good file.

use std::{
    fs::File,
    io::{self, Read},
    path::{Path, PathBuf},
};

use flate2::read::MultiGzDecoder;

use crate::error::{Error, Result};

/// The longest line, header or row, line ending excluded. The widest row
/// the contract writes (a monitor log of 8 actuators, every status name
/// set) is under 4 KiB; 16 times that leaves room for other tools' columns.
pub const MAX_LINE_BYTES: usize = 64 * 1024;
/// Most columns of a header: ours have under 100 (8 actuators with every
/// estimate, reference and bound column); a reference from a motion-capture
/// export may carry hundreds of markers' columns beside them.
pub const MAX_COLUMNS: usize = 1024;
/// The longest cell or column name: a number is at most about 25
/// characters, and a `status` cell naming all 32 bits about 700.
pub const MAX_CELL_BYTES: usize = 1024;
/// Most bytes of blank lines in a row: blank lines are skipped, so without
/// a bound a stream of newlines would be read for ever without a row.
pub const MAX_BLANK_BYTES: usize = MAX_LINE_BYTES;
/// Gzip input may expand at most this many times over: recordings compress
/// 3–5 times, a monitor log with every reading constant under 40;
/// deflate's limit, a bomb's, is 1032.
pub const MAX_GZIP_RATIO: u64 = 100;
/// The ratio is checked once this much has come out, so that a short file's
/// header and first rows, which compress better, pass.
const GZIP_RATIO_AFTER_BYTES: u64 = 1 << 20;
/// Bytes asked of the file at a time.
const READ_BYTES: usize = 64 * 1024;

/// A reader that counts what it has read.
struct Counted<R> {
    inner: R,
    bytes: u64,
}

impl<R: Read> Read for Counted<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.bytes += n as u64;
        Ok(n)
    }
}

/// The file with its first bytes, read to tell gzip from plain, put back.
type Raw = Counted<io::Chain<io::Cursor<Vec<u8>>, File>>;

enum Stream {
    Plain(Raw),
    Gzip(Box<MultiGzDecoder<Raw>>),
}

/// A file's bytes, decompressed if it is gzip, with the gzip bound.
pub struct Source {
    path: PathBuf,
    stream: Stream,
    /// Bytes given out (decompressed).
    produced: u64,
}

impl Source {
    /// Opens `path`; gzip is recognised by its first two bytes.
    pub fn open(path: &Path) -> Result<Self> {
        let mut file = File::open(path).map_err(|e| Error::io(path, e))?;
        let mut magic = [0u8; 2];
        let mut n = 0;
        while n < magic.len() {
            match file.read(&mut magic[n..]) {
                Ok(0) => break,
                Ok(k) => n += k,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(Error::io(path, e)),
            }
        }
        let head = io::Cursor::new(magic[..n].to_vec());
        let raw = Counted {
            inner: head.chain(file),
            bytes: 0,
        };
        let stream = if magic[..n] == [0x1f, 0x8b] {
            Stream::Gzip(Box::new(MultiGzDecoder::new(raw)))
        } else {
            Stream::Plain(raw)
        };
        Ok(Self {
            path: path.to_path_buf(),
            stream,
            produced: 0,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Bytes taken from the file so far (compressed ones, for gzip).
    pub fn consumed(&self) -> u64 {
        match &self.stream {
            Stream::Plain(raw) => raw.bytes,
            Stream::Gzip(decoder) => decoder.get_ref().bytes,
        }
    }

    /// Reads into `buf` (0 at the end); `line` is where the reader is, for errors.
    pub fn read(&mut self, buf: &mut [u8], line: u64) -> Result<usize> {
        loop {
            let result = match &mut self.stream {
                Stream::Plain(raw) => raw.read(buf),
                Stream::Gzip(decoder) => decoder.read(buf),
            };
            match result {
                Ok(n) => {
                    self.produced += n as u64;
                    self.check_ratio(line)?;
                    return Ok(n);
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(self.read_error(e, line)),
            }
        }
    }

    fn check_ratio(&self, line: u64) -> Result<()> {
        let Stream::Gzip(decoder) = &self.stream else {
            return Ok(());
        };
        let consumed = decoder.get_ref().bytes;
        if self.produced > GZIP_RATIO_AFTER_BYTES + MAX_GZIP_RATIO.saturating_mul(consumed) {
            let message = format!(
                "gzip data expanding more than {MAX_GZIP_RATIO}-fold ({consumed} bytes to {}): not a recording",
                self.produced
            );
            return Err(Error::input(&self.path, Some(line), None, message));
        }
        Ok(())
    }

    /// A file's failure is I/O; a gzip stream's is bad input.
    fn read_error(&self, e: io::Error, line: u64) -> Error {
        let corrupt = matches!(self.stream, Stream::Gzip(_))
            && matches!(
                e.kind(),
                io::ErrorKind::InvalidData
                    | io::ErrorKind::InvalidInput
                    | io::ErrorKind::UnexpectedEof
            );
        if corrupt {
            Error::input(
                &self.path,
                Some(line),
                None,
                format!("corrupt gzip data: {e}"),
            )
        } else {
            Error::io(&self.path, e)
        }
    }

    /// The whole (decompressed) content, if it is at most `max` bytes;
    /// `what` names the kind of file in the error past that.
    pub fn read_at_most(&mut self, max: usize, what: &str) -> Result<Vec<u8>> {
        let mut data = Vec::new();
        let mut buf = vec![0u8; READ_BYTES];
        loop {
            let n = self.read(&mut buf, 1)?;
            if n == 0 {
                return Ok(data);
            }
            if data.len() + n > max {
                // The place of the first byte past the bound.
                data.extend_from_slice(&buf[..max - data.len() + 1]);
                let lines = memchr::memchr_iter(b'\n', &data).count() as u64;
                let line_start = memchr::memrchr(b'\n', &data).map_or(0, |i| i + 1);
                let column = String::from_utf8_lossy(&data[line_start..]).chars().count() as u64;
                let message = format!("larger than {} KiB: not {what}", max / 1024);
                return Err(Error::input(
                    &self.path,
                    Some(lines + 1),
                    Some(column),
                    message,
                ));
            }
            data.extend_from_slice(&buf[..n]);
        }
    }
}

/// Whole lines of a file, read as one piece.
#[derive(Debug, Default)]
pub struct Block {
    /// The number (1-based) of its first line.
    pub first_line: u64,
    /// The lines, each ending in `\n` but perhaps the file's last.
    pub text: Vec<u8>,
    /// Bytes taken from the file up to the end of this block (compressed
    /// ones, for gzip), for progress.
    pub consumed: u64,
}

impl Block {
    /// The non-blank lines with their numbers, without line endings.
    pub fn lines(&self) -> impl Iterator<Item = (u64, &[u8])> {
        lines(&self.text, self.first_line)
    }
}

/// The non-blank lines of `text` with their numbers, the first being
/// `first_line`, without line endings.
pub fn lines(text: &[u8], first_line: u64) -> impl Iterator<Item = (u64, &[u8])> {
    let ends = memchr::memchr_iter(b'\n', text).chain(std::iter::once(text.len()));
    let mut start = 0;
    ends.enumerate().filter_map(move |(k, end)| {
        let line = text.get(start..end).unwrap_or_default();
        start = end + 1;
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        (!line.trim_ascii().is_empty()).then_some((first_line + k as u64, line))
    })
}

/// A file read line by line, in blocks, with the bounds on lines.
pub struct Input {
    source: Source,
    /// Bytes read past the last whole line.
    carry: Vec<u8>,
    /// The number of the line `carry` starts.
    line: u64,
    /// Bytes of blank lines since the last line with data.
    blank_run: usize,
    eof: bool,
}

impl Input {
    /// Opens `path`.
    pub fn open(path: &Path) -> Result<Self> {
        Ok(Self {
            source: Source::open(path)?,
            carry: Vec::new(),
            line: 1,
            blank_run: 0,
            eof: false,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        self.source.path()
    }

    /// The next line, without its line ending, blank or not (a header is
    /// read this way); `None` at the end of the file.
    pub fn line(&mut self) -> Result<Option<Vec<u8>>> {
        let mut searched = 0;
        loop {
            if let Some(i) = memchr::memchr(b'\n', &self.carry[searched..]) {
                let end = searched + i;
                let rest = self.carry.split_off(end + 1);
                let mut line = std::mem::replace(&mut self.carry, rest);
                line.truncate(end);
                return self.take_line(line).map(Some);
            }
            searched = self.carry.len();
            self.check_partial()?;
            if self.eof {
                if self.carry.is_empty() {
                    return Ok(None);
                }
                let line = std::mem::take(&mut self.carry);
                return self.take_line(line).map(Some);
            }
            let mut carry = std::mem::take(&mut self.carry);
            let result = self.fill(&mut carry);
            self.carry = carry;
            result?;
        }
    }

    fn take_line(&mut self, mut line: Vec<u8>) -> Result<Vec<u8>> {
        if line.last() == Some(&b'\r') {
            line.pop();
        }
        check_length(self.path(), self.line, &line)?;
        self.line += 1;
        Ok(line)
    }

    /// The next lines, at least `target` bytes of them unless the file
    /// ends; `None` at the end.
    pub fn block(&mut self, target: usize) -> Result<Option<Block>> {
        // Past MAX_LINE_BYTES without a line end, the line is too long.
        let target = target.max(MAX_LINE_BYTES + 2);
        let mut text = std::mem::take(&mut self.carry);
        text.reserve((target + READ_BYTES).saturating_sub(text.len()));
        while text.len() < target && !self.eof {
            self.fill(&mut text)?;
        }
        if text.is_empty() {
            return Ok(None);
        }
        let cut = if self.eof {
            text.len()
        } else {
            memchr::memrchr(b'\n', &text).map_or(0, |i| i + 1)
        };
        self.carry = text.split_off(cut);
        let first_line = self.line;
        self.line += self.scan(&text, first_line)?;
        self.check_partial()?;
        Ok(Some(Block {
            first_line,
            text,
            consumed: self.source.consumed(),
        }))
    }

    /// Reads more into `text`.
    fn fill(&mut self, text: &mut Vec<u8>) -> Result<()> {
        let len = text.len();
        text.resize(len + READ_BYTES, 0);
        let read = self.source.read(&mut text[len..], self.line);
        let n = *read.as_ref().unwrap_or(&0);
        text.truncate(len + n);
        read?;
        self.eof = n == 0;
        Ok(())
    }

    /// The line being read, not yet ended, must not be too long already.
    fn check_partial(&self) -> Result<()> {
        check_length(self.path(), self.line, &self.carry)
    }

    /// Checks every line of `text` (whole lines, the first numbered
    /// `first_line`); returns how many line ends it holds.
    fn scan(&mut self, text: &[u8], first_line: u64) -> Result<u64> {
        let mut start = 0;
        let mut line = first_line;
        for end in memchr::memchr_iter(b'\n', text) {
            self.check_line(text.get(start..end).unwrap_or_default(), line)?;
            start = end + 1;
            line += 1;
        }
        // The file's last line, without a line end.
        if let Some(last) = text.get(start..).filter(|l| !l.is_empty()) {
            self.check_line(last, line)?;
        }
        Ok(line - first_line)
    }

    fn check_line(&mut self, bytes: &[u8], line: u64) -> Result<()> {
        let bytes = bytes.strip_suffix(b"\r").unwrap_or(bytes);
        check_length(self.source.path(), line, bytes)?;
        if !bytes.trim_ascii().is_empty() {
            self.blank_run = 0;
            return Ok(());
        }
        self.blank_run += bytes.len() + 1;
        if self.blank_run > MAX_BLANK_BYTES {
            let message = format!("more than {MAX_BLANK_BYTES} bytes of blank lines in a row");
            return Err(Error::input(self.path(), Some(line), None, message));
        }
        Ok(())
    }
}

/// A line (or the start of one) longer than [`MAX_LINE_BYTES`] is refused
/// at the column where it crossed the bound.
fn check_length(path: &Path, line: u64, bytes: &[u8]) -> Result<()> {
    let Some(head) = bytes.get(..MAX_LINE_BYTES + 1) else {
        return Ok(());
    };
    let column = memchr::memchr_iter(b',', head).count() as u64 + 1;
    let message = if head.contains(&0) {
        "not a CSV file: binary data".to_string()
    } else {
        format!("line longer than {MAX_LINE_BYTES} bytes")
    };
    Err(Error::input(path, Some(line), Some(column), message))
}

#[cfg(test)]
mod tests {
    use std::io::Write;

    use super::*;

    fn file(bytes: &[u8]) -> tempfile::NamedTempFile {
        let mut f = tempfile::NamedTempFile::new().unwrap();
        f.write_all(bytes).unwrap();
        f
    }

    fn gzip(bytes: &[u8]) -> Vec<u8> {
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
        e.write_all(bytes).unwrap();
        e.finish().unwrap()
    }

    fn all_lines(path: &Path, target: usize) -> Result<Vec<(u64, Vec<u8>)>> {
        let mut input = Input::open(path)?;
        let mut out = vec![(1, input.line()?.unwrap_or_default())];
        while let Some(block) = input.block(target)? {
            out.extend(block.lines().map(|(n, l)| (n, l.to_vec())));
        }
        Ok(out)
    }

    /// `(line, column, message)` of a bad-input error.
    fn place(e: Error) -> (Option<u64>, Option<u64>, String) {
        let (line, column, message) = e.input_place().expect("bad input");
        (line, column, message.to_string())
    }

    #[test]
    fn lines_keep_their_numbers_across_blocks_plain_and_gzip() {
        let mut text = b"h\r\n".to_vec();
        for i in 0..100_000 {
            text.extend(format!("{i},x\n").as_bytes());
            if i % 1000 == 0 {
                text.extend(b"\n  \n");
            }
        }
        text.extend(b"last");
        for bytes in [text.clone(), gzip(&text)] {
            let f = file(&bytes);
            let lines = all_lines(f.path(), 1).unwrap();
            assert_eq!(lines[0], (1, b"h".to_vec()));
            assert_eq!(lines.len(), 100_002);
            // Row i is on line 2 + i + 2 * (blank pairs before it).
            let (n, row) = &lines[5002];
            assert_eq!(row, b"5001,x");
            assert_eq!(*n, 2 + 5001 + 2 * 6);
            assert_eq!(lines.last().unwrap().1, b"last");
        }
    }

    #[test]
    fn a_line_too_long_is_refused_at_its_place_before_it_ends() {
        let mut text = b"a,b\n1,2\n3,".to_vec();
        text.extend(vec![b'9'; 3 * MAX_LINE_BYTES]);
        let f = file(&text);
        let (line, column, message) = place(all_lines(f.path(), 1).unwrap_err());
        assert_eq!((line, column), (Some(3), Some(2)));
        assert!(
            message.contains("line longer than 65536 bytes"),
            "{message}"
        );
        // A header too long, and binary data.
        let f = file(&vec![0u8; 2 * MAX_LINE_BYTES]);
        let (line, column, message) = place(all_lines(f.path(), 1).unwrap_err());
        assert_eq!((line, column), (Some(1), Some(1)));
        assert_eq!(message, "not a CSV file: binary data");
    }

    #[test]
    fn a_line_at_the_bound_passes() {
        let mut text = b"h\n".to_vec();
        text.extend(vec![b'1'; MAX_LINE_BYTES]);
        text.extend(b"\r\n2\n");
        let f = file(&text);
        let lines = all_lines(f.path(), 1).unwrap();
        assert_eq!(lines[1].1.len(), MAX_LINE_BYTES);
        assert_eq!(lines[2], (3, b"2".to_vec()));
    }

    #[test]
    fn endless_blank_lines_are_refused() {
        let mut text = b"h\n1\n".to_vec();
        text.extend(vec![b'\n'; MAX_BLANK_BYTES + 1]);
        text.extend(b"2\n");
        let f = file(&text);
        let (line, _, message) = place(all_lines(f.path(), 1).unwrap_err());
        assert_eq!(line, Some(3 + MAX_BLANK_BYTES as u64));
        assert!(message.contains("blank lines"), "{message}");
    }

    #[test]
    fn a_gzip_bomb_is_refused_early() {
        let bomb = gzip(&vec![b'\n'; 64 << 20]);
        let f = file(&bomb);
        let mut source = Source::open(f.path()).unwrap();
        let mut buf = vec![0; 1 << 16];
        let mut total = 0;
        let e = loop {
            match source.read(&mut buf, 7) {
                Ok(n) => total += n,
                Err(e) => break e,
            }
        };
        // The decoder reads 32 KiB of its input at a time.
        assert!(total < 8 << 20, "{total} bytes out before the refusal");
        let (line, _, message) = place(e);
        assert_eq!(line, Some(7));
        assert!(
            message.contains("expanding more than 100-fold"),
            "{message}"
        );
    }

    #[test]
    fn corrupt_gzip_is_bad_input() {
        let mut bytes = gzip(b"t_s\n1\n2\n");
        let n = bytes.len();
        bytes.truncate(n - 6);
        let f = file(&bytes);
        let (_, _, message) = place(all_lines(f.path(), 1).unwrap_err());
        assert!(message.starts_with("corrupt gzip data"), "{message}");
    }

    #[test]
    fn read_at_most_refuses_more() {
        let f = file(&[b'x'; 5000]);
        let mut source = Source::open(f.path()).unwrap();
        let (line, column, message) = place(source.read_at_most(4096, "a thing").unwrap_err());
        assert_eq!((line, column), (Some(1), Some(4097)));
        assert_eq!(message, "larger than 4 KiB: not a thing");
        let mut source = Source::open(f.path()).unwrap();
        assert_eq!(source.read_at_most(5000, "a thing").unwrap().len(), 5000);
    }
}

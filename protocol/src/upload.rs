//! Calibration upload: the host splits an opaque blob into
//! `CalibrationBegin`, `CalibrationChunk`… and `CalibrationCommit`
//! ([`upload_messages`]); the device puts it back together
//! ([`UploadAssembler`]) and, on commit, hands the blob to whoever decodes
//! calibrations. Chunks go strictly in order and any refusal abandons the
//! upload, so the device needs no bookkeeping beyond one counter: the host
//! retries by starting again.

use crate::frame::CRC32;
use crate::message::{CHUNK_MAX, HostMessage, MAX_CALIBRATION_BYTES, RefuseReason};

/// Device side: assembles one upload into a buffer of `N` bytes.
///
/// `N` bounds the blob (as does [`MAX_CALIBRATION_BYTES`]); `new` is `const`,
/// so the buffer can live in a `static` rather than on the stack.
pub struct UploadAssembler<const N: usize> {
    buf: [u8; N],
    state: State,
}

#[derive(Clone, Copy)]
enum State {
    Idle,
    Receiving {
        total: usize,
        crc32: u32,
        received: usize,
    },
}

impl<const N: usize> Default for UploadAssembler<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> UploadAssembler<N> {
    /// No upload in progress.
    pub const fn new() -> Self {
        Self {
            buf: [0; N],
            state: State::Idle,
        }
    }

    /// `CalibrationBegin`: start an upload, abandoning any unfinished one.
    pub fn begin(&mut self, total_len: u32, crc32: u32) -> Result<(), RefuseReason> {
        self.state = State::Idle;
        let total = usize::try_from(total_len).map_err(|_| RefuseReason::BadLength)?;
        if total == 0 || total > N || total > MAX_CALIBRATION_BYTES {
            return Err(RefuseReason::BadLength);
        }
        self.state = State::Receiving {
            total,
            crc32,
            received: 0,
        };
        Ok(())
    }

    /// `CalibrationChunk`: the next `data`, which must start at `offset` = bytes so far.
    pub fn chunk(&mut self, offset: u32, data: &[u8]) -> Result<(), RefuseReason> {
        let result = self.store(offset, data);
        if result.is_err() {
            self.state = State::Idle;
        }
        result
    }

    /// `CalibrationCommit`: the whole blob, once its length and CRC check out.
    /// The upload is over either way.
    pub fn commit(&mut self) -> Result<&[u8], RefuseReason> {
        let state = core::mem::replace(&mut self.state, State::Idle);
        let State::Receiving {
            total,
            crc32,
            received,
        } = state
        else {
            return Err(RefuseReason::OutOfOrder);
        };
        if received != total {
            return Err(RefuseReason::BadLength);
        }
        let blob = self.buf.get(..total).ok_or(RefuseReason::BadLength)?;
        if CRC32.checksum(blob) != crc32 {
            return Err(RefuseReason::BadCrc);
        }
        Ok(blob)
    }

    fn store(&mut self, offset: u32, data: &[u8]) -> Result<(), RefuseReason> {
        let State::Receiving {
            total, received, ..
        } = &mut self.state
        else {
            return Err(RefuseReason::OutOfOrder);
        };
        if usize::try_from(offset) != Ok(*received) {
            return Err(RefuseReason::OutOfOrder);
        }
        let end = *received + data.len();
        if end > *total {
            return Err(RefuseReason::BadLength);
        }
        let slot = self
            .buf
            .get_mut(*received..end)
            .ok_or(RefuseReason::BadLength)?;
        slot.copy_from_slice(data);
        *received = end;
        Ok(())
    }
}

/// Host side: a blob that cannot be uploaded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UploadError {
    /// Nothing to upload.
    Empty,
    /// More than [`MAX_CALIBRATION_BYTES`].
    TooLarge,
}

/// Host side: the messages that upload `blob`, in order: one
/// `CalibrationBegin`, one `CalibrationChunk` per [`CHUNK_MAX`] bytes, one
/// `CalibrationCommit`.
pub fn upload_messages(blob: &[u8]) -> Result<UploadMessages<'_>, UploadError> {
    if blob.is_empty() {
        return Err(UploadError::Empty);
    }
    if blob.len() > MAX_CALIBRATION_BYTES {
        return Err(UploadError::TooLarge);
    }
    Ok(UploadMessages {
        blob,
        sent: None,
        done: false,
    })
}

/// Iterator returned by [`upload_messages`].
pub struct UploadMessages<'a> {
    blob: &'a [u8],
    /// `None` before the begin; then the bytes sent in chunks.
    sent: Option<usize>,
    done: bool,
}

impl Iterator for UploadMessages<'_> {
    type Item = HostMessage;

    fn next(&mut self) -> Option<HostMessage> {
        if self.done {
            return None;
        }
        let Some(sent) = self.sent else {
            self.sent = Some(0);
            return Some(HostMessage::CalibrationBegin {
                // `upload_messages` bounded the length to MAX_CALIBRATION_BYTES.
                total_len: u32::try_from(self.blob.len()).ok()?,
                crc32: CRC32.checksum(self.blob),
            });
        };
        let rest = self.blob.get(sent..).unwrap_or_default();
        if rest.is_empty() {
            self.done = true;
            return Some(HostMessage::CalibrationCommit);
        }
        let piece = rest.get(..CHUNK_MAX).unwrap_or(rest);
        self.sent = Some(sent + piece.len());
        Some(HostMessage::CalibrationChunk {
            offset: u32::try_from(sent).ok()?,
            data: heapless::Vec::from_slice(piece).ok()?,
        })
    }
}

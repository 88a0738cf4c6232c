//! A streaming frame decoder over a fixed buffer.
//!
//! postcard's `CobsAccumulator` was the first choice, but it does not fit:
//! when a frame overflows its buffer mid-frame it restarts on the rest of that
//! frame instead of skipping to the next 0x00, it has no CRC, and it reports
//! COBS and decode failures alike. The accumulation itself is a few lines;
//! COBS decoding is the `cobs` crate's and the CRC and message checks are
//! [`decode`]'s.

use core::marker::PhantomData;

use crate::frame::{FrameError, Message, decode};

/// Counts of what the decoder has seen, for the host to display.
/// The counters wrap at `u32::MAX`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecoderStats {
    /// Frames decoded into messages.
    pub frames_ok: u32,
    /// Frames that were not valid COBS (often garbage, or a frame joined to garbage).
    pub cobs_errors: u32,
    /// Frames whose CRC did not match, or too short to hold one.
    pub crc_errors: u32,
    /// Frames longer than the buffer, skipped.
    pub overlong: u32,
    /// Frames with a good CRC that are not a message of this type.
    pub decode_errors: u32,
}

/// Splits a byte stream at 0x00 and decodes each frame into an `M`.
///
/// `N` is the longest frame accepted, terminator included:
/// `Decoder<DeviceMessage, MAX_DEVICE_FRAME_LEN>` on the host,
/// `Decoder<HostMessage, MAX_HOST_FRAME_LEN>` on the device. Every 0x00 ends
/// a frame, so after any garbage the decoder is back in step at the next
/// 0x00; empty frames (0x00 0x00) are ignored, so a sender may put a 0x00
/// before its first frame to close whatever the receiver had half-read.
pub struct Decoder<M, const N: usize> {
    buf: [u8; N],
    len: usize,
    overlong: bool,
    stats: DecoderStats,
    _message: PhantomData<fn() -> M>,
}

impl<M: Message, const N: usize> Default for Decoder<M, N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<M: Message, const N: usize> Decoder<M, N> {
    /// An empty decoder; `const` so that it can live in a `static`.
    pub const fn new() -> Self {
        Self {
            buf: [0; N],
            len: 0,
            overlong: false,
            stats: DecoderStats {
                frames_ok: 0,
                cobs_errors: 0,
                crc_errors: 0,
                overlong: 0,
                decode_errors: 0,
            },
            _message: PhantomData,
        }
    }

    /// Take one byte; at the end of a non-empty frame, its outcome.
    pub fn feed(&mut self, byte: u8) -> Option<Result<M, FrameError>> {
        if byte != 0 {
            self.store(byte);
            return None;
        }
        let len = core::mem::take(&mut self.len);
        let result = if core::mem::take(&mut self.overlong) {
            Err(FrameError::Overlong)
        } else if len == 0 {
            return None;
        } else {
            decode(self.buf.get_mut(..len)?)
        };
        self.count(&result);
        Some(result)
    }

    /// Take a chunk of the stream; yields each frame's outcome as it completes.
    /// A frame cut by the end of `bytes` goes on in the next call. Bytes are
    /// taken as the iterator advances: run it to the end.
    pub fn push<'a>(
        &'a mut self,
        bytes: &'a [u8],
    ) -> impl Iterator<Item = Result<M, FrameError>> + 'a {
        bytes.iter().filter_map(|&b| self.feed(b))
    }

    /// What has been seen so far.
    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    fn store(&mut self, byte: u8) {
        // One byte of `buf` stays free: `N` counts the terminator, which is not stored.
        match self.buf.get_mut(self.len) {
            Some(slot) if !self.overlong && self.len + 1 < N => {
                *slot = byte;
                self.len += 1;
            }
            _ => self.overlong = true,
        }
    }

    fn count(&mut self, result: &Result<M, FrameError>) {
        let s = &mut self.stats;
        let counter = match result {
            Ok(_) => &mut s.frames_ok,
            Err(FrameError::Overlong) => &mut s.overlong,
            Err(FrameError::Cobs) => &mut s.cobs_errors,
            Err(FrameError::Crc) => &mut s.crc_errors,
            Err(FrameError::Decode) => &mut s.decode_errors,
        };
        *counter = counter.wrapping_add(1);
    }
}

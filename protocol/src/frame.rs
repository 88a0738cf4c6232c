//! Framing: `COBS(postcard(message) ++ CRC-32 little-endian) ++ 0x00`.
//!
//! Encoding is one pass through postcard's own flavors (CRC, then COBS, into
//! the caller's buffer). Decoding checks the CRC over the exact payload bytes
//! *before* deserializing, rather than through postcard's CRC deserializer,
//! which deserializes first and ignores bytes after the CRC: this way a
//! corrupted frame is reported as a CRC (or COBS) error rather than as
//! whatever postcard trips on, the CRC covers exactly the bytes that are
//! deserialized, and no trailing byte goes unnoticed.

use crc::{CRC_32_ISO_HDLC, Crc};
use postcard::heapless_v0_9::ser::HVec;
use postcard::ser_flavors::{Cobs, Flavor, Slice, crc::CrcModifier};
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::message::{DeviceMessage, HostMessage};
use crate::size::{CRC_LEN, MAX_DEVICE_FRAME_LEN, MAX_HOST_FRAME_LEN};

/// CRC-32/ISO-HDLC (the zlib/Ethernet CRC), for frames and calibration blobs.
pub(crate) static CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

/// Encoding failed: the output buffer cannot hold the frame. Buffers of
/// [`Message::MAX_FRAME_LEN`] bytes always can; for these message types
/// (bounded strings and vectors only) this is the one error postcard can raise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BufferTooSmall;

/// Why a received frame was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// Longer than the decoder's buffer; skipped up to its 0x00.
    Overlong,
    /// Not valid COBS.
    Cobs,
    /// Shorter than a CRC, or the CRC does not match.
    Crc,
    /// The CRC matched but the payload is not a message of this direction
    /// (unknown variant, bad length, bad UTF-8, trailing bytes): typically a
    /// peer of another protocol version.
    Decode,
}

/// A message type that travels in frames: [`DeviceMessage`] or [`HostMessage`].
///
/// Sealed, so that only whole messages (not their parts) are framed.
pub trait Message: Serialize + DeserializeOwned + sealed::Sealed {
    /// Longest frame of this type, terminator included.
    const MAX_FRAME_LEN: usize;
}

impl Message for DeviceMessage {
    const MAX_FRAME_LEN: usize = MAX_DEVICE_FRAME_LEN;
}

impl Message for HostMessage {
    const MAX_FRAME_LEN: usize = MAX_HOST_FRAME_LEN;
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for crate::DeviceMessage {}
    impl Sealed for crate::HostMessage {}
}

/// Encode `msg` as one frame into `buf`; returns the frame, terminator included.
pub fn encode<'a, M: Message>(msg: &M, buf: &'a mut [u8]) -> Result<&'a [u8], BufferTooSmall> {
    let frame = serialize(msg, Slice::new(buf))?;
    Ok(frame)
}

/// Encode `msg` as one frame into an owned buffer, e.g. for a transmit queue.
pub fn encode_vec<M: Message, const N: usize>(
    msg: &M,
) -> Result<heapless::Vec<u8, N>, BufferTooSmall> {
    serialize(msg, HVec::<N>::new())
}

fn serialize<M, F>(msg: &M, out: F) -> Result<<F as Flavor>::Output, BufferTooSmall>
where
    M: Message,
    F: Flavor + core::ops::IndexMut<usize, Output = u8>,
{
    let cobs = Cobs::try_new(out).map_err(|_| BufferTooSmall)?;
    postcard::serialize_with_flavor(msg, CrcModifier::new(cobs, CRC32.digest()))
        .map_err(|_| BufferTooSmall)
}

/// Decode one complete frame in place; the trailing 0x00 is optional.
pub fn decode<M: Message>(frame: &mut [u8]) -> Result<M, FrameError> {
    let body = match frame.split_last_mut() {
        Some((0, body)) => body,
        _ => frame,
    };
    if body.is_empty() || body.contains(&0) {
        return Err(FrameError::Cobs);
    }
    let n = cobs::decode_in_place(body).map_err(|_| FrameError::Cobs)?;
    let decoded = body.get(..n).ok_or(FrameError::Cobs)?;
    let (payload, crc) = decoded
        .split_last_chunk::<CRC_LEN>()
        .ok_or(FrameError::Crc)?;
    if CRC32.checksum(payload) != u32::from_le_bytes(*crc) {
        return Err(FrameError::Crc);
    }
    match postcard::take_from_bytes::<M>(payload) {
        Ok((msg, [])) => Ok(msg),
        _ => Err(FrameError::Decode),
    }
}

//! Worst-case sizes on the wire, computed from postcard's rules so that
//! buffers can be sized at compile time. The tests encode the largest message
//! of each direction and check these numbers byte for byte.

use crate::message::{
    CHUNK_MAX, FIRMWARE_VERSION_MAX, LOG_TEXT_MAX, MAX_ACTUATORS, REFUSE_DETAIL_MAX,
};

/// Bytes of the CRC-32 after the postcard payload.
pub const CRC_LEN: usize = 4;

/// Longest postcard encoding of a [`DeviceMessage`](crate::DeviceMessage): an `Estimate`.
pub const MAX_DEVICE_MESSAGE_LEN: usize = max(&[
    HELLO,
    ESTIMATE,
    FAULT,
    LOG,
    CAL_ACK,
    CAL_REFUSED,
    SETTINGS_ACK,
    PONG,
    SETTINGS_REFUSED,
    STATE,
    TAG,
]);
/// Longest postcard encoding of a [`HostMessage`](crate::HostMessage): a `CalibrationChunk`.
pub const MAX_HOST_MESSAGE_LEN: usize = max(&[
    H_HELLO,
    PING,
    START,
    STOP,
    SET_SETTINGS,
    CAL_BEGIN,
    CAL_CHUNK,
    CAL_COMMIT,
    TAG,
]);

/// Longest frame the device sends, terminator included.
pub const MAX_DEVICE_FRAME_LEN: usize = frame_len(MAX_DEVICE_MESSAGE_LEN);
/// Longest frame the host sends, terminator included.
pub const MAX_HOST_FRAME_LEN: usize = frame_len(MAX_HOST_MESSAGE_LEN);
/// Longest frame of either direction, terminator included: a decoder of this
/// size takes every valid frame.
pub const MAX_FRAME_LEN: usize = max(&[MAX_DEVICE_FRAME_LEN, MAX_HOST_FRAME_LEN]);

/// Frame length for a message of `message_len` bytes: message and CRC, COBS
/// encoded, then the 0x00. postcard's streaming COBS encoder starts a new
/// block after every run of 254 non-zero bytes, even at the very end, so the
/// overhead is `1 + n / 254`, one more than `cobs::max_encoding_length` when
/// `n` is a multiple of 254.
const fn frame_len(message_len: usize) -> usize {
    let n = message_len + CRC_LEN;
    n + 1 + n / 254 + 1
}

/// Bytes of a LEB128 varint holding `v` (postcard's lengths and integers).
const fn varint(v: usize) -> usize {
    let mut bytes = 1;
    let mut rest = v >> 7;
    while rest != 0 {
        bytes += 1;
        rest >>= 7;
    }
    bytes
}

const fn max(values: &[usize]) -> usize {
    let mut m = 0;
    let mut i = 0;
    while i < values.len() {
        if values[i] > m {
            m = values[i];
        }
        i += 1;
    }
    m
}

// Scalars: varints take ceil(bits / 7) bytes at their largest.
const U8: usize = 1;
const BOOL: usize = 1;
const F32: usize = 4;
const U16: usize = 3;
const U32: usize = 5;
const U64: usize = 10;
/// Every enum here has fewer than 128 variants: a one-byte discriminant.
const TAG: usize = 1;

const fn vec(n: usize, item: usize) -> usize {
    varint(n) + n * item
}

const PER_ACTUATOR: usize = vec(MAX_ACTUATORS, F32);
const WRENCH: usize = 4 * F32;
const DEFLECTION: usize = 4 * F32;
const SETTINGS: usize = (TAG + F32) + 4 * F32 + BOOL;
/// `InvalidCalibration(String<64>)`, the longest reason.
const REFUSE_REASON: usize = TAG + vec(REFUSE_DETAIL_MAX, U8);

const HELLO: usize = TAG + U16 + vec(FIRMWARE_VERSION_MAX, U8) + U32 + U8;
const ESTIMATE: usize = TAG
    + U32
    + U64
    + 3 * PER_ACTUATOR
    + U8
    + WRENCH
    + DEFLECTION
    + F32
    + F32
    + WRENCH
    + DEFLECTION
    + BOOL
    + U32
    + U32;
const FAULT: usize = TAG + U64 + 3 * U32;
const LOG: usize = TAG + U64 + TAG + vec(LOG_TEXT_MAX, U8);
const CAL_ACK: usize = TAG + U32;
const CAL_REFUSED: usize = TAG + REFUSE_REASON;
const SETTINGS_ACK: usize = TAG;
const PONG: usize = TAG + U32;
const SETTINGS_REFUSED: usize = TAG + vec(REFUSE_DETAIL_MAX, U8);
const STATE: usize = TAG + U64 + SETTINGS + U32 + TAG + TAG;

const H_HELLO: usize = TAG;
const PING: usize = TAG + U32;
const START: usize = TAG;
const STOP: usize = TAG;
const SET_SETTINGS: usize = TAG + SETTINGS;
const CAL_BEGIN: usize = TAG + U32 + U32;
const CAL_CHUNK: usize = TAG + U32 + vec(CHUNK_MAX, U8);
const CAL_COMMIT: usize = TAG;

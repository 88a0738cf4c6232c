//! The otosense wire protocol: the messages between the device and the host,
//! and how they are framed on a byte stream (USB CDC serial, or a
//! pseudo-terminal to the virtual rig).
//!
//! A frame is `COBS(postcard(message) ++ CRC-32) ++ 0x00`; `docs/wire-format.md`
//! in the repository gives the bytes. No heap and no `std`, so the firmware
//! and the host share this one crate.
//!
//! ```
//! use protocol::{Decoder, HostMessage, MAX_HOST_FRAME_LEN, encode};
//!
//! let mut buf = [0u8; MAX_HOST_FRAME_LEN];
//! let frame = encode(&HostMessage::Ping { nonce: 1 }, &mut buf).unwrap();
//!
//! let mut decoder = Decoder::<HostMessage, MAX_HOST_FRAME_LEN>::new();
//! let mut got = decoder.push(frame);
//! assert_eq!(got.next(), Some(Ok(HostMessage::Ping { nonce: 1 })));
//! ```
#![no_std]

mod convert;
mod decoder;
mod frame;
mod message;
mod reset;
mod size;
pub mod status;
mod upload;

pub use convert::per_actuator;
pub use decoder::{Decoder, DecoderStats};
pub use frame::{BufferTooSmall, FrameError, Message, decode, encode, encode_vec};
pub use heapless;
pub use message::{
    CHUNK_MAX, CalibrationSource, Deflection, DeviceMessage, DeviceState, EstimateFrame,
    FIRMWARE_VERSION_MAX, Hello, HostMessage, LOG_TEXT_MAX, LogLevel, MAX_ACTUATORS,
    MAX_CALIBRATION_BYTES, PerActuator, REFUSE_DETAIL_MAX, RefuseReason, Settings, Wrench,
};
pub use reset::ResetCause;
pub use size::{
    CRC_LEN, MAX_DEVICE_FRAME_LEN, MAX_DEVICE_MESSAGE_LEN, MAX_FRAME_LEN, MAX_HOST_FRAME_LEN,
    MAX_HOST_MESSAGE_LEN,
};
pub use upload::{UploadAssembler, UploadError, UploadMessages, upload_messages};

/// Version of this wire format, sent in [`DeviceMessage::Hello`]. Bumped by
/// any change to the bytes of an existing message or to the set of messages;
/// peers of different versions exchange only the hellos, whose layout is frozen.
pub const PROTOCOL_VERSION: u16 = 4;

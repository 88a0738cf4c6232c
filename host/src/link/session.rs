//! Bytes from the device in, messages out: the protocol decoder plus the
//! monitor's state, with no port attached, so that every path through it
//! can be fed from a test.

use std::time::Instant;

use protocol::{Decoder, DeviceMessage, MAX_DEVICE_FRAME_LEN};

use super::state::MonitorState;

/// One link's decoding and everything learnt from it.
#[derive(Default)]
pub struct Session {
    decoder: Decoder<DeviceMessage, MAX_DEVICE_FRAME_LEN>,
    /// Bytes of the frame in progress, so that a refused frame's size is known.
    pending: u64,
    /// What the messages so far say.
    pub state: MonitorState,
}

impl Session {
    /// A session that has seen nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// Decodes `bytes` received at `now`: updates the state and returns the
    /// complete messages, in order. Refused frames are counted and skipped.
    pub fn push(&mut self, bytes: &[u8], now: Instant) -> Vec<DeviceMessage> {
        let mut messages = Vec::new();
        for &byte in bytes {
            self.pending += u64::from(byte != 0);
            match self.decoder.feed(byte) {
                Some(Ok(message)) => {
                    self.state.apply(&message, now);
                    messages.push(message);
                }
                Some(Err(_)) => self.state.link.corrupted_bytes += self.pending,
                None => {}
            }
            if byte == 0 {
                self.pending = 0;
            }
        }
        self.state.link.decoder = self.decoder.stats();
        messages
    }

    /// The link broke: a frame it cut is refused (and counted) now rather
    /// than joined to the first bytes of the next connection.
    pub fn cut(&mut self, now: Instant) {
        self.push(&[0], now);
    }
}

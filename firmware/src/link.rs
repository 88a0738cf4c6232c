//! The byte stream to the host: framed messages in and out over any
//! non-blocking `embedded-io` port (USB CDC serial on the Teensy, a
//! pseudo-terminal in the virtual rig).
//!
//! The cycle never waits on the host: outgoing frames go into a bounded
//! queue that the port drains as fast as it takes bytes; a frame that does
//! not fit whole is dropped and counted, so the host sees the gap in the
//! sequence numbers and the alarm keeps working with no host at all.

use embedded_io::{Read, ReadReady, Write, WriteReady};
use heapless::{Deque, Vec};
use protocol::{Decoder, DeviceMessage, HostMessage, MAX_DEVICE_FRAME_LEN, MAX_HOST_FRAME_LEN};

/// Bytes read from the port per poll at most, so one poll stays short.
const READ_BUDGET: usize = 256;
/// Bytes read at a time.
const RX_CHUNK: usize = 64;

/// The host link with a transmit queue of `TX` bytes.
pub struct Link<const TX: usize> {
    decoder: Decoder<HostMessage, MAX_HOST_FRAME_LEN>,
    /// Bytes read but not yet fed to the decoder.
    rx: Vec<u8, RX_CHUNK>,
    rx_pos: usize,
    tx: Deque<u8, TX>,
    dropped: u32,
    port_errors: u32,
}

impl<const TX: usize> Default for Link<TX> {
    fn default() -> Self {
        Self {
            decoder: Decoder::new(),
            rx: Vec::new(),
            rx_pos: 0,
            tx: Deque::new(),
            dropped: 0,
            port_errors: 0,
        }
    }
}

impl<const TX: usize> Link<TX> {
    /// The next message from the host, reading at most [`READ_BUDGET`]
    /// bytes per call; bad frames are skipped (the decoder counts them).
    pub fn poll_message<P: Read + ReadReady>(&mut self, port: &mut P) -> Option<HostMessage> {
        let mut taken = 0;
        loop {
            while let Some(&byte) = self.rx.get(self.rx_pos) {
                self.rx_pos += 1;
                if let Some(Ok(message)) = self.decoder.feed(byte) {
                    return Some(message);
                }
            }
            if taken >= READ_BUDGET {
                return None;
            }
            match port.read_ready() {
                Ok(true) => {}
                Ok(false) => return None,
                Err(_) => {
                    self.port_errors = self.port_errors.saturating_add(1);
                    return None;
                }
            }
            self.rx.clear();
            self.rx_pos = 0;
            let mut buf = [0u8; RX_CHUNK];
            match port.read(&mut buf) {
                Ok(0) => return None,
                Ok(n) => {
                    taken += n;
                    // n <= RX_CHUNK, the capacity of `rx`.
                    let _ = self.rx.extend_from_slice(buf.get(..n).unwrap_or(&[]));
                }
                Err(_) => {
                    self.port_errors = self.port_errors.saturating_add(1);
                    return None;
                }
            }
        }
    }

    /// Queues `message` whole, or drops it (counted) if the queue is full.
    /// Never inlined: the device sends from some sixteen places, and
    /// inlined into each (as the compiler may choose when the loop around
    /// them changes) it cost some 8 KB of flash.
    #[inline(never)]
    pub fn send(&mut self, message: &DeviceMessage) -> bool {
        let mut frame = [0u8; MAX_DEVICE_FRAME_LEN];
        let Ok(bytes) = protocol::encode(message, &mut frame) else {
            self.dropped = self.dropped.saturating_add(1);
            return false;
        };
        if TX - self.tx.len() < bytes.len() {
            self.dropped = self.dropped.saturating_add(1);
            return false;
        }
        for &b in bytes {
            // Room was checked above.
            let _ = self.tx.push_back(b);
        }
        true
    }

    /// Writes as much of the queue as the port takes now.
    pub fn flush<P: Write + WriteReady>(&mut self, port: &mut P) {
        // Each round writes at least one byte or stops: bounded by TX.
        for _ in 0..TX {
            let (front, _) = self.tx.as_slices();
            if front.is_empty() {
                break;
            }
            match port.write_ready() {
                Ok(true) => {}
                Ok(false) => break,
                Err(_) => {
                    self.port_errors = self.port_errors.saturating_add(1);
                    break;
                }
            }
            match port.write(front) {
                Ok(0) => break,
                Ok(n) => {
                    for _ in 0..n {
                        self.tx.pop_front();
                    }
                }
                Err(_) => {
                    self.port_errors = self.port_errors.saturating_add(1);
                    break;
                }
            }
        }
    }

    /// Messages dropped because the host did not take them in time.
    pub fn dropped(&self) -> u32 {
        self.dropped
    }

    /// Bytes waiting for the port.
    pub fn queued(&self) -> usize {
        self.tx.len()
    }

    /// Read or write errors of the port.
    pub fn port_errors(&self) -> u32 {
        self.port_errors
    }

    /// Frames from the host rejected by the decoder (CRC, COBS, overlong, decode).
    pub fn rejected(&self) -> u32 {
        let s = self.decoder.stats();
        s.cobs_errors
            .saturating_add(s.crc_errors)
            .saturating_add(s.overlong)
            .saturating_add(s.decode_errors)
    }
}

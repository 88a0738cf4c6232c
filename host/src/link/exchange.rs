//! Requests and their answers, for the commands that tell the device
//! something (`calibration upload`, `settings`) rather than watch it: the
//! port opened, the device's hello and version checked, then messages sent
//! and answers waited for, each within a timeout. A message that arrives
//! before it is asked for (an ack read while looking for a refusal) is kept
//! until it is.

use std::{
    collections::VecDeque,
    io::{ErrorKind, Read},
    time::{Duration, Instant},
};

use protocol::{Decoder, DeviceMessage, HostMessage, MAX_DEVICE_FRAME_LEN};
use serialport::SerialPort;

use super::port::{self as link, Target};
use crate::error::{Error, Result};

/// How long the device has to answer a hello, or to judge a request.
pub const ANSWER_TIMEOUT: Duration = Duration::from_secs(3);
/// How long one read or write on the port may wait.
const PORT_TIMEOUT: Duration = Duration::from_millis(100);
/// Messages kept until asked for; the oldest go first (a streaming device
/// sends frames nobody here asks for).
const PENDING_MAX: usize = 64;

/// An open port to a device that has said hello in this protocol version.
pub struct Exchange {
    port: Box<dyn SerialPort>,
    path: String,
    decoder: Decoder<DeviceMessage, MAX_DEVICE_FRAME_LEN>,
    pending: VecDeque<DeviceMessage>,
}

impl Exchange {
    /// Opens `port` (the Teensy when `None`) and checks the device's version.
    pub fn open(port: Option<&str>, baud: u32) -> Result<Self> {
        let path = Target::new(port).resolve()?;
        let mut port = link::open(&path, baud)?;
        port.set_timeout(PORT_TIMEOUT)
            .map_err(|e| Error::Device(format!("{path}: {e}")))?;
        let mut exchange = Self {
            port,
            path,
            decoder: Decoder::new(),
            pending: VecDeque::with_capacity(PENDING_MAX),
        };
        exchange.send(&HostMessage::Hello)?;
        match exchange.answer(|m| matches!(m, DeviceMessage::Hello(_)))? {
            Some(DeviceMessage::Hello(hello)) => link::check_version(hello.protocol_version)?,
            _ => return Err(exchange.silent("a hello")),
        }
        Ok(exchange)
    }

    /// The port's path.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// Sends one message.
    pub fn send(&mut self, message: &HostMessage) -> Result<()> {
        link::send(&mut self.port, std::slice::from_ref(message))
            .map_err(|e| Error::Device(format!("{}: cannot write: {e}", self.path)))
    }

    /// The first message that `wanted` accepts among those already
    /// received, without waiting.
    pub fn arrived(
        &mut self,
        wanted: impl Fn(&DeviceMessage) -> bool,
    ) -> Result<Option<DeviceMessage>> {
        while self.port.bytes_to_read().unwrap_or(0) > 0 {
            self.receive()?;
        }
        Ok(self.take(wanted))
    }

    /// The first message that `wanted` accepts, within [`ANSWER_TIMEOUT`].
    pub fn answer(
        &mut self,
        wanted: impl Fn(&DeviceMessage) -> bool,
    ) -> Result<Option<DeviceMessage>> {
        let deadline = Instant::now() + ANSWER_TIMEOUT;
        loop {
            if let Some(m) = self.take(&wanted) {
                return Ok(Some(m));
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            self.receive()?;
        }
    }

    /// The error for a device that did not answer `what` in time.
    pub fn silent(&self, what: &str) -> Error {
        Error::Device(format!(
            "{}: no answer to {what} within {} s: is the device's firmware running?",
            self.path,
            ANSWER_TIMEOUT.as_secs()
        ))
    }

    /// Removes and returns the oldest pending message `wanted` accepts.
    fn take(&mut self, wanted: impl Fn(&DeviceMessage) -> bool) -> Option<DeviceMessage> {
        let at = self.pending.iter().position(wanted)?;
        self.pending.remove(at)
    }

    /// Whatever arrives within one port timeout, decoded into `pending`.
    fn receive(&mut self) -> Result<()> {
        let mut buf = [0u8; 1024];
        let n = match self.port.read(&mut buf) {
            Ok(0) => {
                return Err(Error::Device(format!(
                    "{}: the device went away",
                    self.path
                )));
            }
            Ok(n) => n,
            Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::Interrupted) => {
                return Ok(());
            }
            Err(e) => return Err(Error::Device(format!("{}: cannot read: {e}", self.path))),
        };
        for message in self.decoder.push(&buf[..n]).filter_map(|r| r.ok()) {
            if self.pending.len() == PENDING_MAX {
                self.pending.pop_front();
            }
            self.pending.push_back(message);
        }
        Ok(())
    }
}

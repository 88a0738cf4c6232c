//! `otosense calibration upload`: check a calibration as the device will
//! use it (in `f32`), send it in chunks, and wait for the device's verdict.
//! Begin and chunks are answered only by a refusal (docs/wire-format.md),
//! so refusals are looked for between chunks and the verdict after commit.

use std::{
    io::{ErrorKind, Read, Write},
    path::Path,
    time::{Duration, Instant},
};

use protocol::{
    Decoder, DeviceMessage, HostMessage, MAX_DEVICE_FRAME_LEN, RefuseReason, UploadError,
    UploadMessages, upload_messages,
};
use serialport::SerialPort;

use crate::{
    calfile,
    error::{Error, Result},
    monitor::{
        display::printable,
        link::{self, Target},
    },
};

/// How long the device has to answer a hello, and to judge the upload.
pub const ANSWER_TIMEOUT: Duration = Duration::from_secs(3);
/// How long one read or write on the port may wait.
const PORT_TIMEOUT: Duration = Duration::from_millis(100);

/// The calibration at `path` as the device receives it: the postcard bytes
/// of its `f32` form, and its id.
pub fn blob(path: &Path) -> Result<(Vec<u8>, u32)> {
    let single = calfile::read(path)?.calibration().cast::<f32>();
    single.validate().map_err(|e| {
        Error::input(
            path,
            None,
            None,
            format!("invalid calibration in single precision: {e}"),
        )
    })?;
    let blob = postcard::to_allocvec(&single)
        .map_err(|e| Error::input(path, None, None, format!("cannot encode: {e}")))?;
    Ok((blob, single.id))
}

/// Runs `calibration upload`.
pub fn run(calibration: &Path, port: Option<&str>, baud: u32) -> Result<()> {
    let started = Instant::now();
    let (blob, id) = blob(calibration)?;
    let messages = upload_messages(&blob).map_err(|e| {
        let why = match e {
            UploadError::Empty => "nothing to upload".to_string(),
            UploadError::TooLarge => format!(
                "{} bytes encoded, more than a device takes ({})",
                blob.len(),
                protocol::MAX_CALIBRATION_BYTES
            ),
        };
        Error::input(calibration, None, None, why)
    })?;
    let path = Target::new(port).resolve()?;
    let mut port = link::open(&path, baud)?;
    port.set_timeout(PORT_TIMEOUT)
        .map_err(|e| Error::Device(format!("{path}: {e}")))?;
    let mut device = Device {
        port,
        path: &path,
        decoder: Decoder::new(),
    };
    device.upload(messages, id)?;
    // The upload is done whether or not anyone still reads stdout.
    let _ = writeln!(
        std::io::stdout(),
        "calibration {id} uploaded to {path} and in use ({} bytes, {:.2} s)",
        blob.len(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The port and its decoder.
struct Device<'a> {
    port: Box<dyn SerialPort>,
    path: &'a str,
    decoder: Decoder<DeviceMessage, MAX_DEVICE_FRAME_LEN>,
}

impl Device<'_> {
    fn upload(&mut self, messages: UploadMessages, id: u32) -> Result<()> {
        self.send(&HostMessage::Hello)?;
        match self.answer(|m| matches!(m, DeviceMessage::Hello { .. }))? {
            Some(DeviceMessage::Hello {
                protocol_version, ..
            }) => link::check_version(protocol_version)?,
            _ => return Err(self.silent("a hello")),
        }
        for message in messages {
            self.send(&message)?;
            if let Some(reason) = self.refusal()? {
                return Err(refused(&reason));
            }
        }
        let verdict = self.answer(|m| {
            matches!(
                m,
                DeviceMessage::CalibrationAck { .. } | DeviceMessage::CalibrationRefused { .. }
            )
        })?;
        match verdict {
            Some(DeviceMessage::CalibrationAck { id: got }) if got == id => Ok(()),
            Some(DeviceMessage::CalibrationAck { id: got }) => Err(Error::Device(format!(
                "{}: the device acknowledged calibration {got}, not {id}",
                self.path
            ))),
            Some(DeviceMessage::CalibrationRefused { reason }) => Err(refused(&reason)),
            _ => Err(self.silent("the upload")),
        }
    }

    fn send(&mut self, message: &HostMessage) -> Result<()> {
        link::send(&mut self.port, std::slice::from_ref(message))
            .map_err(|e| Error::Device(format!("{}: cannot write: {e}", self.path)))
    }

    /// A refusal among the bytes already received, without waiting.
    fn refusal(&mut self) -> Result<Option<RefuseReason>> {
        while self.port.bytes_to_read().unwrap_or(0) > 0 {
            for message in self.read()? {
                if let DeviceMessage::CalibrationRefused { reason } = message {
                    return Ok(Some(reason));
                }
            }
        }
        Ok(None)
    }

    /// The first message that `wanted` accepts, within [`ANSWER_TIMEOUT`].
    fn answer(&mut self, wanted: impl Fn(&DeviceMessage) -> bool) -> Result<Option<DeviceMessage>> {
        let deadline = Instant::now() + ANSWER_TIMEOUT;
        while Instant::now() < deadline {
            if let Some(m) = self.read()?.into_iter().find(&wanted) {
                return Ok(Some(m));
            }
        }
        Ok(None)
    }

    /// Whatever arrives within one port timeout, decoded.
    fn read(&mut self) -> Result<Vec<DeviceMessage>> {
        let mut buf = [0u8; 1024];
        match self.port.read(&mut buf) {
            Ok(0) => Err(Error::Device(format!(
                "{}: the device went away",
                self.path
            ))),
            Ok(n) => Ok(self
                .decoder
                .push(&buf[..n])
                .filter_map(|r| r.ok())
                .collect()),
            Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::Interrupted) => {
                Ok(Vec::new())
            }
            Err(e) => Err(Error::Device(format!("{}: cannot read: {e}", self.path))),
        }
    }

    fn silent(&self, what: &str) -> Error {
        Error::Device(format!(
            "{}: no answer to {what} within {} s: is the device's firmware running?",
            self.path,
            ANSWER_TIMEOUT.as_secs()
        ))
    }
}

fn refused(reason: &RefuseReason) -> Error {
    let why = match reason {
        RefuseReason::BadLength => "the bytes it got do not add up to the announced length",
        RefuseReason::BadCrc => "the CRC of the bytes it got does not match",
        RefuseReason::OutOfOrder => "a chunk came out of order",
        RefuseReason::DecodeFailed => {
            "it cannot decode the calibration (another calibration format version?)"
        }
        RefuseReason::InvalidCalibration(detail) => {
            return Error::Device(format!(
                "the device refused the calibration: invalid: {}",
                printable(detail)
            ));
        }
        RefuseReason::Busy => "it is busy; try again",
    };
    Error::Device(format!("the device refused the calibration: {why}"))
}

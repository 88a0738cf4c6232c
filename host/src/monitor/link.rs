//! The serial link to the device: finding the Teensy, opening a port (a
//! USB CDC tty, or the virtual rig's pseudo-terminal, which the serialport
//! crate opens alike and puts in raw mode), and sending framed messages.

use std::{io::Write, time::Duration};

use protocol::{HostMessage, MAX_HOST_FRAME_LEN, PROTOCOL_VERSION, encode};
use serialport::{SerialPort, SerialPortType};

use crate::error::{Error, Result};

/// The Teensy's USB serial: PJRC's vendor id and its serial product id.
pub const TEENSY_VID_PID: (u16, u16) = (0x16C0, 0x0483);
/// How long a read waits for bytes: short, so that the screen and Ctrl-C stay responsive.
pub const READ_TIMEOUT: Duration = Duration::from_millis(10);

/// Where the device is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// This port, exactly as given.
    Path(String),
    /// Whichever port is a Teensy (looked up again on every reconnection).
    Teensy,
}

impl Target {
    /// `--port`, or the Teensy when none is given.
    pub fn new(port: Option<&str>) -> Self {
        port.map_or(Self::Teensy, |p| Self::Path(p.to_string()))
    }

    /// The port's path now.
    pub fn resolve(&self) -> Result<String> {
        match self {
            Self::Path(p) => Ok(p.clone()),
            Self::Teensy => find_teensy(),
        }
    }
}

/// The first port whose USB ids are the Teensy's.
pub fn find_teensy() -> Result<String> {
    let ports = serialport::available_ports()
        .map_err(|e| Error::Device(format!("cannot list serial ports: {e}")))?;
    ports
        .into_iter()
        .find(|p| {
            matches!(&p.port_type, SerialPortType::UsbPort(usb)
                if (usb.vid, usb.pid) == TEENSY_VID_PID)
        })
        .map(|p| p.port_name)
        .ok_or_else(|| {
            Error::Device(
                "no Teensy found (USB 16C0:0483): plug it in, or give its port with --port"
                    .to_string(),
            )
        })
}

/// Opens `path` raw at `baud` (which USB CDC and ptys ignore).
pub fn open(path: &str, baud: u32) -> Result<Box<dyn SerialPort>> {
    serialport::new(path, baud)
        .timeout(READ_TIMEOUT)
        .open()
        .map_err(|e| Error::Device(format!("cannot open {path}: {}", e.description)))
}

/// Writes `messages` as frames, after a lone 0x00 that ends whatever the
/// device had half-read.
pub fn send(port: &mut dyn Write, messages: &[HostMessage]) -> std::io::Result<()> {
    let mut bytes = vec![0u8];
    let mut buf = [0u8; MAX_HOST_FRAME_LEN];
    for message in messages {
        let frame =
            encode(message, &mut buf).map_err(|_| std::io::Error::other("frame too long"))?;
        bytes.extend_from_slice(frame);
    }
    port.write_all(&bytes)?;
    port.flush()
}

/// Refuses a device that speaks another protocol version.
pub fn check_version(device_version: u16) -> Result<()> {
    if device_version == PROTOCOL_VERSION {
        return Ok(());
    }
    Err(Error::Device(format!(
        "the device speaks protocol version {device_version}, this otosense speaks \
         {PROTOCOL_VERSION}: flash matching firmware (otosense flash) or use the otosense \
         that matches it"
    )))
}

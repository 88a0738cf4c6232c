//! The serial link to the device: finding the Teensy, opening a port (a
//! USB CDC tty, or the virtual rig's pseudo-terminal, which the serialport
//! crate opens alike and puts in raw mode), and sending framed messages.

use std::{
    io::Write,
    path::{Path, PathBuf},
    time::Duration,
};

use protocol::{HostMessage, MAX_HOST_FRAME_LEN, PROTOCOL_VERSION, encode};
use serialport::SerialPort;

use crate::error::{Error, Result};

/// The Teensy's USB serial: PJRC's vendor id and its serial product id.
pub const TEENSY_VID_PID: (u16, u16) = (0x16C0, 0x0483);
/// How long a read waits for bytes: short, so that the screen and Ctrl-C stay responsive.
const READ_TIMEOUT: Duration = Duration::from_millis(10);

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

/// The first serial port whose USB ids are the Teensy's.
pub fn find_teensy() -> Result<String> {
    find_usb_tty(Path::new("/sys/class/tty"), TEENSY_VID_PID)
        .map(|p| p.display().to_string())
        .ok_or_else(|| {
            Error::Device(
                "no Teensy found (USB 16C0:0483): plug it in, or give its port with --port"
                    .to_string(),
            )
        })
}

/// Looks through `class` (Linux's `/sys/class/tty`) for a terminal whose
/// USB device has ids `vid:pid`, and gives its `/dev` path. sysfs is read
/// directly, so that no libudev is needed to build or run the tool.
pub fn find_usb_tty(class: &Path, (vid, pid): (u16, u16)) -> Option<PathBuf> {
    let id = |dir: &Path, name: &str| {
        let text = std::fs::read_to_string(dir.join(name)).ok()?;
        u16::from_str_radix(text.trim(), 16).ok()
    };
    let mut names: Vec<_> = std::fs::read_dir(class)
        .ok()?
        .flatten()
        .map(|e| e.file_name())
        .collect();
    names.sort();
    names.into_iter().find_map(|name| {
        let device = std::fs::canonicalize(class.join(&name).join("device")).ok()?;
        // The interface's parent (or a level above) is the USB device.
        let usb = device
            .ancestors()
            .take(4)
            .find(|d| id(d, "idVendor").is_some())?;
        (id(usb, "idVendor") == Some(vid) && id(usb, "idProduct") == Some(pid))
            .then(|| Path::new("/dev").join(&name))
    })
}

/// Whether `path` itself (not a link to it) is a pseudo-terminal's slave,
/// `/dev/pts/N`. Such a port is never reopened once lost: the rig that made
/// it has closed it for good, and its number goes to the next terminal
/// opened — another rig, or someone's shell, which a reopen would switch to
/// raw mode. A link is a name someone keeps pointing at the device (udev's
/// `/dev/serial/by-id/…`), so it is followed again on every reconnection.
pub fn is_pseudo_terminal(path: &str) -> bool {
    use std::os::unix::fs::{FileTypeExt, MetadataExt};
    /// Linux's majors of Unix 98 pty slaves (`UNIX98_PTY_SLAVE_MAJOR` and on).
    const PTY_SLAVE_MAJORS: std::ops::RangeInclusive<u64> = 136..=143;
    std::fs::symlink_metadata(path).is_ok_and(|m| {
        m.file_type().is_char_device()
            && PTY_SLAVE_MAJORS.contains(&nix::sys::stat::major(m.rdev()))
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
    // No flush: a port writes straight through, and its flush (tcdrain)
    // could wait forever on a device that has stopped reading.
    port.write_all(&bytes)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tells_a_pseudo_terminal_from_a_stable_port_name() {
        let pty = crate::pty::PtyPort::open().unwrap();
        let path = pty.path().display().to_string();
        assert!(is_pseudo_terminal(&path), "{path}");
        let dir = tempfile::tempdir().unwrap();
        let link = dir.path().join("rig");
        std::os::unix::fs::symlink(pty.path(), &link).unwrap();
        assert!(!is_pseudo_terminal(link.to_str().unwrap()));
        assert!(!is_pseudo_terminal("/dev/null"));
        assert!(!is_pseudo_terminal("/dev/ttyACM-not-there"));
    }

    /// A sysfs tree as Linux lays it out: a USB device with its ids, a CDC
    /// interface under it, and the tty class linking to the interface.
    #[test]
    fn finds_the_teensy_by_its_ids_in_sysfs() {
        let root = tempfile::tempdir().unwrap();
        let usb = |name: &str, vid: &str, pid: &str| {
            let dev = root.path().join("devices").join(name);
            std::fs::create_dir_all(dev.join(format!("{name}:1.0"))).unwrap();
            std::fs::write(dev.join("idVendor"), format!("{vid}\n")).unwrap();
            std::fs::write(dev.join("idProduct"), format!("{pid}\n")).unwrap();
            dev.join(format!("{name}:1.0"))
        };
        let class = root.path().join("class");
        let link = |tty: &str, target: &Path| {
            std::fs::create_dir_all(class.join(tty)).unwrap();
            std::os::unix::fs::symlink(target, class.join(tty).join("device")).unwrap();
        };
        link("ttyACM0", &usb("1-1", "2341", "0043"));
        link("ttyACM1", &usb("1-2", "16c0", "0483"));
        std::fs::create_dir_all(class.join("tty0")).unwrap();
        assert_eq!(
            find_usb_tty(&class, TEENSY_VID_PID),
            Some(PathBuf::from("/dev/ttyACM1"))
        );
        assert_eq!(find_usb_tty(&class, (0x1234, 0x5678)), None);
        assert_eq!(
            find_usb_tty(&root.path().join("nope"), TEENSY_VID_PID),
            None
        );
    }
}

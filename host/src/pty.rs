//! A pseudo-terminal for the virtual rig: the slave end is a serial port
//! that `otosense monitor --port` opens exactly as it opens the Teensy; the
//! master end is the rig's side of the USB link, non-blocking.

use std::{
    convert::Infallible,
    fs::File,
    os::{fd::AsFd, unix::fs::OpenOptionsExt},
    path::PathBuf,
};

use nix::{
    fcntl::{FcntlArg, OFlag, fcntl},
    poll::{PollFd, PollFlags, PollTimeout, poll},
    pty::{PtyMaster, grantpt, posix_openpt, ptsname_r, unlockpt},
    sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr},
};

use crate::error::{Error, Result};

/// The rig's end of a pseudo-terminal.
pub struct PtyPort {
    /// Close-on-exec: a child process holding it would keep the terminal
    /// from hanging up when the rig stops, and a monitor would never see
    /// the disconnect.
    master: PtyMaster,
    /// Kept open so that the link survives monitors coming and going.
    _slave: File,
    path: PathBuf,
}

impl PtyPort {
    /// Opens a new pseudo-terminal in raw mode (no echo, no line editing:
    /// the frames are binary).
    pub fn open() -> Result<Self> {
        let device =
            |what: &str, e: nix::Error| Error::Device(format!("pseudo-terminal: {what}: {e}"));
        let master = posix_openpt(OFlag::O_RDWR | OFlag::O_NOCTTY | OFlag::O_CLOEXEC)
            .map_err(|e| device("open", e))?;
        grantpt(&master).map_err(|e| device("grant", e))?;
        unlockpt(&master).map_err(|e| device("unlock", e))?;
        let path = PathBuf::from(ptsname_r(&master).map_err(|e| device("name", e))?);
        // std opens close-on-exec.
        let slave = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(nix::libc::O_NOCTTY)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        let mut attrs = tcgetattr(&slave).map_err(|e| device("get attributes", e))?;
        cfmakeraw(&mut attrs);
        tcsetattr(&slave, SetArg::TCSANOW, &attrs).map_err(|e| device("set raw mode", e))?;
        let flags = fcntl(&master, FcntlArg::F_GETFL).map_err(|e| device("get flags", e))?;
        let flags = OFlag::from_bits_truncate(flags) | OFlag::O_NONBLOCK;
        fcntl(&master, FcntlArg::F_SETFL(flags)).map_err(|e| device("set non-blocking", e))?;
        Ok(Self {
            master,
            _slave: slave,
            path,
        })
    }

    /// The slave's path, `/dev/pts/N`.
    pub fn path(&self) -> &std::path::Path {
        &self.path
    }

    fn ready(&self, flags: PollFlags) -> bool {
        let mut fds = [PollFd::new(self.master.as_fd(), flags)];
        matches!(poll(&mut fds, PollTimeout::ZERO), Ok(n) if n > 0)
            && fds[0].revents().is_some_and(|r| r.intersects(flags))
    }
}

impl embedded_io::ErrorType for PtyPort {
    type Error = Infallible;
}

impl embedded_io::Read for PtyPort {
    /// No bytes on EAGAIN, and none while no monitor has the slave open (EIO).
    fn read(&mut self, buf: &mut [u8]) -> std::result::Result<usize, Infallible> {
        Ok(nix::unistd::read(&self.master, buf).unwrap_or(0))
    }
}

impl embedded_io::ReadReady for PtyPort {
    fn read_ready(&mut self) -> std::result::Result<bool, Infallible> {
        Ok(self.ready(PollFlags::POLLIN))
    }
}

impl embedded_io::Write for PtyPort {
    /// Takes what the terminal's buffer has room for; none when it is full.
    fn write(&mut self, buf: &[u8]) -> std::result::Result<usize, Infallible> {
        Ok(nix::unistd::write(&self.master, buf).unwrap_or(0))
    }
    fn flush(&mut self) -> std::result::Result<(), Infallible> {
        Ok(())
    }
}

impl embedded_io::WriteReady for PtyPort {
    fn write_ready(&mut self) -> std::result::Result<bool, Infallible> {
        Ok(self.ready(PollFlags::POLLOUT))
    }
}

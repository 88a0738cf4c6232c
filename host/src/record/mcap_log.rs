//! `monitor --mcap`: the device's messages in an MCAP file, as ROS 2
//! messages ([`super::mcap_ros2`], the default: a bag `ros2 bag play`
//! publishes, and Foxglove and PlotJuggler open) or as JSON channels
//! ([`super::mcap_json`]). This is the file; those say what goes in it.

use std::{
    fs::File,
    io::{BufWriter, Write},
    path::{Path, PathBuf},
};

use protocol::DeviceMessage;

use super::{mcap_json::JsonChannels, mcap_ros2::Ros2Topics};
use crate::error::{Error, Result};

/// The file being written.
pub type Writer = mcap::Writer<BufWriter<File>>;

/// What recording one message can fail with: the container's errors,
/// and the encoders'.
pub type EncodeResult = std::result::Result<(), Box<dyn std::error::Error + Send + Sync>>;

/// How the messages are encoded.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum McapEncoding {
    /// ROS 2 messages of standard types, CDR encoded (docs/ros2.md).
    #[default]
    Ros2,
    /// One JSON channel per message kind, with JSON Schemas.
    Json,
}

/// The channels being written: ROS 2 topics (boxed: with the device's
/// last state they are most of the size) or JSON ones.
enum Channels {
    Ros2(Box<Ros2Topics>),
    Json(JsonChannels),
}

/// An MCAP file being written; [`McapLog::finish`] completes it.
pub struct McapLog {
    writer: Writer,
    path: PathBuf,
    channels: Channels,
}

impl McapLog {
    /// Creates (truncates) the file at `path`.
    pub fn create(path: &Path, encoding: McapEncoding) -> Result<Self> {
        let out = BufWriter::new(File::create(path).map_err(|e| Error::io(path, e))?);
        let mcap_err = |e: mcap::McapError| Error::io(path, std::io::Error::other(e));
        let options = mcap::WriteOptions::new()
            .library(concat!("otosense ", env!("CARGO_PKG_VERSION")))
            .compression_threads(0);
        let options = match encoding {
            McapEncoding::Ros2 => options.profile("ros2"),
            McapEncoding::Json => options,
        };
        let mut writer = options.create(out).map_err(mcap_err)?;
        let channels = match encoding {
            McapEncoding::Ros2 => Channels::Ros2(Box::new(Ros2Topics::new())),
            McapEncoding::Json => {
                Channels::Json(JsonChannels::create(&mut writer).map_err(mcap_err)?)
            }
        };
        Ok(Self {
            writer,
            path: path.to_path_buf(),
            channels,
        })
    }

    /// Records `message`, received at `received_ns` (ns since the Unix epoch).
    pub fn write(&mut self, message: &DeviceMessage, received_ns: u64) -> Result<()> {
        let written = match &mut self.channels {
            Channels::Ros2(topics) => topics.write(&mut self.writer, message, received_ns),
            Channels::Json(channels) => channels.write(&mut self.writer, message, received_ns),
        };
        written.map_err(|e| Error::io(&self.path, std::io::Error::other(e)))
    }

    /// Closes the current chunk and writes it out, so that a process killed
    /// later leaves a file that MCAP's recovery tools can read up to here.
    pub fn flush(&mut self) -> Result<()> {
        self.writer.flush().map_err(|e| self.error(e))
    }

    /// Writes the summary and footer: the file is complete.
    pub fn finish(mut self) -> Result<()> {
        self.writer.finish().map_err(|e| self.error(e))?;
        let path = self.path.clone();
        self.writer
            .into_inner()
            .flush()
            .map_err(|e| Error::io(&path, e))
    }

    fn error(&self, e: impl std::error::Error + Send + Sync + 'static) -> Error {
        Error::io(&self.path, std::io::Error::other(e))
    }
}

//! A fake device behind a real pseudo-terminal: the test holds the master,
//! `otosense` opens the slave exactly as it opens a Teensy. A thread answers
//! the host's messages (hello, calibration upload) and writes whatever the
//! test hands it; dropping the master is the device being killed.

use std::{
    fs::File,
    io::{Read, Write},
    os::{
        fd::{AsFd, OwnedFd},
        unix::fs::OpenOptionsExt,
    },
    sync::mpsc::{self, Receiver, RecvTimeoutError, Sender},
    thread::JoinHandle,
    time::{Duration, Instant},
};

use estimator_core::Calibration;
use nix::{
    fcntl::OFlag,
    poll::{PollFd, PollFlags, PollTimeout, poll},
    pty::{grantpt, posix_openpt, ptsname_r, unlockpt},
    sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr},
};
use protocol::{
    Decoder, Deflection, DeviceMessage, EstimateFrame, HostMessage, MAX_DEVICE_FRAME_LEN,
    MAX_HOST_FRAME_LEN, PROTOCOL_VERSION, RefuseReason, UploadAssembler, Wrench, encode, heapless,
};

/// Long enough for any step of a test on a loaded machine; only a safety net.
pub const PATIENCE: Duration = Duration::from_secs(20);

/// What the fake device answers to a committed upload, and to settings.
#[derive(Clone)]
pub enum Verdict {
    /// `CalibrationAck` with the uploaded calibration's id.
    Ack,
    /// `CalibrationAck` with another id.
    AckOther(u32),
    /// `CalibrationRefused`.
    Refuse(RefuseReason),
    /// Nothing at all.
    Silent,
}

/// How the fake device behaves.
#[derive(Clone)]
pub struct Behaviour {
    /// Sent in its `Hello`; `None`: it never says hello.
    pub protocol_version: Option<u16>,
    /// Its answer to an upload.
    pub verdict: Verdict,
}

impl Default for Behaviour {
    fn default() -> Self {
        Self {
            protocol_version: Some(PROTOCOL_VERSION),
            verdict: Verdict::Ack,
        }
    }
}

/// What the fake device saw.
pub enum Seen {
    /// A message from the host.
    Host(HostMessage),
    /// A whole uploaded blob, at commit.
    Upload(Vec<u8>),
}

enum Command {
    Send(Vec<u8>),
    Close,
}

/// The fake device; its pty lives until [`FakeDevice::kill`] or drop.
pub struct FakeDevice {
    /// The slave's path, for `--port`.
    pub path: String,
    commands: Sender<Command>,
    seen: Receiver<Seen>,
    thread: Option<JoinHandle<()>>,
    /// Held open so that the pty outlives the monitor's own opens and closes.
    _slave: File,
}

impl FakeDevice {
    /// A new pty with a device behind it.
    pub fn start(behaviour: Behaviour) -> Self {
        // Close-on-exec from the start: a master inherited by any child
        // (the monitor itself) would keep the pty alive after `kill`.
        let flags = OFlag::O_RDWR | OFlag::O_NOCTTY | OFlag::O_CLOEXEC;
        let master = posix_openpt(flags).expect("posix_openpt");
        grantpt(&master).expect("grantpt");
        unlockpt(&master).expect("unlockpt");
        let path = ptsname_r(&master).expect("ptsname");
        let slave = File::options()
            .read(true)
            .write(true)
            // The test process must not adopt the pty as its terminal.
            .custom_flags(OFlag::O_NOCTTY.bits())
            .open(&path)
            .expect("slave opens");
        let mut termios = tcgetattr(slave.as_fd()).expect("tcgetattr");
        cfmakeraw(&mut termios);
        tcsetattr(slave.as_fd(), SetArg::TCSANOW, &termios).expect("tcsetattr");
        let (commands, inbox) = mpsc::channel();
        let (outbox, seen) = mpsc::channel();
        let master = File::from(OwnedFd::from(master));
        let thread = std::thread::spawn(move || serve(master, behaviour, inbox, outbox));
        Self {
            path,
            commands,
            seen,
            thread: Some(thread),
            _slave: slave,
        }
    }

    /// Writes `bytes` to the host.
    pub fn send(&self, bytes: Vec<u8>) {
        self.commands
            .send(Command::Send(bytes))
            .expect("device thread");
    }

    /// Waits for the first thing seen that `wanted` picks.
    pub fn wait_for<T>(&self, mut wanted: impl FnMut(Seen) -> Option<T>) -> T {
        let deadline = Instant::now() + PATIENCE;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.seen.recv_timeout(left) {
                Ok(seen) => {
                    if let Some(t) = wanted(seen) {
                        return t;
                    }
                }
                Err(RecvTimeoutError::Timeout) => panic!("the fake device waited in vain"),
                Err(RecvTimeoutError::Disconnected) => panic!("the fake device stopped"),
            }
        }
    }

    /// Waits until the host has asked for the stream.
    pub fn wait_for_stream_start(&self) {
        self.wait_for(|s| matches!(s, Seen::Host(HostMessage::StartStream)).then_some(()));
    }

    /// Closes the master, as when the device dies: the slave hangs up.
    pub fn kill(mut self) {
        let _ = self.commands.send(Command::Close);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn serve(mut master: File, behaviour: Behaviour, inbox: Receiver<Command>, outbox: Sender<Seen>) {
    let mut decoder = Decoder::<HostMessage, MAX_HOST_FRAME_LEN>::new();
    let mut upload = Box::new(UploadAssembler::<16384>::new());
    let mut buf = [0u8; 4096];
    loop {
        loop {
            match inbox.try_recv() {
                Ok(Command::Send(bytes)) => {
                    if master.write_all(&bytes).is_err() {
                        return;
                    }
                }
                Ok(Command::Close) | Err(mpsc::TryRecvError::Disconnected) => return,
                Err(mpsc::TryRecvError::Empty) => break,
            }
        }
        let mut fds = [PollFd::new(master.as_fd(), PollFlags::POLLIN)];
        if poll(&mut fds, PollTimeout::from(5u8)).unwrap_or(0) == 0 {
            continue;
        }
        let n = match master.read(&mut buf) {
            Ok(n) if n > 0 => n,
            _ => {
                std::thread::sleep(Duration::from_millis(5));
                continue;
            }
        };
        let messages: Vec<HostMessage> = decoder.push(&buf[..n]).filter_map(|r| r.ok()).collect();
        for message in messages {
            let reply = answer(&message, &behaviour, &mut upload, &outbox);
            let _ = outbox.send(Seen::Host(message));
            if let Some(reply) = reply
                && master.write_all(&frame(&reply)).is_err()
            {
                return;
            }
        }
    }
}

fn answer(
    message: &HostMessage,
    behaviour: &Behaviour,
    upload: &mut UploadAssembler<16384>,
    outbox: &Sender<Seen>,
) -> Option<DeviceMessage> {
    let refused = |reason| Some(DeviceMessage::CalibrationRefused { reason });
    match message {
        HostMessage::Hello => behaviour.protocol_version.map(hello),
        HostMessage::CalibrationBegin { total_len, crc32 } => {
            upload.begin(*total_len, *crc32).err().and_then(refused)
        }
        HostMessage::CalibrationChunk { offset, data } => {
            upload.chunk(*offset, data).err().and_then(refused)
        }
        HostMessage::CalibrationCommit => {
            let blob = match upload.commit() {
                Ok(blob) => blob.to_vec(),
                Err(reason) => return refused(reason),
            };
            let _ = outbox.send(Seen::Upload(blob.clone()));
            let id = postcard::from_bytes::<Calibration<f32>>(&blob).map(|c| c.id);
            match (&behaviour.verdict, id) {
                (_, Err(_)) => refused(RefuseReason::DecodeFailed),
                (Verdict::Ack, Ok(id)) => Some(DeviceMessage::CalibrationAck { id }),
                (Verdict::AckOther(id), _) => Some(DeviceMessage::CalibrationAck { id: *id }),
                (Verdict::Refuse(reason), _) => refused(reason.clone()),
                (Verdict::Silent, _) => None,
            }
        }
        HostMessage::SetSettings(_) => match &behaviour.verdict {
            Verdict::Ack | Verdict::AckOther(_) => Some(DeviceMessage::SettingsAck),
            Verdict::Refuse(_) => Some(DeviceMessage::SettingsRefused {
                detail: heapless::String::try_from(SETTINGS_REFUSAL).expect("short"),
            }),
            Verdict::Silent => None,
        },
        _ => None,
    }
}

/// The reason the fake device gives for refusing settings.
pub const SETTINGS_REFUSAL: &str = "radius beyond what this robot can reach";

/// The device's hello at `protocol_version`.
pub fn hello(protocol_version: u16) -> DeviceMessage {
    DeviceMessage::Hello(protocol::Hello {
        protocol_version,
        firmware_version: heapless::String::try_from("0.1.0-test").expect("short"),
        calibration_id: 77,
        n_actuators: 6,
    })
}

/// One frame on the wire.
pub fn frame(message: &DeviceMessage) -> Vec<u8> {
    let mut buf = [0u8; MAX_DEVICE_FRAME_LEN];
    encode(message, &mut buf).expect("fits").to_vec()
}

/// A six-actuator estimate whose every value follows from `seq`, at 200 Hz.
pub fn estimate(seq: u32) -> EstimateFrame {
    let s = seq as f32;
    let per = |f: &dyn Fn(f32) -> f32| -> protocol::PerActuator {
        (1..=6).map(|i| f(i as f32)).collect()
    };
    EstimateFrame {
        seq,
        t_us: 1_000_000 + u64::from(seq) * 5_000,
        volumes_ul: per(&|i| 400.0 + 10.0 * i + 0.5 * s),
        pressures_kpa: per(&|i| 101.25 + 0.5 * i + 0.01 * s),
        contact: (seq % 64) as u8,
        forces_mn: per(&|i| 20.0 * i + s),
        wrench: Wrench {
            fx_mn: 1.5 * s,
            fy_mn: -2.0 * s,
            tx_nmm: 0.25,
            ty_nmm: -0.125,
        },
        deflection: Deflection {
            dx_mm: 0.01 * s,
            dy_mm: -0.005 * s,
            thx_rad: 0.001,
            thy_rad: -0.002,
        },
        tip_mm: 0.02 * s,
        tip_bound_mm: 0.02 * s + 0.05,
        wrench_sd: Wrench {
            fx_mn: 5.0,
            fy_mn: 4.0,
            tx_nmm: 0.03,
            ty_nmm: 0.02,
        },
        deflection_sd: Deflection {
            dx_mm: 0.004,
            dy_mm: 0.003,
            thx_rad: 0.0002,
            thy_rad: 0.0001,
        },
        alarm: seq % 10 == 9,
        status: 0,
        frames_dropped: 0,
    }
}

/// Frames `seqs` as one byte stream.
pub fn estimates(seqs: impl IntoIterator<Item = u32>) -> Vec<u8> {
    seqs.into_iter()
        .flat_map(|s| frame(&DeviceMessage::Estimate(estimate(s))))
        .collect()
}

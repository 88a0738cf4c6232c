//! A fake serial port, optionally with a module answering on it.

use std::cell::RefCell;
use std::collections::{HashMap, VecDeque};
use std::rc::Rc;

use embedded_io::{ErrorKind, ErrorType, Read, ReadReady, Write, WriteReady};
use firmware::tmcl::{
    FRAME_LEN, Reply, ReplyStatus, Request, Tmcl, axis, bank, checksum, command, status,
};

/// What the fake port holds; shared so the test can feed it while the
/// client owns the port.
#[derive(Default)]
pub struct Line {
    written: Vec<u8>,
    /// Bytes of `written` that have left the line (flushed).
    flushed: usize,
    /// Calls to `flush`.
    pub flushes: usize,
    /// Bytes the transmitter takes before it is full.
    pub tx_space: usize,
    rx: VecDeque<u8>,
    /// Bytes on their way in: they arrive the moment after the client
    /// next finds nothing to read, as a reply comes a turnaround after the
    /// request.
    arriving: VecDeque<u8>,
    /// The transceiver echoes what goes out back into `rx`.
    pub echo: bool,
    /// Most bytes one `read` hands out.
    pub rx_chunk: usize,
    pub fail_next_read_ready: Option<ErrorKind>,
    /// A simulated module answering each complete request, if any.
    module: Option<FakeModule>,
}

/// A TMCM answering GAP 1 from `positions`, SGP/GGP of bank 2 from its
/// user variables, and anything else with the value it was sent.
#[derive(Default)]
pub struct FakeModule {
    /// GAP 1 answers, by motor.
    pub positions: [i32; 6],
    /// Bank 2, in RAM: what SGP set since the last reset.
    pub user_variables: HashMap<u8, i32>,
    /// Motors whose GAPs go unanswered.
    pub dead: Vec<u8>,
    /// Commands that go unanswered.
    pub silent: Vec<u8>,
    /// Commands refused with "invalid command".
    pub refused: Vec<u8>,
    /// Bytes of `written` already answered.
    seen: usize,
}

impl FakeModule {
    /// What a restart does: every axis counts from 0 where it stands, and
    /// RAM is cleared.
    pub fn reset(&mut self) {
        self.positions = [0; 6];
        self.user_variables.clear();
    }

    /// Its answer to `request`; `None` for one it ignores.
    pub fn reply(&mut self, request: &Request) -> Option<Reply> {
        if self.silent.contains(&request.command)
            || (request.command == command::GAP && self.dead.contains(&request.motor))
        {
            return None;
        }
        let value = match (request.command, request.motor) {
            (command::GAP, motor) => self.positions[usize::from(motor)],
            (command::SGP, bank::USER_VARIABLES) => {
                self.user_variables.insert(request.type_, request.value);
                request.value
            }
            (command::GGP, bank::USER_VARIABLES) => self
                .user_variables
                .get(&request.type_)
                .copied()
                .unwrap_or(0),
            _ => request.value,
        };
        Some(Reply {
            reply_address: 2,
            module_address: request.address,
            status: ReplyStatus::Ok,
            command: request.command,
            value,
        })
    }
}

impl Line {
    /// The module, if any, answers every request that has left.
    fn answer(&mut self) {
        let Some(module) = self.module.as_mut() else {
            return;
        };
        while let Some(frame) =
            self.written[..self.flushed].get(module.seen..module.seen + FRAME_LEN)
        {
            let frame: [u8; FRAME_LEN] = frame.try_into().expect("frame");
            module.seen += FRAME_LEN;
            let request = Request::from_bytes(&frame).expect("valid request");
            if module.refused.contains(&request.command) {
                let head = [
                    2,
                    request.address,
                    status::INVALID_COMMAND,
                    request.command,
                    0,
                    0,
                    0,
                    0,
                ];
                self.arriving.extend(head);
                self.arriving.push_back(checksum(&head));
            } else if let Some(reply) = module.reply(&request) {
                self.arriving.extend(reply.to_bytes());
            }
        }
    }
}

/// A serial port that hands out only what it has: `read` and `write` panic
/// where a real port would block, so a passing test shows the client never
/// asked for more than the port was ready to give or take. `read` panics
/// too while a request is still going out, so a passing test shows the
/// client read nothing before the request had left (`flush`).
#[derive(Clone)]
pub struct FakeSerial(pub Rc<RefCell<Line>>);

impl FakeSerial {
    pub fn new() -> Self {
        Self(Rc::new(RefCell::new(Line {
            tx_space: usize::MAX,
            rx_chunk: usize::MAX,
            ..Line::default()
        })))
    }

    pub fn with_module(positions: [i32; 6], dead: &[u8]) -> Self {
        let serial = Self::new();
        serial.line().module = Some(FakeModule {
            positions,
            dead: dead.to_vec(),
            ..FakeModule::default()
        });
        serial
    }

    /// A module whose pumps were referenced by an earlier session: its
    /// marker variable (255) holds the first reference's marker.
    pub fn referenced(positions: [i32; 6], dead: &[u8]) -> Self {
        let serial = Self::with_module(positions, dead);
        serial.module().user_variables.insert(255, 0x4F54_0000);
        serial
    }

    pub fn line(&self) -> std::cell::RefMut<'_, Line> {
        self.0.borrow_mut()
    }

    /// The module on the line (`with_module` made one).
    pub fn module(&self) -> std::cell::RefMut<'_, FakeModule> {
        std::cell::RefMut::map(self.line(), |l| l.module.as_mut().expect("a module"))
    }

    pub fn push(&self, bytes: &[u8]) {
        self.line().rx.extend(bytes);
    }

    pub fn written(&self) -> Vec<u8> {
        self.line().written.clone()
    }

    pub fn requests(&self) -> Vec<Request> {
        self.written()
            .chunks(FRAME_LEN)
            .map(|c| Request::from_bytes(c.try_into().expect("whole frame")).expect("valid"))
            .collect()
    }
}

impl ErrorType for FakeSerial {
    type Error = ErrorKind;
}

impl ReadReady for FakeSerial {
    fn read_ready(&mut self) -> Result<bool, ErrorKind> {
        let mut line = self.line();
        if let Some(e) = line.fail_next_read_ready.take() {
            return Err(e);
        }
        if line.rx.is_empty() {
            let arrived = std::mem::take(&mut line.arriving);
            line.rx.extend(arrived);
            return Ok(false);
        }
        Ok(true)
    }
}

impl Read for FakeSerial {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, ErrorKind> {
        let mut line = self.line();
        assert!(!line.rx.is_empty(), "read would block");
        assert_eq!(
            line.flushed,
            line.written.len(),
            "read while the request is going out"
        );
        let n = buf.len().min(line.rx.len()).min(line.rx_chunk);
        for slot in &mut buf[..n] {
            *slot = line.rx.pop_front().expect("counted");
        }
        Ok(n)
    }
}

impl WriteReady for FakeSerial {
    fn write_ready(&mut self) -> Result<bool, ErrorKind> {
        Ok(self.line().tx_space > 0)
    }
}

impl Write for FakeSerial {
    fn write(&mut self, buf: &[u8]) -> Result<usize, ErrorKind> {
        let mut line = self.line();
        assert!(line.tx_space > 0, "write would block");
        let n = buf.len().min(line.tx_space);
        line.written.extend_from_slice(&buf[..n]);
        line.tx_space -= n;
        Ok(n)
    }

    /// The request has left: echoed at once if the line echoes, answered
    /// a moment later by the module, if any.
    fn flush(&mut self) -> Result<(), ErrorKind> {
        let mut line = self.line();
        line.flushes += 1;
        if line.echo {
            let unflushed = line.written[line.flushed..].to_vec();
            line.rx.extend(unflushed);
        }
        line.flushed = line.written.len();
        line.answer();
        Ok(())
    }
}

pub const TIMEOUT_US: u64 = 10_000;
pub const GAP0: Request = Request::gap(1, 0, axis::ACTUAL_POSITION);
pub const GAP0_BYTES: [u8; FRAME_LEN] = [0x01, 0x06, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x08];
pub const REPLY_51200: [u8; FRAME_LEN] = [0x02, 0x01, 0x64, 0x06, 0x00, 0x00, 0xC8, 0x00, 0x35];

pub fn reply_51200() -> Reply {
    Reply {
        reply_address: 2,
        module_address: 1,
        status: ReplyStatus::Ok,
        command: command::GAP,
        value: 51200,
    }
}

pub fn client() -> (Tmcl<FakeSerial>, FakeSerial) {
    let serial = FakeSerial::new();
    (Tmcl::new(serial.clone(), TIMEOUT_US), serial)
}

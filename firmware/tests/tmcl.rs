//! TMCL codec against fixtures from pytrinamic, and the non-blocking client
//! and position poller against a fake serial port.

use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;
use std::task::Poll;

use embedded_io::{ErrorKind, ErrorType, Read, ReadReady, Write, WriteReady};
use firmware::tmcl::{
    self, DEFAULT_MODULE_ADDRESS, Error, FRAME_LEN, Position, PositionPoller, PumpError, Reply,
    ReplyStatus, Request, SyringeGeometry, Tmcl, TmclError, axis, command, exchange_time_us, mvp,
};

/// Frames made by `fixtures/make_tmcl_fixtures.py` with pytrinamic.
const FIXTURES: &str = include_str!("fixtures/tmcl_fixtures.txt");

enum Fixture {
    Request([i64; 5], [u8; FRAME_LEN]),
    Reply([i64; 5], [u8; FRAME_LEN]),
}

fn fixtures() -> Vec<Fixture> {
    FIXTURES
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|line| {
            let (head, hex) = line.split_once(':').expect("fixture line has ':'");
            let mut words = head.split_whitespace();
            let kind = words.next().expect("fixture kind");
            let fields: Vec<i64> = words.map(|w| w.parse().expect("decimal field")).collect();
            let fields: [i64; 5] = fields.try_into().expect("five fields");
            let bytes: Vec<u8> = hex
                .split_whitespace()
                .map(|b| u8::from_str_radix(b, 16).expect("hex byte"))
                .collect();
            let bytes: [u8; FRAME_LEN] = bytes.try_into().expect("nine bytes");
            match kind {
                "request" => Fixture::Request(fields, bytes),
                "reply" => Fixture::Reply(fields, bytes),
                other => panic!("unknown fixture kind {other}"),
            }
        })
        .collect()
}

fn byte(field: i64) -> u8 {
    u8::try_from(field).expect("byte field")
}

fn value(field: i64) -> i32 {
    i32::try_from(field).expect("i32 field")
}

#[test]
fn constants_match_the_manual() {
    assert_eq!(
        [command::MST, command::MVP, command::SAP, command::GAP],
        [3, 4, 5, 6]
    );
    assert_eq!(
        [
            axis::TARGET_POSITION,
            axis::ACTUAL_POSITION,
            axis::TARGET_VELOCITY,
            axis::ACTUAL_VELOCITY,
            axis::POSITION_REACHED
        ],
        [0, 1, 2, 3, 8]
    );
    assert_eq!([mvp::ABSOLUTE, mvp::RELATIVE], [0, 1]);
    assert_eq!(DEFAULT_MODULE_ADDRESS, 1);
}

#[test]
fn manual_test_vector() {
    let request = Request {
        address: 1,
        command: 0x13,
        type_: 2,
        motor: 0,
        value: -5000,
    };
    let on_wire = [0x01, 0x13, 0x02, 0x00, 0xFF, 0xFF, 0xEC, 0x78, 0x78];
    assert_eq!(request.to_bytes(), on_wire);
    assert_eq!(Request::from_bytes(&on_wire), Ok(request));
    let reply_bytes = [0x02, 0x01, 0x64, 0x13, 0xFF, 0xFF, 0xEC, 0x78, 0xDC];
    let reply = Reply::parse_for(&request, &reply_bytes).unwrap();
    assert_eq!(
        reply,
        Reply {
            reply_address: 2,
            module_address: 1,
            status: ReplyStatus::Ok,
            command: 0x13,
            value: -5000
        }
    );
    assert_eq!(reply.to_bytes(), reply_bytes);
}

#[test]
fn requests_match_pytrinamic_and_round_trip() {
    let mut count = 0;
    for fixture in fixtures() {
        let Fixture::Request([address, cmd, type_, motor, val], bytes) = fixture else {
            continue;
        };
        let request = Request {
            address: byte(address),
            command: byte(cmd),
            type_: byte(type_),
            motor: byte(motor),
            value: value(val),
        };
        assert_eq!(request.to_bytes(), bytes, "{request:?}");
        assert_eq!(Request::from_bytes(&bytes), Ok(request));
        count += 1;
    }
    assert_eq!(count, 14);
}

#[test]
fn constructors_build_the_fixture_requests() {
    let gaps: Vec<_> = (0..6)
        .map(|m| Request::gap(1, m, axis::ACTUAL_POSITION).to_bytes())
        .collect();
    let fixture_gaps: Vec<_> = fixtures()
        .into_iter()
        .filter_map(|f| match f {
            Fixture::Request([_, 6, 1, _, _], bytes) => Some(bytes),
            _ => None,
        })
        .collect();
    assert_eq!(gaps, fixture_gaps);
    assert_eq!(
        Request::mvp(1, 3, mvp::RELATIVE, -3200).to_bytes(),
        [0x01, 0x04, 0x01, 0x03, 0xFF, 0xFF, 0xF3, 0x80, 0x7A]
    );
    assert_eq!(
        Request::mvp(1, 0, mvp::ABSOLUTE, 51200).to_bytes(),
        [0x01, 0x04, 0x00, 0x00, 0x00, 0x00, 0xC8, 0x00, 0xCD]
    );
    assert_eq!(
        Request::sap(1, 4, axis::TARGET_VELOCITY, 1000).to_bytes(),
        [0x01, 0x05, 0x02, 0x04, 0x00, 0x00, 0x03, 0xE8, 0xF7]
    );
    assert_eq!(
        Request::sap(1, 1, axis::TARGET_POSITION, -100).to_bytes(),
        [0x01, 0x05, 0x00, 0x01, 0xFF, 0xFF, 0xFF, 0x9C, 0xA0]
    );
    assert_eq!(
        Request::mst(1, 2).to_bytes(),
        [0x01, 0x03, 0x00, 0x02, 0x00, 0x00, 0x00, 0x00, 0x06]
    );
}

fn expected_status(code: u8) -> Result<ReplyStatus, TmclError> {
    match code {
        100 => Ok(ReplyStatus::Ok),
        101 => Ok(ReplyStatus::StoredToEeprom),
        1 => Err(TmclError::WrongChecksum),
        2 => Err(TmclError::InvalidCommand),
        3 => Err(TmclError::WrongType),
        4 => Err(TmclError::InvalidValue),
        5 => Err(TmclError::EepromLocked),
        6 => Err(TmclError::CommandNotAvailable),
        other => Err(TmclError::UnknownStatus(other)),
    }
}

#[test]
fn replies_match_pytrinamic_with_every_status() {
    let mut seen_codes = Vec::new();
    for fixture in fixtures() {
        let Fixture::Reply([reply_address, module, code, cmd, val], bytes) = fixture else {
            continue;
        };
        let code = byte(code);
        seen_codes.push(code);
        let parsed = Reply::parse(&bytes);
        match expected_status(code) {
            Ok(status) => {
                let reply = Reply {
                    reply_address: byte(reply_address),
                    module_address: byte(module),
                    status,
                    command: byte(cmd),
                    value: value(val),
                };
                assert_eq!(parsed, Ok(reply));
                assert_eq!(reply.to_bytes(), bytes);
            }
            Err(e) => assert_eq!(parsed, Err(e), "status {code}"),
        }
    }
    for code in [100, 101, 1, 2, 3, 4, 5, 6, 9] {
        assert!(seen_codes.contains(&code), "no fixture with status {code}");
    }
}

#[test]
fn gap_reply_values_are_signed_big_endian() {
    let values: Vec<i32> = fixtures()
        .into_iter()
        .filter_map(|f| match f {
            Fixture::Reply([_, _, 100, 6, _], bytes) => Reply::parse(&bytes).ok(),
            _ => None,
        })
        .map(|r| r.value)
        .collect();
    assert_eq!(
        values,
        [0, 1, -1, 51200, -25600, i32::MAX, i32::MIN, 0],
        "GAP replies in fixture order"
    );
}

#[test]
fn unknown_status_codes_are_errors() {
    for code in [0u8, 7, 99, 102, 255] {
        let head = [2, 1, code, 6, 0, 0, 0, 0];
        let mut bytes = [0u8; FRAME_LEN];
        bytes[..8].copy_from_slice(&head);
        bytes[8] = tmcl::checksum(&head);
        assert_eq!(Reply::parse(&bytes), Err(TmclError::UnknownStatus(code)));
    }
}

#[test]
fn bad_checksum_is_rejected_in_replies_and_requests() {
    let mut reply = [0x02, 0x01, 0x64, 0x06, 0x00, 0x00, 0x00, 0x00, 0x6D];
    reply[8] = 0x6E;
    assert_eq!(
        Reply::parse(&reply),
        Err(TmclError::BadChecksum {
            expected: 0x6D,
            received: 0x6E
        })
    );
    // A flipped value bit is caught too.
    let mut flipped = [0x02, 0x01, 0x64, 0x06, 0x00, 0x00, 0x00, 0x01, 0x6E];
    flipped[7] = 0x03;
    assert!(matches!(
        Reply::parse(&flipped),
        Err(TmclError::BadChecksum { .. })
    ));
    let mut request = [0x01, 0x06, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x08];
    request[8] = 0x00;
    assert_eq!(
        Request::from_bytes(&request),
        Err(TmclError::BadChecksum {
            expected: 0x08,
            received: 0x00
        })
    );
}

#[test]
fn checksum_wraps() {
    assert_eq!(tmcl::checksum(&[0xFF, 0xFF, 0x03]), 0x01);
    assert_eq!(tmcl::checksum(&[]), 0);
}

#[test]
fn reply_must_echo_the_command_and_module() {
    let gap = Request::gap(1, 0, axis::ACTUAL_POSITION);
    // An MVP reply (from fixtures) offered as the GAP's.
    let mvp_reply = [0x02, 0x01, 0x64, 0x04, 0x00, 0x00, 0xC8, 0x00, 0x33];
    assert_eq!(
        Reply::parse_for(&gap, &mvp_reply),
        Err(TmclError::CommandMismatch {
            expected: 6,
            received: 4
        })
    );
    // A reply from module 1 to a request for module 3.
    let gap3 = Request::gap(3, 0, axis::ACTUAL_POSITION);
    let gap_reply = [0x02, 0x01, 0x64, 0x06, 0x00, 0x00, 0x00, 0x00, 0x6D];
    assert_eq!(
        Reply::parse_for(&gap3, &gap_reply),
        Err(TmclError::AddressMismatch {
            expected: 3,
            received: 1
        })
    );
    // An error status on someone else's command is a mismatch first.
    let mvp_error = [0x02, 0x01, 0x04, 0x04, 0x00, 0x00, 0x00, 0x00, 0x0B];
    assert_eq!(
        Reply::parse_for(&gap, &mvp_error),
        Err(TmclError::CommandMismatch {
            expected: 6,
            received: 4
        })
    );
    // A corrupt frame is a checksum error before anything else.
    let corrupt = [0x02, 0x05, 0x64, 0x04, 0x00, 0x00, 0x00, 0x00, 0x00];
    assert!(matches!(
        Reply::parse_for(&gap, &corrupt),
        Err(TmclError::BadChecksum { .. })
    ));
}

#[test]
fn exchange_time_formula() {
    // 2 frames x 9 bytes x 10 bits / baud, rounded up to whole µs.
    assert_eq!(exchange_time_us(115_200), 1_563);
    assert_eq!(exchange_time_us(921_600), 196);
    assert_eq!(exchange_time_us(9_600), 18_750);
    assert_eq!(exchange_time_us(1_000_000), 180);
    assert_eq!(exchange_time_us(0), u32::MAX);
    assert_eq!(exchange_time_us(1), 180_000_000);
}

#[test]
fn syringe_geometry_from_mechanics() {
    // Bore 10 mm, lead 1 mm/rev: π·5²·1 = 78.5398 mm³ = µL per rev, over
    // 200 full steps × 16 microsteps = 3200 microsteps.
    let geometry = SyringeGeometry::from_mechanics(10.0, 1.0, 200, 16);
    let expected = core::f32::consts::PI * 25.0 / 3200.0;
    assert!((geometry.ul_per_microstep - expected).abs() < 1e-9);
    assert!((geometry.ul_per_microstep - 0.024_543_69).abs() < 1e-7);
    assert!((geometry.volume_ul(3200) - 78.539_82).abs() < 1e-3);
    assert!((geometry.volume_ul(-6400) + 157.079_63).abs() < 1e-3);
    assert_eq!(geometry.volume_ul(0), 0.0);
    // Calibrated directly.
    let calibrated = SyringeGeometry::new(0.01);
    assert!((calibrated.volume_ul(76_000) - 760.0).abs() < 1e-2);
}

// --- a fake serial port -------------------------------------------------

/// What the fake port holds; shared so the test can feed it while the
/// client owns the port.
#[derive(Default)]
struct Line {
    written: Vec<u8>,
    /// Bytes the transmitter takes before it is full.
    tx_space: usize,
    rx: VecDeque<u8>,
    /// Most bytes one `read` hands out.
    rx_chunk: usize,
    fail_next_read_ready: Option<ErrorKind>,
    /// A simulated module answering each complete request, if any.
    module: Option<FakeModule>,
}

struct FakeModule {
    /// GAP 1 answers, by motor.
    positions: [i32; 6],
    /// Motors whose requests go unanswered.
    dead: Vec<u8>,
    /// Bytes of `written` already answered.
    seen: usize,
}

impl Line {
    fn answer(&mut self) {
        let Some(module) = self.module.as_mut() else {
            return;
        };
        while let Some(frame) = self.written.get(module.seen..module.seen + FRAME_LEN) {
            let frame: [u8; FRAME_LEN] = frame.try_into().expect("frame");
            module.seen += FRAME_LEN;
            let request = Request::from_bytes(&frame).expect("valid request");
            if module.dead.contains(&request.motor) {
                continue;
            }
            let value = match request.command {
                command::GAP => module.positions[usize::from(request.motor)],
                _ => request.value,
            };
            let reply = Reply {
                reply_address: 2,
                module_address: request.address,
                status: ReplyStatus::Ok,
                command: request.command,
                value,
            };
            self.rx.extend(reply.to_bytes());
        }
    }
}

/// A serial port that hands out only what it has: `read` and `write` panic
/// where a real port would block, so a passing test shows the client never
/// asked for more than the port was ready to give or take.
#[derive(Clone)]
struct FakeSerial(Rc<RefCell<Line>>);

impl FakeSerial {
    fn new() -> Self {
        Self(Rc::new(RefCell::new(Line {
            tx_space: usize::MAX,
            rx_chunk: usize::MAX,
            ..Line::default()
        })))
    }

    fn with_module(positions: [i32; 6], dead: &[u8]) -> Self {
        let serial = Self::new();
        serial.line().module = Some(FakeModule {
            positions,
            dead: dead.to_vec(),
            seen: 0,
        });
        serial
    }

    fn line(&self) -> std::cell::RefMut<'_, Line> {
        self.0.borrow_mut()
    }

    fn push(&self, bytes: &[u8]) {
        self.line().rx.extend(bytes);
    }

    fn written(&self) -> Vec<u8> {
        self.line().written.clone()
    }

    fn requests(&self) -> Vec<Request> {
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
        Ok(!line.rx.is_empty())
    }
}

impl Read for FakeSerial {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, ErrorKind> {
        let mut line = self.line();
        assert!(!line.rx.is_empty(), "read would block");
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
        line.answer();
        Ok(n)
    }

    fn flush(&mut self) -> Result<(), ErrorKind> {
        Ok(())
    }
}

const TIMEOUT_US: u64 = 10_000;
const GAP0: Request = Request::gap(1, 0, axis::ACTUAL_POSITION);
const GAP0_BYTES: [u8; FRAME_LEN] = [0x01, 0x06, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x08];
const REPLY_51200: [u8; FRAME_LEN] = [0x02, 0x01, 0x64, 0x06, 0x00, 0x00, 0xC8, 0x00, 0x35];

fn reply_51200() -> Reply {
    Reply {
        reply_address: 2,
        module_address: 1,
        status: ReplyStatus::Ok,
        command: command::GAP,
        value: 51200,
    }
}

fn client() -> (Tmcl<FakeSerial>, FakeSerial) {
    let serial = FakeSerial::new();
    (Tmcl::new(serial.clone(), TIMEOUT_US), serial)
}

#[test]
fn exchange_writes_the_request_and_returns_the_reply() {
    let (mut tmcl, serial) = client();
    assert!(tmcl.is_idle());
    tmcl.begin(GAP0, 1_000).unwrap();
    assert!(!tmcl.is_idle());
    assert_eq!(serial.written(), GAP0_BYTES);
    assert_eq!(tmcl.poll(1_100), Poll::Pending);
    serial.push(&REPLY_51200);
    assert_eq!(tmcl.poll(2_600), Poll::Ready(Ok(reply_51200())));
    assert!(tmcl.is_idle());
    assert_eq!(tmcl.discarded_bytes(), 0);
}

#[test]
fn reply_in_pieces_is_assembled() {
    let (mut tmcl, serial) = client();
    serial.line().rx_chunk = 2;
    tmcl.begin(GAP0, 0).unwrap();
    let mut results = Vec::new();
    for (t, piece) in [(100, 0..1), (200, 1..4), (300, 4..8), (400, 8..9)] {
        serial.push(&REPLY_51200[piece]);
        results.push(tmcl.poll(t));
    }
    assert_eq!(
        results,
        [
            Poll::Pending,
            Poll::Pending,
            Poll::Pending,
            Poll::Ready(Ok(reply_51200()))
        ]
    );
}

#[test]
fn reply_read_one_byte_at_a_time_completes_in_one_poll() {
    let (mut tmcl, serial) = client();
    serial.line().rx_chunk = 1;
    tmcl.begin(GAP0, 0).unwrap();
    serial.push(&REPLY_51200);
    assert_eq!(tmcl.poll(1), Poll::Ready(Ok(reply_51200())));
}

#[test]
fn request_the_port_cannot_take_at_once_goes_out_over_later_polls() {
    let (mut tmcl, serial) = client();
    serial.line().tx_space = 4; // a 4-word FIFO, like the LPUART's
    tmcl.begin(GAP0, 0).unwrap();
    assert_eq!(serial.written(), GAP0_BYTES[..4]);
    assert_eq!(tmcl.poll(100), Poll::Pending);
    serial.line().tx_space = 4;
    assert_eq!(tmcl.poll(200), Poll::Pending);
    assert_eq!(serial.written(), GAP0_BYTES[..8]);
    serial.line().tx_space = 4;
    assert_eq!(tmcl.poll(300), Poll::Pending);
    assert_eq!(serial.written(), GAP0_BYTES);
    serial.push(&REPLY_51200);
    assert_eq!(tmcl.poll(400), Poll::Ready(Ok(reply_51200())));
}

#[test]
fn no_reply_times_out_at_the_deadline() {
    let (mut tmcl, _serial) = client();
    tmcl.begin(GAP0, 5_000).unwrap();
    assert_eq!(tmcl.poll(5_000 + TIMEOUT_US - 1), Poll::Pending);
    assert_eq!(
        tmcl.poll(5_000 + TIMEOUT_US),
        Poll::Ready(Err(Error::Timeout {
            sent: 9,
            received: 0
        }))
    );
    assert!(tmcl.is_idle());
}

#[test]
fn short_reply_times_out_with_its_length() {
    let (mut tmcl, serial) = client();
    tmcl.begin(GAP0, 0).unwrap();
    serial.push(&REPLY_51200[..5]);
    assert_eq!(tmcl.poll(1_000), Poll::Pending);
    assert_eq!(
        tmcl.poll(TIMEOUT_US),
        Poll::Ready(Err(Error::Timeout {
            sent: 9,
            received: 5
        }))
    );
}

#[test]
fn stuck_transmitter_times_out_with_bytes_unsent() {
    let (mut tmcl, serial) = client();
    serial.line().tx_space = 0;
    tmcl.begin(GAP0, 0).unwrap();
    assert!(serial.written().is_empty());
    assert_eq!(
        tmcl.poll(TIMEOUT_US),
        Poll::Ready(Err(Error::Timeout {
            sent: 0,
            received: 0
        }))
    );
}

#[test]
fn garbage_reply_is_an_error_not_a_panic() {
    let (mut tmcl, serial) = client();
    tmcl.begin(GAP0, 0).unwrap();
    serial.push(&[0xAA; FRAME_LEN]);
    assert_eq!(
        tmcl.poll(1),
        Poll::Ready(Err(Error::Protocol(TmclError::BadChecksum {
            expected: 0x50,
            received: 0xAA
        })))
    );
}

#[test]
fn error_status_reaches_the_caller() {
    let (mut tmcl, serial) = client();
    let request = Request::sap(1, 0, axis::TARGET_VELOCITY, i32::MAX);
    tmcl.begin(request, 0).unwrap();
    let head = [2, 1, tmcl::status::INVALID_VALUE, command::SAP, 0, 0, 0, 0];
    serial.push(&head);
    serial.push(&[tmcl::checksum(&head)]);
    assert_eq!(
        tmcl.poll(1),
        Poll::Ready(Err(Error::Protocol(TmclError::InvalidValue)))
    );
}

#[test]
fn reply_to_another_command_is_rejected() {
    let (mut tmcl, serial) = client();
    tmcl.begin(GAP0, 0).unwrap();
    // An MVP reply (fixture bytes) where the GAP's should be.
    serial.push(&[0x02, 0x01, 0x64, 0x04, 0x00, 0x00, 0xC8, 0x00, 0x33]);
    assert_eq!(
        tmcl.poll(1),
        Poll::Ready(Err(Error::Protocol(TmclError::CommandMismatch {
            expected: command::GAP,
            received: command::MVP
        })))
    );
}

#[test]
fn late_reply_to_a_timed_out_exchange_is_discarded_before_the_next() {
    let (mut tmcl, serial) = client();
    tmcl.begin(GAP0, 0).unwrap();
    assert!(matches!(
        tmcl.poll(TIMEOUT_US),
        Poll::Ready(Err(Error::Timeout { .. }))
    ));
    // The old reply turns up, with two bytes of line noise.
    serial.push(&REPLY_51200);
    serial.push(&[0x00, 0xFF]);
    let mvp = Request::mvp(1, 0, mvp::ABSOLUTE, 100);
    tmcl.begin(mvp, 20_000).unwrap();
    assert_eq!(tmcl.discarded_bytes(), 11);
    let mvp_reply = Reply {
        command: command::MVP,
        value: 100,
        ..reply_51200()
    };
    serial.push(&mvp_reply.to_bytes());
    assert_eq!(tmcl.poll(21_000), Poll::Ready(Ok(mvp_reply)));
}

#[test]
fn discarding_is_bounded() {
    let (mut tmcl, serial) = client();
    serial.push(&[0x55; 100]);
    tmcl.begin(GAP0, 0).unwrap();
    // At most 18 stale bytes go per begin; the rest meet the reply check.
    assert_eq!(tmcl.discarded_bytes(), 18);
    assert!(matches!(
        tmcl.poll(1),
        Poll::Ready(Err(Error::Protocol(TmclError::BadChecksum { .. })))
    ));
}

#[test]
fn begin_while_busy_and_poll_while_idle_are_errors() {
    let (mut tmcl, serial) = client();
    assert_eq!(tmcl.poll(0), Poll::Ready(Err(Error::Idle)));
    tmcl.begin(GAP0, 0).unwrap();
    assert_eq!(tmcl.begin(GAP0, 1), Err(Error::Busy));
    // The refused request did not reach the wire.
    assert_eq!(serial.written(), GAP0_BYTES);
}

#[test]
fn serial_errors_end_the_exchange() {
    let (mut tmcl, serial) = client();
    tmcl.begin(GAP0, 0).unwrap();
    serial.line().fail_next_read_ready = Some(ErrorKind::Other);
    assert_eq!(
        tmcl.poll(1),
        Poll::Ready(Err(Error::Serial(ErrorKind::Other)))
    );
    assert!(tmcl.is_idle());
    serial.line().fail_next_read_ready = Some(ErrorKind::BrokenPipe);
    assert_eq!(
        tmcl.begin(GAP0, 2),
        Err(Error::Serial(ErrorKind::BrokenPipe))
    );
    assert!(tmcl.is_idle());
}

#[test]
fn release_returns_the_port() {
    let (tmcl, serial) = client();
    let port = tmcl.release();
    assert!(Rc::ptr_eq(&port.0, &serial.0));
}

// --- the round-robin position poller ------------------------------------

const POSITIONS: [i32; 6] = [0, 51_200, -25_600, 1, -1, i32::MAX];

#[test]
fn poller_reads_every_pump_in_turn_with_the_time() {
    let serial = FakeSerial::with_module(POSITIONS, &[]);
    let mut tmcl = Tmcl::new(serial.clone(), TIMEOUT_US);
    let mut poller = PositionPoller::new(1, [0, 1, 2, 3, 4, 5]);
    assert_eq!(poller.positions(), &[None; 6]);
    // One step per 5 ms cycle: each completes one pump and starts the next.
    let mut updates = Vec::new();
    for cycle in 0..8u64 {
        updates.push(poller.step(&mut tmcl, cycle * 5_000).unwrap());
    }
    assert_eq!(
        updates,
        [
            None,
            Some(0),
            Some(1),
            Some(2),
            Some(3),
            Some(4),
            Some(5),
            Some(0)
        ]
    );
    for (pump, &microsteps) in POSITIONS.iter().enumerate() {
        let read_at_us = if pump == 0 {
            35_000
        } else {
            5_000 * (pump as u64 + 1)
        };
        assert_eq!(
            poller.position(pump),
            Some(Position {
                microsteps,
                read_at_us
            }),
            "pump {pump}"
        );
    }
    assert_eq!(poller.position(6), None);
    let motors: Vec<u8> = serial.requests().iter().map(|r| r.motor).collect();
    assert_eq!(motors, [0, 1, 2, 3, 4, 5, 0, 1]);
    assert!(
        serial
            .requests()
            .iter()
            .all(|r| *r == Request::gap(1, r.motor, axis::ACTUAL_POSITION))
    );
}

#[test]
fn poller_moves_past_a_dead_pump() {
    let serial = FakeSerial::with_module(POSITIONS, &[1]);
    let mut tmcl = Tmcl::new(serial.clone(), TIMEOUT_US);
    let mut poller = PositionPoller::new(1, [0, 1, 2]);
    assert_eq!(poller.step(&mut tmcl, 0), Ok(None));
    assert_eq!(poller.step(&mut tmcl, 1_000), Ok(Some(0)));
    // Pump 1 never answers: pending until the deadline, then its own error.
    assert_eq!(poller.step(&mut tmcl, 5_000), Ok(None));
    assert_eq!(
        poller.step(&mut tmcl, 1_000 + TIMEOUT_US),
        Err(PumpError {
            pump: 1,
            error: Error::Timeout {
                sent: 9,
                received: 0
            }
        })
    );
    assert_eq!(poller.position(1), None);
    // The round goes on with pump 2, then back to 0.
    assert_eq!(poller.step(&mut tmcl, 12_000), Ok(None));
    assert_eq!(poller.step(&mut tmcl, 13_000), Ok(Some(2)));
    assert_eq!(poller.step(&mut tmcl, 14_000), Ok(Some(0)));
    let motors: Vec<u8> = serial.requests().iter().map(|r| r.motor).collect();
    assert_eq!(motors, [0, 1, 2, 0, 1]);
    assert_eq!(
        poller.position(2),
        Some(Position {
            microsteps: -25_600,
            read_at_us: 13_000
        })
    );
}

#[test]
fn poller_leaves_the_loops_own_command_alone() {
    let serial = FakeSerial::with_module(POSITIONS, &[]);
    let mut tmcl = Tmcl::new(serial.clone(), TIMEOUT_US);
    let mut poller = PositionPoller::new(1, [4, 5]);
    assert_eq!(poller.start(&mut tmcl, 0), Ok(true));
    assert_eq!(poller.poll(&mut tmcl, 100), Ok(Some(0)));
    // Between poll and start the bus is idle: the loop sends a stop.
    tmcl.begin(Request::mst(1, 4), 100).unwrap();
    assert_eq!(poller.start(&mut tmcl, 100), Ok(false));
    assert_eq!(poller.poll(&mut tmcl, 200), Ok(None));
    assert!(matches!(
        tmcl.poll(200),
        Poll::Ready(Ok(Reply {
            command: command::MST,
            ..
        }))
    ));
    assert_eq!(poller.step(&mut tmcl, 300), Ok(None));
    assert_eq!(poller.step(&mut tmcl, 400), Ok(Some(1)));
    let commands: Vec<(u8, u8)> = serial
        .requests()
        .iter()
        .map(|r| (r.command, r.motor))
        .collect();
    assert_eq!(
        commands,
        [
            (command::GAP, 4),
            (command::MST, 4),
            (command::GAP, 5),
            (command::GAP, 4)
        ]
    );
    assert_eq!(
        poller.positions(),
        &[
            Some(Position {
                microsteps: -1,
                read_at_us: 100
            }),
            Some(Position {
                microsteps: i32::MAX,
                read_at_us: 400
            })
        ]
    );
}

#[test]
fn poller_reports_a_failed_begin_and_moves_on() {
    let serial = FakeSerial::with_module(POSITIONS, &[]);
    let mut tmcl = Tmcl::new(serial.clone(), TIMEOUT_US);
    let mut poller = PositionPoller::new(1, [0, 1]);
    serial.line().fail_next_read_ready = Some(ErrorKind::Other);
    assert_eq!(
        poller.start(&mut tmcl, 0),
        Err(PumpError {
            pump: 0,
            error: Error::Serial(ErrorKind::Other)
        })
    );
    assert_eq!(poller.start(&mut tmcl, 1), Ok(true));
    assert_eq!(serial.requests()[0].motor, 1);
}

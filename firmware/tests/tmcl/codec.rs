//! Frames against the manual and pytrinamic's fixtures.

use firmware::tmcl::{
    self, DEFAULT_HOST_ADDRESS, DEFAULT_MODULE_ADDRESS, FRAME_LEN, Reply, ReplyStatus, Request,
    TmclError, axis, command, mvp,
};

/// Frames made by `fixtures/make_tmcl_fixtures.py` with pytrinamic.
const FIXTURES: &str = include_str!("../fixtures/tmcl_fixtures.txt");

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
    let reply = Reply::parse_for(&request, DEFAULT_HOST_ADDRESS, &reply_bytes).unwrap();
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
        Reply::parse_for(&gap, DEFAULT_HOST_ADDRESS, &mvp_reply),
        Err(TmclError::CommandMismatch {
            expected: 6,
            received: 4
        })
    );
    // A reply from module 1 to a request for module 3.
    let gap3 = Request::gap(3, 0, axis::ACTUAL_POSITION);
    let gap_reply = [0x02, 0x01, 0x64, 0x06, 0x00, 0x00, 0x00, 0x00, 0x6D];
    assert_eq!(
        Reply::parse_for(&gap3, DEFAULT_HOST_ADDRESS, &gap_reply),
        Err(TmclError::AddressMismatch {
            expected: 3,
            received: 1
        })
    );
    // An error status on someone else's command is a mismatch first.
    let mvp_error = [0x02, 0x01, 0x04, 0x04, 0x00, 0x00, 0x00, 0x00, 0x0B];
    assert_eq!(
        Reply::parse_for(&gap, DEFAULT_HOST_ADDRESS, &mvp_error),
        Err(TmclError::CommandMismatch {
            expected: 6,
            received: 4
        })
    );
    // A corrupt frame is a checksum error before anything else.
    let corrupt = [0x02, 0x05, 0x64, 0x04, 0x00, 0x00, 0x00, 0x00, 0x00];
    assert!(matches!(
        Reply::parse_for(&gap, DEFAULT_HOST_ADDRESS, &corrupt),
        Err(TmclError::BadChecksum { .. })
    ));
}

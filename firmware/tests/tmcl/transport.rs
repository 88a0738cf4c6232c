//! The non-blocking client against the fake port.

use std::rc::Rc;
use std::task::Poll;

use embedded_io::ErrorKind;
use firmware::tmcl::{
    self, DEFAULT_HOST_ADDRESS, Error, FRAME_LEN, Reply, Request, Tmcl, TmclError, axis, command,
    exchange_time_us, mvp,
};

use crate::fake::{FakeSerial, GAP0, GAP0_BYTES, REPLY_51200, TIMEOUT_US, client, reply_51200};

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
    // The request left within `begin`; the reply's deadline runs from the
    // first poll after that.
    assert_eq!(tmcl.poll(5_100), Poll::Pending);
    assert_eq!(tmcl.poll(5_100 + TIMEOUT_US - 1), Poll::Pending);
    assert_eq!(
        tmcl.poll(5_100 + TIMEOUT_US),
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
        tmcl.poll(1_000 + TIMEOUT_US),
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
    assert_eq!(tmcl.poll(0), Poll::Pending);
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
    // At most 18 stale bytes go before the request and 18 once it has
    // left; the rest meet the reply check.
    assert_eq!(tmcl.discarded_bytes(), 36);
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

// --- RS-485: the request's echo and the line's turnaround ---------------

#[test]
fn reply_is_read_only_after_the_request_has_left() {
    let (mut tmcl, serial) = client();
    serial.line().tx_space = 4;
    tmcl.begin(GAP0, 0).unwrap();
    // A frame shows up while the request is still going out: it cannot be
    // the reply. (The fake panics if it is read before the flush.)
    serial.push(&REPLY_51200);
    assert_eq!(tmcl.poll(100), Poll::Pending);
    assert_eq!(serial.line().flushes, 0);
    serial.line().tx_space = 4;
    assert_eq!(tmcl.poll(200), Poll::Pending);
    assert_eq!(serial.line().flushes, 0);
    serial.line().tx_space = 4;
    // The last byte goes, the port flushes, and what came meanwhile goes.
    assert_eq!(tmcl.poll(300), Poll::Pending);
    assert_eq!(serial.line().flushes, 1);
    assert_eq!(serial.written(), GAP0_BYTES);
    assert_eq!(tmcl.discarded_bytes(), 9);
    serial.push(&REPLY_51200);
    assert_eq!(tmcl.poll(400), Poll::Ready(Ok(reply_51200())));
}

#[test]
fn reply_deadline_starts_when_the_request_has_left() {
    let (mut tmcl, serial) = client();
    serial.line().tx_space = 0;
    tmcl.begin(GAP0, 0).unwrap();
    assert_eq!(tmcl.poll(8_000), Poll::Pending);
    // The transmitter frees up late in the send deadline.
    serial.line().tx_space = FRAME_LEN;
    assert_eq!(tmcl.poll(9_000), Poll::Pending);
    assert_eq!(serial.line().flushes, 1);
    // The reply has its whole deadline from the first poll after that,
    // not from `begin`.
    assert_eq!(tmcl.poll(9_500), Poll::Pending);
    assert_eq!(tmcl.poll(9_500 + TIMEOUT_US - 1), Poll::Pending);
    assert_eq!(
        tmcl.poll(9_500 + TIMEOUT_US),
        Poll::Ready(Err(Error::Timeout {
            sent: 9,
            received: 0
        }))
    );
}

#[test]
fn echo_and_noise_while_sending_are_discarded() {
    let (mut tmcl, serial) = client();
    serial.line().echo = true;
    // Turnaround noise before the transceiver's echo of the request.
    serial.push(&[0x00, 0xFF]);
    tmcl.begin(GAP0, 0).unwrap();
    // `begin` dropped the noise before sending; the echo came while sending.
    assert_eq!(tmcl.discarded_bytes(), 2 + 9);
    serial.push(&REPLY_51200);
    assert_eq!(tmcl.poll(100), Poll::Ready(Ok(reply_51200())));
    assert_eq!(tmcl.echoes(), 0);
}

#[test]
fn noise_before_the_reply_is_discarded_with_the_echo() {
    let (mut tmcl, serial) = client();
    serial.line().echo = true;
    serial.line().tx_space = 5;
    tmcl.begin(GAP0, 0).unwrap();
    // The line rings as it turns round, while the rest is still to go.
    serial.push(&[0xFE, 0x00, 0x7F]);
    serial.line().tx_space = 4;
    assert_eq!(tmcl.poll(100), Poll::Pending);
    assert_eq!(tmcl.discarded_bytes(), 3 + 9);
    serial.push(&REPLY_51200);
    assert_eq!(tmcl.poll(200), Poll::Ready(Ok(reply_51200())));
}

#[test]
fn late_echo_is_discarded_and_the_reply_still_awaited() {
    let (mut tmcl, serial) = client();
    tmcl.begin(GAP0, 0).unwrap();
    // Our own request comes back after it had left (an adapter that
    // delivers its echo late).
    serial.push(&GAP0_BYTES);
    assert_eq!(tmcl.poll(100), Poll::Pending);
    assert_eq!(tmcl.echoes(), 1);
    assert!(!tmcl.is_idle());
    serial.push(&REPLY_51200);
    assert_eq!(tmcl.poll(200), Poll::Ready(Ok(reply_51200())));
    assert_eq!(tmcl.echoes(), 1);
}

#[test]
fn late_echo_and_reply_byte_by_byte_complete_in_one_poll() {
    let (mut tmcl, serial) = client();
    serial.line().rx_chunk = 1;
    tmcl.begin(GAP0, 0).unwrap();
    serial.push(&GAP0_BYTES);
    serial.push(&REPLY_51200);
    assert_eq!(tmcl.poll(100), Poll::Ready(Ok(reply_51200())));
    assert_eq!(tmcl.echoes(), 1);
}

#[test]
fn late_echo_does_not_extend_the_deadline() {
    let (mut tmcl, serial) = client();
    tmcl.begin(GAP0, 0).unwrap();
    assert_eq!(tmcl.poll(100), Poll::Pending);
    serial.push(&GAP0_BYTES);
    assert_eq!(tmcl.poll(100 + TIMEOUT_US - 1), Poll::Pending);
    assert_eq!(
        tmcl.poll(100 + TIMEOUT_US),
        Poll::Ready(Err(Error::Timeout {
            sent: 9,
            received: 0
        }))
    );
    assert_eq!(tmcl.echoes(), 1);
}

#[test]
fn reply_to_another_host_or_from_another_module_is_a_protocol_error() {
    let (mut tmcl, serial) = client();
    tmcl.begin(GAP0, 0).unwrap();
    let to_host_3 = Reply {
        reply_address: 3,
        ..reply_51200()
    };
    serial.push(&to_host_3.to_bytes());
    assert_eq!(
        tmcl.poll(1),
        Poll::Ready(Err(Error::Protocol(TmclError::ReplyAddressMismatch {
            expected: DEFAULT_HOST_ADDRESS,
            received: 3
        })))
    );
    tmcl.begin(GAP0, 2).unwrap();
    let from_module_4 = Reply {
        module_address: 4,
        ..reply_51200()
    };
    serial.push(&from_module_4.to_bytes());
    assert_eq!(
        tmcl.poll(3),
        Poll::Ready(Err(Error::Protocol(TmclError::AddressMismatch {
            expected: 1,
            received: 4
        })))
    );
}

#[test]
fn another_host_address_can_be_configured() {
    let serial = FakeSerial::new();
    let mut tmcl = Tmcl::new(serial.clone(), TIMEOUT_US).with_host_address(3);
    tmcl.begin(GAP0, 0).unwrap();
    let to_host_3 = Reply {
        reply_address: 3,
        ..reply_51200()
    };
    serial.push(&to_host_3.to_bytes());
    assert_eq!(tmcl.poll(1), Poll::Ready(Ok(to_host_3)));
    tmcl.begin(GAP0, 2).unwrap();
    serial.push(&REPLY_51200);
    assert_eq!(
        tmcl.poll(3),
        Poll::Ready(Err(Error::Protocol(TmclError::ReplyAddressMismatch {
            expected: 3,
            received: DEFAULT_HOST_ADDRESS
        })))
    );
}

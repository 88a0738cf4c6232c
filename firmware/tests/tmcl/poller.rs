//! The round-robin position poller against a fake module.

use std::task::Poll;

use embedded_io::ErrorKind;
use firmware::tmcl::{
    Error, Position, PositionPoller, PumpError, Reply, Request, Tmcl, axis, command,
};

use crate::fake::{FakeSerial, TIMEOUT_US};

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
    // Pump 1 never answers: pending until the deadline (from the first
    // poll after its request left), then its own error.
    assert_eq!(poller.step(&mut tmcl, 2_000), Ok(None));
    assert_eq!(poller.step(&mut tmcl, 2_000 + TIMEOUT_US - 1), Ok(None));
    assert_eq!(
        poller.step(&mut tmcl, 2_000 + TIMEOUT_US),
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

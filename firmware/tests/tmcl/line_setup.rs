//! The RS-485 direction setup against simulated LPUART8 registers, and the
//! turnaround it gives on the modelled line: DE up for the whole request,
//! down before the module answers.

use std::task::Poll;

use embedded_io::ErrorKind;
use firmware::tmcl::line_setup::{Direction, LineRegisters, set_up_direction};
use firmware::tmcl::{Error, Reply, Request, Tmcl, axis};

use crate::fake::{FakeModule, GAP0, GAP0_BYTES, TIMEOUT_US, reply_51200};
use crate::rs485::{
    Access, LinePort, MUX_MODE, PAD_RESET, RXRTSE, Registers, SION, TXCTSE, TXRTSE, TXRTSPOL,
};

/// The TMCM's telegram pause, 1 ms (global parameter 75 = 1), in bit times
/// at 115200 baud, rounded up.
const PAUSE_BITS: usize = 116;
const BAUD: usize = 115_200;

#[test]
fn drive_enable_sets_the_transmitters_rts_active_high_on_alt2() {
    let mut regs = Registers::after_hal_setup();
    set_up_direction(&mut regs, Direction::DriveEnable);
    assert_eq!(regs.modir, TXRTSE | TXRTSPOL);
    assert_eq!(regs.modir & (RXRTSE | TXCTSE), 0);
    assert_eq!(regs.pad_mux & MUX_MODE, 2, "LPUART8_RTS_B");
    assert_eq!(regs.pad_mux & SION, 0);
    assert!(regs.te);
}

#[test]
fn drive_enable_clears_flow_control_and_keeps_the_other_modir_bits() {
    const IREN: u32 = 1 << 18;
    const TNP: u32 = 0b11 << 16;
    let mut regs = Registers::after_hal_setup();
    regs.modir = RXRTSE | TXCTSE | IREN | TNP;
    regs.pad_mux = PAD_RESET | SION;
    set_up_direction(&mut regs, Direction::DriveEnable);
    assert_eq!(regs.modir, TXRTSE | TXRTSPOL | IREN | TNP);
    assert_eq!(regs.pad_mux, 2);
}

#[test]
fn modir_changes_with_the_transmitter_off_and_the_pad_is_muxed_last() {
    let mut regs = Registers::after_hal_setup();
    set_up_direction(&mut regs, Direction::DriveEnable);
    // Each access with pin 34 after it: an undriven input until the pad
    // is muxed, then low (RTS idle, active high): DE never pulses.
    assert_eq!(
        regs.accesses,
        [
            (Access::TransmitterEnable(false), None),
            (
                Access::Modir {
                    clear: TXCTSE | TXRTSE | TXRTSPOL | RXRTSE,
                    set: TXRTSE | TXRTSPOL
                },
                None
            ),
            (Access::TransmitterEnable(true), None),
            (Access::PadAlt(2), Some(false)),
            (Access::PadSion(false), Some(false)),
        ]
    );
    assert_eq!(regs.modir_writes_with_te, 0);
}

#[test]
fn auto_direction_touches_nothing() {
    let mut regs = Registers::after_hal_setup();
    set_up_direction(&mut regs, Direction::Auto);
    assert!(regs.accesses.is_empty());
    assert_eq!(regs.modir, 0);
    assert_eq!(regs.pad_mux, PAD_RESET, "pin 34 stays a GPIO input");
    assert!(regs.te);
}

fn now_us(port: &LinePort) -> u64 {
    (port.line().slots.len() * 1_000_000 / BAUD) as u64
}

/// One exchange on the modelled line, polled every 10 bit times.
fn exchange(
    tmcl: &mut Tmcl<LinePort>,
    port: &LinePort,
    request: Request,
) -> Result<Reply, Error<ErrorKind>> {
    tmcl.begin(request, now_us(port)).expect("idle client");
    for _ in 0..2_000 {
        port.advance(10);
        if let Poll::Ready(outcome) = tmcl.poll(now_us(port)) {
            return outcome;
        }
    }
    panic!("the client's deadline never came");
}

/// A line set up as `regs` says, with a module whose motor 0 stands at 51200.
fn line_and_client(set_up: impl FnOnce(&mut Registers)) -> (Tmcl<LinePort>, LinePort) {
    let mut module = FakeModule::default();
    module.positions = [51_200, 7, 0, 0, 0, 0];
    let port = LinePort::new(module, PAUSE_BITS);
    set_up(&mut port.line().regs);
    port.advance(20);
    (Tmcl::new(port.clone(), TIMEOUT_US), port)
}

fn indices(line: &crate::rs485::Line, f: impl Fn(&crate::rs485::Slot) -> bool) -> Vec<usize> {
    (0..line.slots.len())
        .filter(|&i| f(&line.slots[i]))
        .collect()
}

#[test]
fn de_is_up_from_the_first_start_bit_to_after_the_last_stop_bit() {
    let (mut tmcl, port) = line_and_client(|r| set_up_direction(r, Direction::DriveEnable));
    assert_eq!(exchange(&mut tmcl, &port, GAP0), Ok(reply_51200()));
    let line = port.line();
    // The request: 9 bytes of 10 bits, back to back.
    let sent = indices(&line, |s| s.sending);
    let (first, last) = (sent[0], sent[sent.len() - 1]);
    assert_eq!(sent, (first..=last).collect::<Vec<_>>());
    assert_eq!(sent.len(), 90);
    // DE rises a bit time before the first start bit and falls a bit time
    // after the last stop bit, and is up at no other time.
    assert_eq!(
        indices(&line, |s| s.de),
        (first - 1..=last + 1).collect::<Vec<_>>()
    );
    assert_eq!(line.module_heard, GAP0_BYTES, "the request arrived whole");
    // `flush` returned once the last stop bit had left (STAT.TC), DE still
    // up for its last bit time: nothing in software drops it early.
    assert_eq!(line.flushed_at, [last + 1]);
    // The module answered after its pause, on a pair we no longer drove.
    let answer = indices(&line, |s| s.module_sending);
    assert_eq!(answer.len(), 90);
    assert_eq!(answer[0], last + 1 + PAUSE_BITS);
    assert!(line.slots.iter().all(|s| s.bus.is_some()), "no collision");
}

#[test]
fn each_request_has_its_own_de_window() {
    let (mut tmcl, port) = line_and_client(|r| set_up_direction(r, Direction::DriveEnable));
    let gap1 = Request::gap(1, 1, axis::ACTUAL_POSITION);
    assert_eq!(exchange(&mut tmcl, &port, GAP0), Ok(reply_51200()));
    let second = exchange(&mut tmcl, &port, gap1);
    assert_eq!(second.map(|r| r.value), Ok(7));
    let line = port.line();
    let rises = indices(&line, |s| s.de)
        .windows(2)
        .filter(|w| w[1] != w[0] + 1)
        .count()
        + 1;
    assert_eq!(rises, 2);
    assert_eq!(line.module_heard, [GAP0_BYTES, gap1.to_bytes()].concat());
}

#[test]
fn any_other_direction_setup_loses_the_exchange_on_the_model() {
    type SetUp = fn(&mut Registers);
    let wrong: [(&str, SetUp); 3] = [
        ("RTS active low", |r| {
            r.set_transmitter_enable(false);
            r.modify_modir(0b1111, TXRTSE);
            r.set_transmitter_enable(true);
            r.set_de_pad_alt(2);
        }),
        ("RTS not from the transmitter", |r| {
            r.modify_modir(0b1111, TXRTSPOL);
            r.set_de_pad_alt(2);
        }),
        ("pad left a GPIO", |r| {
            r.set_transmitter_enable(false);
            r.modify_modir(0b1111, TXRTSE | TXRTSPOL);
            r.set_transmitter_enable(true);
        }),
    ];
    for (what, set_up) in wrong {
        let (mut tmcl, port) = line_and_client(set_up);
        assert_eq!(
            exchange(&mut tmcl, &port, GAP0),
            Err(Error::Timeout {
                sent: 9,
                received: 0
            }),
            "{what}"
        );
        assert!(port.line().module_heard.is_empty(), "{what}");
    }
}

//! LPUART8 at 115200 baud 8N1 on pins 20 (TX) and 21 (RX), to the TMCM-6214
//! through an RS-485 transceiver, as the `embedded-io` port the TMCL client
//! takes.
//!
//! Interrupt-fed both ways. The LPUART holds one word each way (its FIFOs
//! are off after the HAL's reset; on, they hold four, 350 µs), and one pass
//! of the main loop can spend longer than that in blocking I²C transfers:
//! reading and restarting six sensors is about 1.5 ms. Polled from the loop,
//! a TMCL reply arriving then would overrun the receiver, and a request
//! would go out a byte per pass. So the LPUART8 interrupt moves each
//! received byte into a ring and the next queued byte out, and the loop
//! only touches the rings, inside short critical sections.
//!
//! # Direction
//!
//! A plain transceiver (MAX485 and alike, DE and /RE tied together) is
//! driven by the LPUART itself: its transmitter's request-to-send
//! (MODIR.TXRTSE, active high by TXRTSPOL) on pin 34, the pad GPIO_SD_B0_03
//! in its ALT2 mode, LPUART8_RTS_B (teensy4-pins 0.4, `src/t40.rs`, pin
//! table). The LPUART raises it one bit time before a start bit and drops
//! it one bit time after the last stop bit has left (i.MX RT1060 reference
//! manual, LPUART MODIR; imxrt-ral 0.6.2's `MODIR::TXRTSE` says the same),
//! so nothing in software times the turnaround. LPUART6, on pins 0 and 1,
//! has its RTS only on GPIO_EMC_29, which a Teensy 4.0 does not bring out
//! (pin 54 of the 4.1): hence LPUART8. The values and their order (MODIR
//! with the transmitter off, the pad last) are `tmcl::line_setup`'s, tested
//! on the host; here each is one register write. With /RE tied to DE the
//! receiver is off while sending and its output floats: RX has a 22 kΩ
//! pull-up, so that it idles high.
//!
//! With the `rs485-auto-direction` feature pin 34 is left alone, for a
//! transceiver that switches direction by itself. Whether or not it echoes
//! the request back to RX, the TMCL client copes: `flush` here returns only
//! once the transmit-complete flag (STAT.TC) says the request's last stop
//! bit has left, with whatever came in meanwhile already in the ring, and
//! the client discards that before it listens for the reply.

use core::cell::RefCell;

use critical_section::Mutex;
use embedded_io::{ErrorKind, ErrorType, Read, ReadReady, Write, WriteReady};
use firmware::tmcl::line_setup::{
    self, Direction, LineRegisters, MODIR_RXRTSE, MODIR_TXCTSE, MODIR_TXRTSE, MODIR_TXRTSPOL,
};
use heapless::Deque;
use teensy4_bsp::{
    board::{self, Lpuart},
    hal::{
        iomuxc::{self, Config, PullKeeper},
        lpuart::{Interrupts, Status},
    },
    pins::{
        common::{P20, P21},
        t40::P34,
    },
    ral::{self, interrupt},
};

/// The TMCM-6214's default serial rate.
pub const BAUD: u32 = 115_200;
/// Received bytes not yet read: several replies' worth (a reply is 9).
const RX_RING: usize = 64;
/// Bytes waiting to go out: a few requests' worth (a request is 9).
const TX_RING: usize = 32;

/// What a read reports, once, after bytes were lost or garbled on the way
/// in (overrun, framing, noise, parity, or the ring full).
const LINE_FAULT: ErrorKind = ErrorKind::InvalidData;

/// Longest a `flush` waits, µs: a full ring and the two words in the
/// LPUART (data register and shifter), 10 bits each at [`BAUD`], twice
/// over. Only a transmitter that has stopped takes this long.
const FLUSH_LIMIT_US: u32 = 2 * (TX_RING as u32 + 2) * 10 * 1_000_000 / BAUD;
/// Core clock cycles in one `flush` check's pause: 1 µs at one cycle per
/// iteration of `cortex_m::asm::delay`, the M7's fastest.
const FLUSH_PAUSE_CYCLES: u32 = board::ARM_FREQUENCY / 1_000_000;

/// What the interrupt and the loop share.
struct Line {
    uart: Lpuart,
    /// A second handle to LPUART8, for CTRL.TIE alone (and the direction
    /// setup at open): the HAL changes interrupt enables only with the
    /// peripheral disabled, which flushes it.
    ctrl: ral::lpuart::LPUART8,
    rx: Deque<u8, RX_RING>,
    tx: Deque<u8, TX_RING>,
    fault: bool,
}

impl Line {
    /// The interrupt's work: take what arrived, send the next byte.
    fn service(&mut self) {
        self.receive();
        if self.uart.status().contains(Status::TRANSMIT_EMPTY)
            && let Some(byte) = self.tx.pop_front()
        {
            self.uart.write_byte(byte);
        }
        self.arm_transmit();
    }

    /// Moves what the receiver holds into the ring.
    fn receive(&mut self) {
        // One word in the data register, one more in the shifter at most.
        for _ in 0..2 {
            match self.uart.try_read() {
                Ok(Some(byte)) => {
                    if self.rx.push_back(byte).is_err() {
                        self.fault = true;
                    }
                }
                Ok(None) => break,
                Err(_) => self.fault = true,
            }
        }
        if self.uart.status().contains(Status::OVERRUN) {
            // The receiver takes nothing more until this is cleared.
            self.uart.clear_status(Status::OVERRUN);
            self.fault = true;
        }
    }

    /// Whether everything queued has left the line: the ring empty and
    /// STAT.TC set, which the LPUART clears with each write and sets only
    /// after the last stop bit (TRANSMIT_EMPTY is set as soon as the last
    /// word moves into the shifter, a whole byte time too early). What the
    /// receiver holds is moved into the ring first, so a read after this
    /// says `true` sees every byte that came in while we sent.
    fn all_sent(&mut self) -> bool {
        self.receive();
        self.tx.is_empty() && self.uart.status().contains(Status::TRANSMIT_COMPLETE)
    }

    /// Asks for the transmit interrupt while bytes wait to go out.
    fn arm_transmit(&mut self) {
        let tie = u32::from(!self.tx.is_empty());
        ral::modify_reg!(ral::lpuart, self.ctrl, CTRL, TIE: tie);
    }
}

static LINE: Mutex<RefCell<Option<Line>>> = Mutex::new(RefCell::new(None));

/// Runs `f` on the shared line in a critical section; `None` before
/// [`TmclPort::open`] (never after: nothing else borrows it).
fn with_line<R>(f: impl FnOnce(&mut Line) -> R) -> Option<R> {
    critical_section::with(|cs| {
        let mut line = LINE.borrow(cs).try_borrow_mut().ok()?;
        line.as_mut().map(f)
    })
}

#[teensy4_bsp::rt::interrupt]
fn LPUART8() {
    with_line(Line::service);
}

/// The TMCL client's port: a handle to the rings.
pub struct TmclPort {
    _line: (),
}

impl TmclPort {
    /// Configures LPUART8, the transceiver's direction and the interrupt.
    pub fn open(lpuart8: ral::lpuart::LPUART8, tx: P20, mut rx: P21, de: P34) -> Self {
        iomuxc::configure(
            &mut rx,
            Config::modify().set_pull_keeper(Some(PullKeeper::Pullup22k)),
        );
        let mut uart = board::lpuart(lpuart8, tx, rx, BAUD);
        // SAFETY: an alias of LPUART8's registers that changes CTRL.TE and
        // MODIR here, before the interrupt is unmasked and anything is sent,
        // and later only CTRL.TIE, inside the same critical sections as every
        // use of `uart`, so the two never race.
        let ctrl = unsafe { ral::lpuart::LPUART8::instance() };
        uart.disable(|uart| {
            uart.set_interrupts(Interrupts::RECEIVE_FULL | Interrupts::OVERRUN);
        });
        line_setup::set_up_direction(&mut DirectionRegisters { uart: &ctrl, de }, DIRECTION);
        let line = Line {
            uart,
            ctrl,
            rx: Deque::new(),
            tx: Deque::new(),
            fault: false,
        };
        critical_section::with(|cs| LINE.borrow(cs).replace(Some(line)));
        // SAFETY: the handler only touches `LINE` through its critical
        // section; no critical section in this program relies on masking.
        unsafe { cortex_m::peripheral::NVIC::unmask(interrupt::LPUART8) };
        Self { _line: () }
    }
}

/// How this build switches the transceiver's direction.
const DIRECTION: Direction = if cfg!(feature = "rs485-auto-direction") {
    Direction::Auto
} else {
    Direction::DriveEnable
};

// The host-tested bit positions are imxrt-ral's.
const _: () = {
    use ral::lpuart::MODIR;
    assert!(MODIR_TXCTSE == MODIR::TXCTSE::mask);
    assert!(MODIR_TXRTSE == MODIR::TXRTSE::mask);
    assert!(MODIR_TXRTSPOL == MODIR::TXRTSPOL::mask);
    assert!(MODIR_RXRTSE == MODIR::RXRTSE::mask);
};

/// LPUART8 and pin 34 (GPIO_SD_B0_03) as `line_setup` writes them.
struct DirectionRegisters<'a> {
    uart: &'a ral::lpuart::LPUART8,
    de: P34,
}

impl LineRegisters for DirectionRegisters<'_> {
    fn set_transmitter_enable(&mut self, on: bool) {
        ral::modify_reg!(ral::lpuart, self.uart, CTRL, TE: u32::from(on));
    }

    fn modify_modir(&mut self, clear: u32, set: u32) {
        ral::modify_reg!(ral::lpuart, self.uart, MODIR, |modir| (modir & !clear)
            | set);
    }

    fn set_de_pad_alt(&mut self, alt: u32) {
        iomuxc::alternate(&mut self.de, alt);
    }

    fn set_de_pad_sion(&mut self, on: bool) {
        if on {
            iomuxc::set_sion(&mut self.de);
        } else {
            iomuxc::clear_sion(&mut self.de);
        }
    }
}

impl ErrorType for TmclPort {
    type Error = ErrorKind;
}

impl ReadReady for TmclPort {
    /// True when a byte or a fault waits for `read`.
    fn read_ready(&mut self) -> Result<bool, ErrorKind> {
        Ok(with_line(|l| l.fault || !l.rx.is_empty()).unwrap_or(false))
    }
}

impl Read for TmclPort {
    /// What has arrived, up to `buf.len()`; 0 when nothing has (never waits).
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, ErrorKind> {
        with_line(|l| {
            if core::mem::take(&mut l.fault) {
                return Err(LINE_FAULT);
            }
            let mut n = 0;
            for (slot, byte) in buf.iter_mut().zip(core::iter::from_fn(|| l.rx.pop_front())) {
                *slot = byte;
                n += 1;
            }
            Ok(n)
        })
        .unwrap_or(Ok(0))
    }
}

impl WriteReady for TmclPort {
    /// True when the transmit ring has room.
    fn write_ready(&mut self) -> Result<bool, ErrorKind> {
        Ok(with_line(|l| !l.tx.is_full()).unwrap_or(false))
    }
}

impl Write for TmclPort {
    /// Queues what fits, up to `buf.len()`; 0 when the ring is full.
    fn write(&mut self, buf: &[u8]) -> Result<usize, ErrorKind> {
        Ok(with_line(|l| {
            let n = buf
                .iter()
                .take_while(|&&b| l.tx.push_back(b).is_ok())
                .count();
            l.arm_transmit();
            n
        })
        .unwrap_or(0))
    }

    /// Waits until the last byte queued has left the line (its stop bit
    /// sent, STAT.TC), as embedded-io's `flush` means and imxrt-hal's own
    /// blocking `Lpuart::flush` does, but bounded: `TimedOut` after
    /// [`FLUSH_LIMIT_US`]. The interrupt keeps sending meanwhile; each
    /// check is its own short critical section.
    fn flush(&mut self) -> Result<(), ErrorKind> {
        for _ in 0..FLUSH_LIMIT_US {
            if with_line(Line::all_sent).unwrap_or(true) {
                return Ok(());
            }
            cortex_m::asm::delay(FLUSH_PAUSE_CYCLES);
        }
        Err(ErrorKind::TimedOut)
    }
}

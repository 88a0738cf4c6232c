//! A bit-timed model of the board's TMCL line: LPUART8's registers that
//! `line_setup` writes, its transmitter (one data word and the shifter,
//! FIFOs off) with RTS as imxrt-ral's `MODIR::TXRTSE` describes it, pin 34,
//! a MAX485-style transceiver with DE and /RE tied, the RS-485 pair with
//! bias resistors, and a TMCM answering after its telegram pause. The
//! port on top is the board's: rings fed by the interrupt, `flush` waiting
//! for STAT.TC. Time runs in bit times.

use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;

use embedded_io::{ErrorKind, ErrorType, Read, ReadReady, Write, WriteReady};
use firmware::tmcl::line_setup::LineRegisters;
use firmware::tmcl::{FRAME_LEN, Request};

use crate::fake::FakeModule;

/// MODIR bits by position, from imxrt-ral 0.6.2
/// (`src/blocks/imxrt1011/lpuart.rs`), written out here so that a wrong
/// constant in `line_setup` cannot agree with itself.
pub const TXCTSE: u32 = 1 << 0;
pub const TXRTSE: u32 = 1 << 1;
pub const TXRTSPOL: u32 = 1 << 2;
pub const RXRTSE: u32 = 1 << 3;
/// SW_MUX_CTL_PAD: MUX_MODE and SION (imxrt-iomuxc 0.3.2, `src/lib.rs`).
pub const MUX_MODE: u32 = 0b1111;
pub const SION: u32 = 1 << 4;
/// GPIO_SD_B0_03's mux after reset: ALT5, GPIO3_IO15, an input.
pub const PAD_RESET: u32 = 5;

/// One register access, as the board glue makes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    TransmitterEnable(bool),
    Modir { clear: u32, set: u32 },
    PadAlt(u32),
    PadSion(bool),
}

/// The simulated registers, and every access with what pin 34 did after.
#[derive(Debug)]
pub struct Registers {
    pub te: bool,
    pub modir: u32,
    pub pad_mux: u32,
    pub accesses: Vec<(Access, Option<bool>)>,
    /// MODIR writes made while CTRL.TE was set.
    pub modir_writes_with_te: usize,
}

impl Registers {
    /// As `board::lpuart` leaves LPUART8: reset, then TE and RE on.
    pub fn after_hal_setup() -> Self {
        Self {
            te: true,
            modir: 0,
            pad_mux: PAD_RESET,
            accesses: Vec::new(),
            modir_writes_with_te: 0,
        }
    }

    /// Whether the transmitter drives RTS, by MODIR.
    fn txrtse(&self) -> bool {
        self.modir & TXRTSE != 0
    }

    /// Pin 34: `None` while it is not muxed to LPUART8_RTS_B (an input,
    /// nothing driven), else its level for the transmitter's RTS.
    pub fn de_pin(&self, rts_asserted: bool) -> Option<bool> {
        assert_eq!(
            self.modir & (RXRTSE | TXCTSE),
            0,
            "the model knows RTS only as the transmitter's"
        );
        (self.pad_mux & MUX_MODE == 2).then_some(rts_asserted == (self.modir & TXRTSPOL != 0))
    }

    /// Logs `access` with pin 34's idle level after it (`None` too while
    /// MODIR holds flow-control bits the model does not simulate).
    fn record(&mut self, access: Access) {
        let pin = if self.modir & (RXRTSE | TXCTSE) == 0 {
            self.de_pin(false)
        } else {
            None
        };
        self.accesses.push((access, pin));
    }
}

impl LineRegisters for Registers {
    fn set_transmitter_enable(&mut self, on: bool) {
        self.te = on;
        self.record(Access::TransmitterEnable(on));
    }

    fn modify_modir(&mut self, clear: u32, set: u32) {
        if self.te {
            self.modir_writes_with_te += 1;
        }
        self.modir = (self.modir & !clear) | set;
        self.record(Access::Modir { clear, set });
    }

    fn set_de_pad_alt(&mut self, alt: u32) {
        self.pad_mux = (self.pad_mux & !MUX_MODE) | (alt & MUX_MODE);
        self.record(Access::PadAlt(alt));
    }

    fn set_de_pad_sion(&mut self, on: bool) {
        self.pad_mux = if on {
            self.pad_mux | SION
        } else {
            self.pad_mux & !SION
        };
        self.record(Access::PadSion(on));
    }
}

/// One bit time on the line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Slot {
    /// Our transmitter's shifter sends a frame bit (start, data or stop).
    pub sending: bool,
    /// The transceiver's DE (pin 34 high).
    pub de: bool,
    /// The module drives the pair.
    pub module_sending: bool,
    /// The pair: `None` where two drivers disagree.
    pub bus: Option<bool>,
}

/// A UART receiver sampling once per bit time.
#[derive(Default)]
struct Receiver {
    /// Bits of the frame so far, and whether one was unreadable.
    frame: Option<(u16, u8, bool)>,
}

impl Receiver {
    /// A byte, or `Err` for a framing error, once a stop bit is due.
    fn sample(&mut self, level: Option<bool>) -> Option<Result<u8, ()>> {
        let Some((bits, n, garbled)) = self.frame.as_mut() else {
            match level {
                Some(true) => {}
                Some(false) => self.frame = Some((0, 1, false)),
                None => self.frame = Some((0, 1, true)),
            }
            return None;
        };
        *garbled |= level.is_none();
        if *n < 9 {
            *bits |= u16::from(level.unwrap_or(false)) << (*n - 1);
            *n += 1;
            return None;
        }
        let (bits, garbled) = (*bits, *garbled);
        self.frame = None;
        Some(match level {
            Some(true) if !garbled => Ok(bits as u8),
            _ => Err(()),
        })
    }
}

/// The line and everything on it.
pub struct Line {
    pub regs: Registers,
    /// CTRL's TX data register (TDRE when empty) and the shifter: the byte
    /// and the next of its 10 bits.
    data: Option<u8>,
    shifter: Option<(u8, u8)>,
    rts: bool,
    /// In the bit time after the last stop bit, RTS still asserted.
    tail: bool,
    /// The port's rings, as `board/tmcl_port.rs` has them.
    tx_ring: VecDeque<u8>,
    rx_ring: VecDeque<u8>,
    fault: bool,
    receiver: Receiver,
    /// The module, what it has heard, and what it sends, bit by bit.
    module: FakeModule,
    heard: Vec<u8>,
    pub module_heard: Vec<u8>,
    module_receiver: Receiver,
    module_tx: VecDeque<bool>,
    /// Its telegram pause (global parameter 75), bit times.
    pause_bits: usize,
    module_quiet_for: Option<usize>,
    pub slots: Vec<Slot>,
    /// Slot counts at which `flush` returned.
    pub flushed_at: Vec<usize>,
}

/// Transmit ring, as the board's.
const TX_RING: usize = 32;
/// A flush gives up after this many bit times (the board's bound, twice
/// the ring and the two words at 10 bits each).
const FLUSH_LIMIT_BITS: usize = 2 * (TX_RING + 2) * 10;

impl Line {
    fn tick(&mut self) {
        // The interrupt: the next queued byte into an empty data register.
        if self.data.is_none() {
            self.data = self.tx_ring.pop_front();
        }
        let txrtse = self.regs.txrtse();
        if self.shifter.is_none() && (self.rts || !txrtse) && self.regs.te {
            self.shifter = self.data.take().map(|b| (b, 0));
        }
        let (txd, rts, sending) = match self.shifter {
            Some((byte, bit)) => {
                let level = match bit {
                    0 => false,
                    1..=8 => (byte >> (bit - 1)) & 1 == 1,
                    _ => true,
                };
                self.shifter = (bit < 9).then_some((byte, bit + 1));
                self.tail = self.shifter.is_none() && txrtse;
                (level, self.rts, true)
            }
            None if self.tail => {
                // One bit time after the last stop bit, then RTS falls.
                self.tail = false;
                self.rts = self.data.is_some();
                (true, true, false)
            }
            None if txrtse && self.data.is_some() && self.regs.te => {
                // A byte in an empty transmitter: RTS a bit time early.
                self.rts = true;
                (true, true, false)
            }
            None => (true, self.rts, false),
        };
        let de = self.regs.de_pin(rts) == Some(true);
        let module_bit = self.module_next_bit();
        let ours = de.then_some(txd);
        let bus = match (ours, module_bit) {
            (Some(a), Some(b)) if a != b => None,
            (Some(a), _) | (None, Some(a)) => Some(a),
            (None, None) => Some(true), // bias resistors: mark
        };
        // /RE tied to DE: our receiver is off while DE is high, and the RX
        // pull-up holds the pin at mark.
        let rx = if de { Some(true) } else { bus };
        match self.receiver.sample(rx) {
            Some(Ok(byte)) if self.rx_ring.len() < 64 => self.rx_ring.push_back(byte),
            Some(_) => self.fault = true,
            None => {}
        }
        if module_bit.is_none() {
            self.module_listen(bus);
        }
        self.slots.push(Slot {
            sending,
            de,
            module_sending: module_bit.is_some(),
            bus,
        });
    }

    /// STAT.TC: nothing in the data register or the shifter.
    fn transmit_complete(&self) -> bool {
        self.data.is_none() && self.shifter.is_none()
    }

    fn module_next_bit(&mut self) -> Option<bool> {
        match self.module_quiet_for {
            Some(0) => {
                self.module_quiet_for = None;
                self.module_tx.pop_front()
            }
            Some(n) => {
                self.module_quiet_for = Some(n - 1);
                None
            }
            None => self.module_tx.pop_front(),
        }
    }

    /// The module's receiver; a whole request is answered after the pause.
    fn module_listen(&mut self, bus: Option<bool>) {
        let Some(byte) = self.module_receiver.sample(bus) else {
            return;
        };
        let Ok(byte) = byte else {
            self.heard.clear();
            return;
        };
        self.module_heard.push(byte);
        self.heard.push(byte);
        let Ok(frame) = <[u8; FRAME_LEN]>::try_from(self.heard.as_slice()) else {
            return;
        };
        self.heard.clear();
        let Some(reply) = Request::from_bytes(&frame)
            .ok()
            .and_then(|r| self.module.reply(&r))
        else {
            return;
        };
        for byte in reply.to_bytes() {
            self.module_tx.push_back(false);
            self.module_tx.extend((0..8).map(|i| (byte >> i) & 1 == 1));
            self.module_tx.push_back(true);
        }
        self.module_quiet_for = Some(self.pause_bits);
    }
}

/// The board's port on the modelled line.
#[derive(Clone)]
pub struct LinePort(pub Rc<RefCell<Line>>);

impl LinePort {
    /// A line whose module waits `pause_bits` before it answers; the
    /// registers as the HAL leaves them.
    pub fn new(module: FakeModule, pause_bits: usize) -> Self {
        Self(Rc::new(RefCell::new(Line {
            regs: Registers::after_hal_setup(),
            data: None,
            shifter: None,
            rts: false,
            tail: false,
            tx_ring: VecDeque::new(),
            rx_ring: VecDeque::new(),
            fault: false,
            receiver: Receiver::default(),
            module,
            heard: Vec::new(),
            module_heard: Vec::new(),
            module_receiver: Receiver::default(),
            module_tx: VecDeque::new(),
            pause_bits,
            module_quiet_for: None,
            slots: Vec::new(),
            flushed_at: Vec::new(),
        })))
    }

    pub fn line(&self) -> std::cell::RefMut<'_, Line> {
        self.0.borrow_mut()
    }

    /// Lets `bits` bit times pass.
    pub fn advance(&self, bits: usize) {
        let mut line = self.line();
        for _ in 0..bits {
            line.tick();
        }
    }
}

impl ErrorType for LinePort {
    type Error = ErrorKind;
}

impl ReadReady for LinePort {
    fn read_ready(&mut self) -> Result<bool, ErrorKind> {
        let line = self.line();
        Ok(line.fault || !line.rx_ring.is_empty())
    }
}

impl Read for LinePort {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, ErrorKind> {
        let mut line = self.line();
        if std::mem::take(&mut line.fault) {
            return Err(ErrorKind::InvalidData);
        }
        let n = buf.len().min(line.rx_ring.len());
        for (slot, byte) in buf.iter_mut().zip(line.rx_ring.drain(..n)) {
            *slot = byte;
        }
        Ok(n)
    }
}

impl WriteReady for LinePort {
    fn write_ready(&mut self) -> Result<bool, ErrorKind> {
        Ok(self.line().tx_ring.len() < TX_RING)
    }
}

impl Write for LinePort {
    fn write(&mut self, buf: &[u8]) -> Result<usize, ErrorKind> {
        let mut line = self.line();
        let n = buf.len().min(TX_RING - line.tx_ring.len());
        line.tx_ring.extend(&buf[..n]);
        Ok(n)
    }

    /// As the board's: the line runs until the ring is empty and STAT.TC.
    fn flush(&mut self) -> Result<(), ErrorKind> {
        let mut line = self.line();
        for _ in 0..FLUSH_LIMIT_BITS {
            if line.tx_ring.is_empty() && line.transmit_complete() {
                let at = line.slots.len();
                line.flushed_at.push(at);
                return Ok(());
            }
            line.tick();
        }
        Err(ErrorKind::TimedOut)
    }
}

//! The non-blocking TMCL client: one request/reply exchange at a time over
//! an `embedded-io` byte stream, moved on by each poll, ended by a deadline.

use core::task::Poll;

use embedded_io::{Read, ReadReady, Write, WriteReady};

use super::codec::{FRAME_LEN, Reply, Request, TmclError};

/// Time for one exchange at `baud`, µs, rounded up: 18 bytes of 10 bits
/// (start, 8 data, stop). The module's own turnaround comes on top.
pub const fn exchange_time_us(baud: u32) -> u32 {
    const BITS: u64 = 2 * FRAME_LEN as u64 * 10;
    if baud == 0 {
        return u32::MAX;
    }
    let us = (BITS * 1_000_000).div_ceil(baud as u64);
    if us > u32::MAX as u64 {
        u32::MAX
    } else {
        us as u32
    }
}

/// What can end an exchange other than a reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Error<E> {
    /// The serial port's own error.
    Serial(E),
    /// A complete frame came back, and it is wrong or reports a failure.
    Protocol(TmclError),
    /// No complete exchange by the deadline. `sent < 9` means the request
    /// never fully left; `received` in 1..=8 is a short reply.
    Timeout {
        /// Request bytes written.
        sent: u8,
        /// Reply bytes received.
        received: u8,
    },
    /// `begin` while an exchange is in flight.
    Busy,
    /// `poll` with no exchange in flight.
    Idle,
}

/// An exchange in flight.
#[derive(Debug, Clone, Copy)]
struct Exchange {
    request: Request,
    tx: [u8; FRAME_LEN],
    sent: usize,
    rx: [u8; FRAME_LEN],
    received: usize,
    started_us: u64,
}

/// How many stale bytes `begin` discards at most before a request; more
/// than this is left for the reply check to reject.
const MAX_DISCARD: usize = 2 * FRAME_LEN;

/// Non-blocking TMCL client: one exchange at a time, each with a deadline.
///
/// It writes only when `write_ready()` and reads only when `read_ready()`,
/// so no call waits on the port; a request the port cannot take at once
/// goes out over later polls.
///
/// The i.MX RT1062's LPUART holds at most 4 words each way, and a reply's 9
/// bytes arrive within 9 byte times (0.8 ms at 115200). Polled once per
/// 5 ms cycle straight on the LPUART, the receiver would overrun; give the
/// client a port backed by an interrupt- or DMA-fed buffer, or poll it
/// more often than every 4 byte times.
#[derive(Debug)]
pub struct Tmcl<S> {
    serial: S,
    timeout_us: u64,
    exchange: Option<Exchange>,
    discarded: u32,
}

impl<S> Tmcl<S>
where
    S: Read + Write + ReadReady + WriteReady,
{
    /// `timeout_us` bounds each exchange, from `begin` to the last reply
    /// byte; at least [`exchange_time_us`] plus the module's turnaround.
    pub const fn new(serial: S, timeout_us: u64) -> Self {
        Self {
            serial,
            timeout_us,
            exchange: None,
            discarded: 0,
        }
    }

    /// Gives the port back (an exchange in flight is abandoned).
    pub fn release(self) -> S {
        self.serial
    }

    /// Whether `begin` may be called.
    pub const fn is_idle(&self) -> bool {
        self.exchange.is_none()
    }

    /// Stale bytes found before requests (late replies to timed-out
    /// exchanges, line noise), saturating: a health counter for the loop.
    pub const fn discarded_bytes(&self) -> u32 {
        self.discarded
    }

    /// Starts an exchange: drops bytes left over from earlier ones, then
    /// writes as much of the request as the port takes now.
    pub fn begin(&mut self, request: Request, now_us: u64) -> Result<(), Error<S::Error>> {
        if self.exchange.is_some() {
            return Err(Error::Busy);
        }
        self.discard_stale().map_err(Error::Serial)?;
        let mut exchange = Exchange {
            request,
            tx: request.to_bytes(),
            sent: 0,
            rx: [0; FRAME_LEN],
            received: 0,
            started_us: now_us,
        };
        self.send(&mut exchange).map_err(Error::Serial)?;
        self.exchange = Some(exchange);
        Ok(())
    }

    /// Moves the exchange on: writes what is left of the request, reads what
    /// has arrived, and ends it with the reply, an error, or a timeout.
    pub fn poll(&mut self, now_us: u64) -> Poll<Result<Reply, Error<S::Error>>> {
        let Some(mut exchange) = self.exchange.take() else {
            return Poll::Ready(Err(Error::Idle));
        };
        if let Err(e) = self.send(&mut exchange) {
            return Poll::Ready(Err(Error::Serial(e)));
        }
        if exchange.sent == FRAME_LEN
            && let Err(e) = self.receive(&mut exchange)
        {
            return Poll::Ready(Err(Error::Serial(e)));
        }
        if exchange.received == FRAME_LEN {
            return Poll::Ready(
                Reply::parse_for(&exchange.request, &exchange.rx).map_err(Error::Protocol),
            );
        }
        if now_us.saturating_sub(exchange.started_us) >= self.timeout_us {
            return Poll::Ready(Err(Error::Timeout {
                sent: count_u8(exchange.sent),
                received: count_u8(exchange.received),
            }));
        }
        self.exchange = Some(exchange);
        Poll::Pending
    }

    fn discard_stale(&mut self) -> Result<(), S::Error> {
        let mut scratch = [0u8; FRAME_LEN];
        let mut total = 0;
        while total < MAX_DISCARD && self.serial.read_ready()? {
            let n = self.serial.read(&mut scratch)?;
            if n == 0 {
                break;
            }
            total = total.saturating_add(n);
            self.discarded = self.discarded.saturating_add(count_u32(n));
        }
        Ok(())
    }

    fn send(&mut self, exchange: &mut Exchange) -> Result<(), S::Error> {
        // Each write takes at least one byte, so this ends within 9 rounds.
        for _ in 0..FRAME_LEN {
            let Some(rest) = exchange.tx.get(exchange.sent..) else {
                break;
            };
            if rest.is_empty() || !self.serial.write_ready()? {
                break;
            }
            let n = self.serial.write(rest)?;
            if n == 0 {
                break;
            }
            exchange.sent = exchange.sent.saturating_add(n).min(FRAME_LEN);
        }
        Ok(())
    }

    fn receive(&mut self, exchange: &mut Exchange) -> Result<(), S::Error> {
        // Each read yields at least one byte, so this ends within 9 rounds.
        for _ in 0..FRAME_LEN {
            let Some(rest) = exchange.rx.get_mut(exchange.received..) else {
                break;
            };
            if rest.is_empty() || !self.serial.read_ready()? {
                break;
            }
            let n = self.serial.read(rest)?;
            if n == 0 {
                break;
            }
            exchange.received = exchange.received.saturating_add(n).min(FRAME_LEN);
        }
        Ok(())
    }
}

fn count_u8(n: usize) -> u8 {
    u8::try_from(n).unwrap_or(u8::MAX)
}

fn count_u32(n: usize) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

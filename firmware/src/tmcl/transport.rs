//! The TMCL client: one request/reply exchange at a time over an
//! `embedded-io` byte stream, moved on by each poll, ended by a deadline.
//!
//! On RS-485 the line is shared both ways, so the client keeps to the
//! turns of a half-duplex bus: the reply is listened for only once the
//! request has left the UART (`flush`, which on the board waits for the
//! transmit-complete flag), whatever arrived while it was going out (our own
//! echo through the transceiver, noise as the line turns round) is thrown
//! away, and a frame equal to the request is taken for a late echo, not
//! for the reply.

use core::task::Poll;

use embedded_io::{Read, ReadReady, Write, WriteReady};

use super::codec::{DEFAULT_HOST_ADDRESS, FRAME_LEN, Reply, Request, TmclError};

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

/// Where an exchange stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// The request is going to the port; the send deadline runs from
    /// `begin`.
    Sending,
    /// The port has put the request's last stop bit on the line. The reply's
    /// deadline starts at the next poll, with a clock reading taken after
    /// the flush returned.
    Sent,
    /// Listening for the reply since this time (µs).
    Listening(u64),
}

/// How an exchange ends.
type Outcome<E> = Result<Reply, Error<E>>;

/// An exchange in flight.
#[derive(Debug, Clone, Copy)]
struct Exchange {
    request: Request,
    tx: [u8; FRAME_LEN],
    sent: usize,
    rx: [u8; FRAME_LEN],
    received: usize,
    started_us: u64,
    phase: Phase,
}

/// How many bytes are discarded at most at once, before a request or once
/// it has left; more than this is left for the reply check to reject.
const MAX_DISCARD: usize = 2 * FRAME_LEN;

/// TMCL client: one exchange at a time, each with a deadline.
///
/// It writes only when `write_ready()` and reads only when `read_ready()`.
/// The one wait is `flush`, called in the same call as the write that
/// hands the port the request's last byte, so that it always spans the
/// moment the request leaves: it lasts what is left of the request's own
/// 9 byte times on the wire (at most 781 µs at 115200 baud), a bounded
/// transfer like an I²C one. What the port holds when `flush` returns
/// arrived while we were sending and is discarded: on an RS-485 line with
/// an auto-direction transceiver that is our own echo and turnaround noise,
/// never the reply (the module only starts it after our last stop bit, and
/// it takes a byte time to arrive).
///
/// The port must implement `flush` as embedded-io defines it: it returns
/// once the bytes written have reached the line, the last stop bit sent
/// (on the i.MX RT1062's LPUART, the transmit-complete flag STAT.TC, not
/// the transmit-empty one), within a bound of its own.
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
    host_address: u8,
    exchange: Option<Exchange>,
    discarded: u32,
    echoes: u32,
}

impl<S> Tmcl<S>
where
    S: Read + Write + ReadReady + WriteReady,
{
    /// `timeout_us` bounds each half of an exchange: the request's going
    /// out, from `begin`, and the reply, from the first poll after the
    /// request left to its last byte; at least [`exchange_time_us`] plus the
    /// module's turnaround. Replies must be addressed to
    /// [`DEFAULT_HOST_ADDRESS`] (see [`with_host_address`](Self::with_host_address)).
    pub const fn new(serial: S, timeout_us: u64) -> Self {
        Self {
            serial,
            timeout_us,
            host_address: DEFAULT_HOST_ADDRESS,
            exchange: None,
            discarded: 0,
            echoes: 0,
        }
    }

    /// For a module whose serial host address (its replies' first byte)
    /// is not the default.
    #[must_use]
    pub const fn with_host_address(mut self, host_address: u8) -> Self {
        self.host_address = host_address;
        self
    }

    /// Gives the port back (an exchange in flight is abandoned).
    pub fn release(self) -> S {
        self.serial
    }

    /// Whether `begin` may be called.
    pub const fn is_idle(&self) -> bool {
        self.exchange.is_none()
    }

    /// Bytes thrown away, saturating: stale ones found before a request
    /// (late replies to timed-out exchanges, line noise) and those that
    /// arrived while a request went out (echo, turnaround noise). A health
    /// counter for the loop.
    pub const fn discarded_bytes(&self) -> u32 {
        self.discarded
    }

    /// Frames equal to the request that came back after it had left (a
    /// late echo), each discarded while the client went on waiting for
    /// the reply; saturating. On a line whose transceiver does not echo,
    /// anything but 0 means the wiring or the transceiver is not what the
    /// board assumes.
    pub const fn echoes(&self) -> u32 {
        self.echoes
    }

    /// Starts an exchange: drops bytes left over from earlier ones, then
    /// writes as much of the request as the port takes now (and, if that is
    /// all of it, waits for it to leave).
    pub fn begin(&mut self, request: Request, now_us: u64) -> Result<(), Error<S::Error>> {
        if self.exchange.is_some() {
            return Err(Error::Busy);
        }
        self.discard_pending().map_err(Error::Serial)?;
        let mut exchange = Exchange {
            request,
            tx: request.to_bytes(),
            sent: 0,
            rx: [0; FRAME_LEN],
            received: 0,
            started_us: now_us,
            phase: Phase::Sending,
        };
        self.send(&mut exchange).map_err(Error::Serial)?;
        self.exchange = Some(exchange);
        Ok(())
    }

    /// Moves the exchange on: writes what is left of the request, reads what
    /// has arrived once it has left, and ends it with the reply, an error,
    /// or a timeout.
    pub fn poll(&mut self, now_us: u64) -> Poll<Result<Reply, Error<S::Error>>> {
        let Some(mut exchange) = self.exchange.take() else {
            return Poll::Ready(Err(Error::Idle));
        };
        match self.step(&mut exchange, now_us) {
            Ok(Poll::Pending) => {
                self.exchange = Some(exchange);
                Poll::Pending
            }
            Ok(Poll::Ready(outcome)) => Poll::Ready(outcome),
            Err(e) => Poll::Ready(Err(Error::Serial(e))),
        }
    }

    /// One poll's work on `exchange`; `Pending` keeps it in flight.
    fn step(
        &mut self,
        exchange: &mut Exchange,
        now_us: u64,
    ) -> Result<Poll<Outcome<S::Error>>, S::Error> {
        let since_us = match exchange.phase {
            Phase::Sending => {
                self.send(exchange)?;
                if exchange.phase != Phase::Sending {
                    return Ok(Poll::Pending);
                }
                return Ok(self.deadline(exchange, exchange.started_us, now_us));
            }
            Phase::Sent => {
                exchange.phase = Phase::Listening(now_us);
                now_us
            }
            Phase::Listening(since_us) => since_us,
        };
        if let Some(outcome) = self.receive(exchange)? {
            return Ok(Poll::Ready(outcome));
        }
        Ok(self.deadline(exchange, since_us, now_us))
    }

    /// A timeout once `timeout_us` have passed since `since_us`.
    fn deadline(&self, exchange: &Exchange, since_us: u64, now_us: u64) -> Poll<Outcome<S::Error>> {
        if now_us.saturating_sub(since_us) >= self.timeout_us {
            Poll::Ready(Err(Error::Timeout {
                sent: count_u8(exchange.sent),
                received: count_u8(exchange.received),
            }))
        } else {
            Poll::Pending
        }
    }

    /// Reads and drops what the port holds, at most [`MAX_DISCARD`] bytes.
    fn discard_pending(&mut self) -> Result<(), S::Error> {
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

    /// Writes what the port takes of the request; once it has all of it,
    /// waits for it to leave and drops what arrived meanwhile.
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
        if exchange.sent == FRAME_LEN {
            self.serial.flush()?;
            self.discard_pending()?;
            exchange.phase = Phase::Sent;
        }
        Ok(())
    }

    /// Reads what has arrived of the reply; `Some` once a whole frame is
    /// in that is not an echo of the request. Each read yields at least one
    /// byte, so this reads within its bound an echo and a reply that come
    /// a byte at a time.
    fn receive(&mut self, exchange: &mut Exchange) -> Result<Option<Outcome<S::Error>>, S::Error> {
        for _ in 0..2 * FRAME_LEN {
            let Some(rest) = exchange.rx.get_mut(exchange.received..) else {
                break;
            };
            if !self.serial.read_ready()? {
                break;
            }
            let n = self.serial.read(rest)?;
            if n == 0 {
                break;
            }
            exchange.received = exchange.received.saturating_add(n).min(FRAME_LEN);
            if exchange.received == FRAME_LEN {
                if exchange.rx != exchange.tx {
                    let reply =
                        Reply::parse_for(&exchange.request, self.host_address, &exchange.rx);
                    return Ok(Some(reply.map_err(Error::Protocol)));
                }
                self.echoes = self.echoes.saturating_add(1);
                exchange.received = 0;
            }
        }
        Ok(None)
    }
}

fn count_u8(n: usize) -> u8 {
    u8::try_from(n).unwrap_or(u8::MAX)
}

fn count_u32(n: usize) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

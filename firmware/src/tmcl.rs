//! TMCL, the 9-byte binary protocol of the Trinamic TMCM-6214, over a byte
//! stream.
//!
//! Three layers: a pure codec ([`Request`], [`Reply`]); a non-blocking client
//! ([`Tmcl`]) that moves one request/reply exchange forward each time it is
//! polled and gives up at a deadline; and a round-robin [`PositionPoller`]
//! that keeps each pump's last actual position with the time it was read.
//!
//! Bus time: one exchange is 9 bytes out and 9 back at 10 bits a byte (8N1),
//! `180 / baud` seconds plus the module's turnaround ([`exchange_time_us`]):
//! 1563 µs at 115200 baud, 196 µs at 921600. Six pumps at 115200 do not fit
//! in one 5 ms cycle, so the poller reads one pump per exchange and spreads
//! a round over as many cycles as the baud rate needs.

use core::task::Poll;

use embedded_io::{Read, ReadReady, Write, WriteReady};

/// Every TMCL request and reply is this long.
pub const FRAME_LEN: usize = 9;

/// The module address a TMCM-6214 ships with.
pub const DEFAULT_MODULE_ADDRESS: u8 = 1;

/// TMCL command numbers used by the rig.
pub mod command {
    /// Motor stop.
    pub const MST: u8 = 3;
    /// Move to position (type: [`super::mvp`]).
    pub const MVP: u8 = 4;
    /// Set axis parameter.
    pub const SAP: u8 = 5;
    /// Get axis parameter.
    pub const GAP: u8 = 6;
}

/// MVP types.
pub mod mvp {
    /// Move to an absolute position (microsteps).
    pub const ABSOLUTE: u8 = 0;
    /// Move by a signed offset from the current target (microsteps).
    pub const RELATIVE: u8 = 1;
}

/// Axis parameter numbers (the `type_` of SAP/GAP).
pub mod axis {
    /// Target position, microsteps.
    pub const TARGET_POSITION: u8 = 0;
    /// Actual position, microsteps.
    pub const ACTUAL_POSITION: u8 = 1;
    /// Target velocity.
    pub const TARGET_VELOCITY: u8 = 2;
    /// Actual velocity.
    pub const ACTUAL_VELOCITY: u8 = 3;
    /// 1 once the actual position equals the target.
    pub const POSITION_REACHED: u8 = 8;
}

/// Status codes a module may send (`status` byte of a reply).
pub mod status {
    /// Success.
    pub const OK: u8 = 100;
    /// Success; command stored in EEPROM (download mode).
    pub const STORED_TO_EEPROM: u8 = 101;
    /// The module saw a wrong checksum in the request.
    pub const WRONG_CHECKSUM: u8 = 1;
    /// Unknown command number.
    pub const INVALID_COMMAND: u8 = 2;
    /// Type (parameter number) not valid for the command.
    pub const WRONG_TYPE: u8 = 3;
    /// Value out of range.
    pub const INVALID_VALUE: u8 = 4;
    /// Configuration EEPROM locked.
    pub const EEPROM_LOCKED: u8 = 5;
    /// Command not available in this module or mode.
    pub const COMMAND_NOT_AVAILABLE: u8 = 6;
}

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

/// 8-bit sum of `bytes`: the last byte of every frame sums its first 8.
pub fn checksum(bytes: &[u8]) -> u8 {
    bytes.iter().fold(0u8, |sum, &b| sum.wrapping_add(b))
}

/// Appends the checksum to the first 8 bytes of a frame.
fn frame(head: [u8; FRAME_LEN - 1]) -> [u8; FRAME_LEN] {
    let [a, b, c, d, e, f, g, h] = head;
    [a, b, c, d, e, f, g, h, checksum(&head)]
}

/// What a TMCL frame can be wrong about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TmclError {
    /// Status 1: the module saw a wrong checksum in our request.
    WrongChecksum,
    /// Status 2.
    InvalidCommand,
    /// Status 3.
    WrongType,
    /// Status 4.
    InvalidValue,
    /// Status 5.
    EepromLocked,
    /// Status 6.
    CommandNotAvailable,
    /// A status code the protocol does not define (pytrinamic also knows
    /// 9, "maximum exceeded").
    UnknownStatus(u8),
    /// The frame's own checksum is wrong: corrupted or misaligned bytes.
    BadChecksum {
        /// Sum of the first 8 bytes.
        expected: u8,
        /// The 9th byte.
        received: u8,
    },
    /// The reply names another module than the one asked.
    AddressMismatch {
        /// The request's module address.
        expected: u8,
        /// The reply's module address.
        received: u8,
    },
    /// The reply answers another command than the one sent.
    CommandMismatch {
        /// The request's command.
        expected: u8,
        /// The reply's command.
        received: u8,
    },
}

/// One request frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Request {
    /// Module address.
    pub address: u8,
    /// Command number ([`command`]).
    pub command: u8,
    /// Type: parameter number or command mode.
    pub type_: u8,
    /// Motor or bank number.
    pub motor: u8,
    /// Value, sent big-endian two's complement.
    pub value: i32,
}

impl Request {
    /// GAP: read axis parameter `parameter` of `motor`.
    pub const fn gap(address: u8, motor: u8, parameter: u8) -> Self {
        Self {
            address,
            command: command::GAP,
            type_: parameter,
            motor,
            value: 0,
        }
    }

    /// SAP: set axis parameter `parameter` of `motor` to `value`.
    pub const fn sap(address: u8, motor: u8, parameter: u8, value: i32) -> Self {
        Self {
            address,
            command: command::SAP,
            type_: parameter,
            motor,
            value,
        }
    }

    /// MVP: move `motor` (`mode` from [`mvp`]) to/by `microsteps`.
    pub const fn mvp(address: u8, motor: u8, mode: u8, microsteps: i32) -> Self {
        Self {
            address,
            command: command::MVP,
            type_: mode,
            motor,
            value: microsteps,
        }
    }

    /// MST: stop `motor`.
    pub const fn mst(address: u8, motor: u8) -> Self {
        Self {
            address,
            command: command::MST,
            type_: 0,
            motor,
            value: 0,
        }
    }

    /// The 9 bytes on the wire.
    pub fn to_bytes(&self) -> [u8; FRAME_LEN] {
        let [v0, v1, v2, v3] = self.value.to_be_bytes();
        frame([
            self.address,
            self.command,
            self.type_,
            self.motor,
            v0,
            v1,
            v2,
            v3,
        ])
    }

    /// Decodes a request, e.g. in a simulated module; checks the checksum.
    pub fn from_bytes(bytes: &[u8; FRAME_LEN]) -> Result<Self, TmclError> {
        let [address, command, type_, motor, v0, v1, v2, v3, _] = *bytes;
        verify_checksum(bytes)?;
        Ok(Self {
            address,
            command,
            type_,
            motor,
            value: i32::from_be_bytes([v0, v1, v2, v3]),
        })
    }
}

/// Checks a frame's 9th byte against the sum of its first 8.
fn verify_checksum(bytes: &[u8; FRAME_LEN]) -> Result<(), TmclError> {
    let [a, b, c, d, e, f, g, h, received] = *bytes;
    let expected = checksum(&[a, b, c, d, e, f, g, h]);
    if expected == received {
        Ok(())
    } else {
        Err(TmclError::BadChecksum { expected, received })
    }
}

/// The two success codes; anything else is a [`TmclError`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplyStatus {
    /// 100.
    Ok,
    /// 101.
    StoredToEeprom,
}

impl ReplyStatus {
    fn from_code(code: u8) -> Result<Self, TmclError> {
        match code {
            status::OK => Ok(Self::Ok),
            status::STORED_TO_EEPROM => Ok(Self::StoredToEeprom),
            status::WRONG_CHECKSUM => Err(TmclError::WrongChecksum),
            status::INVALID_COMMAND => Err(TmclError::InvalidCommand),
            status::WRONG_TYPE => Err(TmclError::WrongType),
            status::INVALID_VALUE => Err(TmclError::InvalidValue),
            status::EEPROM_LOCKED => Err(TmclError::EepromLocked),
            status::COMMAND_NOT_AVAILABLE => Err(TmclError::CommandNotAvailable),
            other => Err(TmclError::UnknownStatus(other)),
        }
    }

    const fn code(self) -> u8 {
        match self {
            Self::Ok => status::OK,
            Self::StoredToEeprom => status::STORED_TO_EEPROM,
        }
    }
}

/// One successful reply frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Reply {
    /// The host address the module replies to (a module setting, 2 by
    /// default); not checked, the checksum catches misframing.
    pub reply_address: u8,
    /// The replying module.
    pub module_address: u8,
    /// Which success.
    pub status: ReplyStatus,
    /// The command answered.
    pub command: u8,
    /// Value, e.g. the parameter GAP asked for.
    pub value: i32,
}

impl Reply {
    /// Decodes a reply on its own: checksum, then status.
    pub fn parse(bytes: &[u8; FRAME_LEN]) -> Result<Self, TmclError> {
        let [
            reply_address,
            module_address,
            code,
            command,
            v0,
            v1,
            v2,
            v3,
            _,
        ] = *bytes;
        verify_checksum(bytes)?;
        Ok(Self {
            reply_address,
            module_address,
            status: ReplyStatus::from_code(code)?,
            command,
            value: i32::from_be_bytes([v0, v1, v2, v3]),
        })
    }

    /// Decodes the reply to `request`: checksum, then that it comes from
    /// the module asked and echoes the command sent (a stale reply to an
    /// earlier request must not pass as this one's), then status.
    pub fn parse_for(request: &Request, bytes: &[u8; FRAME_LEN]) -> Result<Self, TmclError> {
        let [_, module_address, _, command, _, _, _, _, _] = *bytes;
        verify_checksum(bytes)?;
        if module_address != request.address {
            return Err(TmclError::AddressMismatch {
                expected: request.address,
                received: module_address,
            });
        }
        if command != request.command {
            return Err(TmclError::CommandMismatch {
                expected: request.command,
                received: command,
            });
        }
        Self::parse(bytes)
    }

    /// The 9 bytes on the wire, e.g. for a simulated module.
    pub fn to_bytes(&self) -> [u8; FRAME_LEN] {
        let [v0, v1, v2, v3] = self.value.to_be_bytes();
        frame([
            self.reply_address,
            self.module_address,
            self.status.code(),
            self.command,
            v0,
            v1,
            v2,
            v3,
        ])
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

/// A pump's actual position and when it was read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Position {
    /// GAP 1, microsteps.
    pub microsteps: i32,
    /// Clock time of the poll that received the reply, µs. The module
    /// sampled the position between the request and this time.
    pub read_at_us: u64,
}

/// An exchange for one pump failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PumpError<E> {
    /// Index into the poller's motor list.
    pub pump: usize,
    /// What went wrong.
    pub error: Error<E>,
}

/// Reads the actual position (GAP 1) of N ≤ 8 pumps in turn, one exchange
/// at a time, keeping the last good value of each with its time.
///
/// It shares the [`Tmcl`] with the loop's own commands: it begins a request
/// only when the client is idle and only polls an exchange it began, so a
/// command the loop starts between [`poll`](Self::poll) and
/// [`start`](Self::start) goes first. A failed pump keeps its last position
/// (the loop judges staleness by `read_at_us`) and the turn moves on, so one
/// dead axis cannot starve the others.
#[derive(Debug, Clone)]
pub struct PositionPoller<const N: usize> {
    module_address: u8,
    motors: [u8; N],
    next: usize,
    in_flight: bool,
    positions: [Option<Position>; N],
}

impl<const N: usize> PositionPoller<N> {
    /// Polls `motors` (motor numbers on the module) in order.
    pub const fn new(module_address: u8, motors: [u8; N]) -> Self {
        const { assert!(N >= 1 && N <= 8, "a PositionPoller has 1 to 8 pumps") };
        Self {
            module_address,
            motors,
            next: 0,
            in_flight: false,
            positions: [None; N],
        }
    }

    /// Moves the turn on; returns the pump whose turn it was.
    fn advance(&mut self) -> usize {
        let pump = self.next;
        // `next < N`, so this neither overflows nor divides by zero (N ≥ 1).
        self.next = (pump + 1) % N;
        pump
    }

    /// The last good position of pump `pump` (index into the motor list).
    pub fn position(&self, pump: usize) -> Option<Position> {
        self.positions.get(pump).copied().flatten()
    }

    /// All pumps' last good positions.
    pub const fn positions(&self) -> &[Option<Position>; N] {
        &self.positions
    }

    /// Finishes this poller's exchange if it is in flight. `Ok(Some(pump))`
    /// when pump `pump` has a new position.
    pub fn poll<S>(
        &mut self,
        tmcl: &mut Tmcl<S>,
        now_us: u64,
    ) -> Result<Option<usize>, PumpError<S::Error>>
    where
        S: Read + Write + ReadReady + WriteReady,
    {
        if !self.in_flight {
            return Ok(None);
        }
        let Poll::Ready(result) = tmcl.poll(now_us) else {
            return Ok(None);
        };
        self.in_flight = false;
        let pump = self.advance();
        match result {
            Ok(reply) => {
                if let Some(slot) = self.positions.get_mut(pump) {
                    *slot = Some(Position {
                        microsteps: reply.value,
                        read_at_us: now_us,
                    });
                }
                Ok(Some(pump))
            }
            Err(error) => Err(PumpError { pump, error }),
        }
    }

    /// Begins the next pump's GAP 1 if the client is idle. `Ok(true)` when
    /// a request went out (or started to).
    pub fn start<S>(&mut self, tmcl: &mut Tmcl<S>, now_us: u64) -> Result<bool, PumpError<S::Error>>
    where
        S: Read + Write + ReadReady + WriteReady,
    {
        if self.in_flight || !tmcl.is_idle() {
            return Ok(false);
        }
        let Some(&motor) = self.motors.get(self.next) else {
            return Ok(false);
        };
        let request = Request::gap(self.module_address, motor, axis::ACTUAL_POSITION);
        match tmcl.begin(request, now_us) {
            Ok(()) => {
                self.in_flight = true;
                Ok(true)
            }
            Err(error) => Err(PumpError {
                pump: self.advance(),
                error,
            }),
        }
    }

    /// `poll` then `start`: one call per loop cycle keeps the round going
    /// when the loop has no command of its own to send.
    pub fn step<S>(
        &mut self,
        tmcl: &mut Tmcl<S>,
        now_us: u64,
    ) -> Result<Option<usize>, PumpError<S::Error>>
    where
        S: Read + Write + ReadReady + WriteReady,
    {
        let updated = self.poll(tmcl, now_us)?;
        self.start(tmcl, now_us)?;
        Ok(updated)
    }
}

/// Syringe pump geometry: microsteps to fluid volume.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyringeGeometry {
    /// Fluid volume displaced per microstep, µL.
    pub ul_per_microstep: f32,
}

impl SyringeGeometry {
    /// From a calibrated volume per microstep.
    pub const fn new(ul_per_microstep: f32) -> Self {
        Self { ul_per_microstep }
    }

    /// From the mechanics: a plunger of bore `bore_mm` driven by a lead
    /// screw advancing `lead_mm_per_rev` per turn of a motor with
    /// `steps_per_rev` full steps, each split into `microsteps`.
    ///
    /// µL/microstep = π (bore/2)² · lead / (steps · microsteps), since
    /// 1 mm³ = 1 µL.
    pub fn from_mechanics(
        bore_mm: f32,
        lead_mm_per_rev: f32,
        steps_per_rev: u16,
        microsteps: u16,
    ) -> Self {
        let radius = bore_mm / 2.0;
        let ul_per_rev = core::f32::consts::PI * radius * radius * lead_mm_per_rev;
        let microsteps_per_rev = f32::from(steps_per_rev) * f32::from(microsteps);
        Self::new(ul_per_rev / microsteps_per_rev)
    }

    /// Fluid volume at `microsteps` of actual position, µL. The sign follows
    /// the position's; which direction fills is the configuration's.
    pub fn volume_ul(&self, microsteps: i32) -> f32 {
        microsteps as f32 * self.ul_per_microstep
    }
}

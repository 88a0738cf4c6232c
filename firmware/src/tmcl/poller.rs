//! The round-robin position poller: each pump's last actual position with
//! the time it was read.

use core::task::Poll;

use embedded_io::{Read, ReadReady, Write, WriteReady};

use super::codec::{Request, axis};
use super::transport::{Error, Tmcl};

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

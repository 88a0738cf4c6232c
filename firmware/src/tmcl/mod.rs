//! TMCL, the 9-byte binary protocol of the Trinamic TMCM-6214, over a byte
//! stream.
//!
//! Three layers: a pure codec ([`Request`], [`Reply`]); a client ([`Tmcl`])
//! that moves one request/reply exchange forward each time it is polled,
//! keeps to the turns of a half-duplex RS-485 line and gives up at a
//! deadline; and a round-robin [`PositionPoller`] that keeps each pump's
//! last actual position with the time it was read and tells when the
//! module has restarted ([`ResetDetection`]). [`SyringeGeometry`] turns a
//! position into a volume. [`line_setup`] holds the register values that
//! make the board's LPUART drive the RS-485 transceiver's direction.
//!
//! Bus time: one exchange is 9 bytes out and 9 back at 10 bits a byte (8N1),
//! `180 / baud` seconds plus the module's turnaround ([`exchange_time_us`]):
//! 1563 µs at 115200 baud, 196 µs at 921600. Six pumps at 115200 do not fit
//! in one 5 ms cycle, so the poller reads one pump per exchange and spreads
//! a round over as many cycles as the baud rate needs.

mod codec;
pub mod line_setup;
mod poller;
mod reset;
mod syringe;
mod transport;

pub use codec::{
    DEFAULT_HOST_ADDRESS, DEFAULT_MODULE_ADDRESS, FRAME_LEN, Reply, ReplyStatus, Request,
    TmclError, axis, bank, checksum, command, mvp, status,
};
pub use poller::{Position, PositionPoller, PumpError};
pub use reset::{ResetCause, ResetDetection, marker};
pub use syringe::SyringeGeometry;
pub use transport::{Error, Tmcl, exchange_time_us};

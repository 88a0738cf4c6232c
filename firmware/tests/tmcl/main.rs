//! The TMCL driver: the codec against fixtures from pytrinamic, and the
//! non-blocking client and position poller against a fake serial port, the
//! RS-485 direction setup against simulated registers and a bit-timed line.

mod codec;
mod fake;
mod line_setup;
mod poller;
mod rs485;
mod syringe;
mod transport;

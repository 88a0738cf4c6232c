//! The TMCL driver: the codec against fixtures from pytrinamic, and the
//! non-blocking client and position poller against a fake serial port.

mod codec;
mod fake;
mod poller;
mod syringe;
mod transport;

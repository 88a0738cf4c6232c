//! The protocol's tests: one binary, one module per concern.

mod common;
mod corruption;
mod fixed_size;
mod round_trip;
mod sizes;
mod upload;
mod wire_examples;

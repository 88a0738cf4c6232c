//! Time source shared by the device loop and the drivers' timeouts.

/// A monotonic microsecond clock.
///
/// The drivers never sleep: they compare the time a transfer started with
/// `now_us()` to decide whether it is ready or has timed out. `u64`
/// microseconds do not wrap in the life of the rig (about 584 000 years).
pub trait Clock {
    /// Microseconds since an arbitrary fixed origin; never decreases.
    fn now_us(&self) -> u64;
}

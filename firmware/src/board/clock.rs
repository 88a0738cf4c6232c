//! The device's microsecond clock: GPT1 counting the 1 MHz PERCLK.
//!
//! GPT rather than the DWT cycle counter: at 1 MHz the count is already in
//! µs (the DWT's 600 MHz would need a 64-bit division per read) and its
//! 32 bits wrap every 71.6 minutes instead of every 7.2 seconds.

use core::cell::Cell;

use firmware::Clock;
use teensy4_bsp::{
    board,
    hal::gpt::{ClockSource, Gpt, Mode},
};

const _: () = assert!(
    board::PERCLK_FREQUENCY == 1_000_000,
    "GPT1 counts microseconds only from a 1 MHz PERCLK"
);

/// GPT1, free-running, widened to 64 bits.
///
/// Each read that finds the count below the last one counts a wrap, so the
/// time never decreases as long as it is read at least once per 71.6
/// minutes; the loop reads it on every pass.
pub struct Micros {
    gpt: Gpt,
    last: Cell<u32>,
    wraps: Cell<u32>,
}

impl Micros {
    /// Starts GPT1 from zero.
    pub fn start(mut gpt: Gpt) -> Self {
        gpt.disable();
        gpt.set_clock_source(ClockSource::PeripheralClock);
        gpt.set_divider(1);
        gpt.set_mode(Mode::FreeRunning);
        gpt.set_reset_on_enable(true);
        gpt.enable();
        Self {
            gpt,
            last: Cell::new(0),
            wraps: Cell::new(0),
        }
    }
}

impl Clock for Micros {
    fn now_us(&self) -> u64 {
        let count = self.gpt.count();
        if count < self.last.get() {
            self.wraps.set(self.wraps.get().wrapping_add(1));
        }
        self.last.set(count);
        (u64::from(self.wraps.get()) << 32) | u64::from(count)
    }
}

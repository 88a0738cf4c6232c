//! Instruction counts from SysTick. Under `qemu-system-arm -icount shift=0`
//! the virtual clock advances 1 ns per instruction, deterministically, and
//! mps2-an500's SysTick counts its 25 MHz system clock: one tick is exactly
//! 40 instructions. Timing `n` calls and subtracting `n` calls of an empty
//! function leaves the operation's own instructions to within 80 / n.

use cortex_m::peripheral::{SYST, syst::SystClkSource};

/// Instructions per SysTick tick under `-icount shift=0` on mps2-an500.
const INSNS_PER_TICK: u64 = 40;
/// SysTick's counter is 24 bits wide.
const RELOAD: u32 = 0x00FF_FFFF;
/// Calls per count: an error below 80 / 256 instructions rounds away, so
/// counts are exact integers.
pub const CALLS: u32 = 256;

/// A count that could not be taken: the calls outran SysTick's 24 bits.
#[derive(Debug, Clone, Copy)]
pub struct Overflow;

/// The SysTick, free-running on the processor clock.
pub struct Counter(SYST);

impl Counter {
    /// Takes over SysTick (no interrupt: nothing else may run while counting).
    pub fn new(mut syst: SYST) -> Self {
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(RELOAD);
        syst.disable_interrupt();
        syst.clear_current();
        syst.enable_counter();
        Self(syst)
    }

    /// Instructions of one call of `f`, less those of an empty call.
    pub fn per_call(&mut self, f: &mut dyn FnMut()) -> Result<u32, Overflow> {
        let empty = self.ticks(&mut || {})?;
        let full = self.ticks(f)?;
        let insns = u64::from(full.saturating_sub(empty)) * INSNS_PER_TICK;
        let calls = u64::from(CALLS);
        u32::try_from((insns + calls / 2) / calls).map_err(|_| Overflow)
    }

    /// SysTick ticks for [`CALLS`] calls of `f`.
    fn ticks(&mut self, f: &mut dyn FnMut()) -> Result<u32, Overflow> {
        // Restart from the reload value so that 2^24 ticks lie ahead.
        self.0.clear_current();
        let _ = self.0.has_wrapped();
        let start = SYST::get_current();
        repeat(f);
        let end = SYST::get_current();
        if self.0.has_wrapped() {
            return Err(Overflow);
        }
        Ok(start.wrapping_sub(end) & RELOAD)
    }
}

/// Calls `f` [`CALLS`] times through one indirect call each, so that every
/// operation pays the same loop and call overhead as the empty one.
#[inline(never)]
fn repeat(f: &mut dyn FnMut()) {
    for _ in 0..CALLS {
        f();
    }
}

/// Instructions in the method's own check: a body of exactly this many.
pub const CHECK_INSNS: u32 = 38;

/// Counts a body of exactly [`CHECK_INSNS`] instructions: the method is
/// right only if this gives that number.
pub fn check(counter: &mut Counter) -> Result<u32, Overflow> {
    counter.per_call(&mut || {
        // SAFETY: no-ops only.
        unsafe {
            core::arch::asm!(
                ".rept 38",
                "nop",
                ".endr",
                options(nomem, nostack, preserves_flags)
            )
        }
    })
}

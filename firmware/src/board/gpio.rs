//! GPIO4 outputs that drive a chosen level from their first instant.
//!
//! imxrt-hal 0.6.0's `Port::output` (`src/chip/drivers/gpio.rs`: `output`
//! selects the pad's GPIO function, then `Output::new` sets the pin's GDIR
//! bit, and nothing else) leaves the data register alone: the pin drives
//! whatever its DR bit holds, 0 after reset. The alarm pin and the mux's
//! RESET must not start at a level nobody chose, so the DR bit is written
//! first.

use teensy4_bsp::{
    hal::{
        gpio::{Output, Port},
        iomuxc::gpio::Pin,
    },
    ral,
};

/// `pin` as an output of GPIO4 (`gpio4` must be that port) driving `high`
/// from the moment it is one.
pub fn output_at<P: Pin<4>>(gpio4: &mut Port, pin: P, high: bool) -> Output {
    let mask = 1 << P::OFFSET;
    // SAFETY: an alias of GPIO4 for one write to DR_SET or DR_CLEAR, which
    // change only this pin's DR bit, atomically: the same access the HAL's
    // own `Output` makes through its alias of the port.
    let regs = unsafe { ral::gpio::GPIO4::instance() };
    if high {
        ral::write_reg!(ral::gpio, regs, DR_SET, mask);
    } else {
        ral::write_reg!(ral::gpio, regs, DR_CLEAR, mask);
    }
    gpio4.output(pin).expect("GPIO4's port for a GPIO4 pin")
}

//! LPI2C1 at 400 kHz on pins 19 (SCL) and 18 (SDA), to the TCA9548A, whose
//! RESET (active low) is pin 3: the bus the sensors' drivers take, as
//! embedded-hal 1.0 `I2c`, and its recovery.
//!
//! # Errors
//!
//! imxrt-hal 0.6.0's own `eh1::i2c::Error` for `ControllerStatus`
//! (`src/common/lpi2c.rs`) tests BUS_BUSY before NACK_DETECTED. A transfer
//! returns at the first error flag, while the controller still holds the
//! bus (it sends the STOP after a NACK by itself), so a missing sensor came
//! out as `ErrorKind::Bus`, a bus fault. The bus hands the raw status bits
//! on as [`Lpi2cError`], which reads them in the order that says what
//! happened: NACK, arbitration lost, pin-low timeout, bus busy — the same
//! values the virtual rig's bus returns, so both go through one classifier.
//!
//! # Stuck lines
//!
//! The HAL's transfer loops end only on the controller's error flags, so a
//! line held low (a sensor stuck mid-byte after a brown-out, a short) would
//! hang them. With the pin-low timeout set, SCL or SDA low for longer than
//! [`PIN_LOW_TIMEOUT_US`] raises MSR.PLTF, and the transfer returns that
//! as an error instead of waiting forever. The bus-idle timeout
//! (MCFGR2.BUSIDLE), which lets the controller start again after a STOP it
//! never saw, is already set by the HAL from the timing.
//!
//! [`Bus::recover`] frees a slave stuck mid-byte: the pads become GPIO for
//! a moment, SCL clocks until SDA is released (nine at most) and a STOP
//! follows, the mux is pulsed through its RESET, then the controller is
//! reset and configured again.

use embedded_hal::i2c::{ErrorType, I2c, Operation};
use firmware::{lpi2c::Lpi2cError, mux::RecoverableBus};
use teensy4_bsp::{
    board::{self, Lpi2cBaud, Lpi2cClockSpeed},
    hal::{
        gpio::{Output, Port},
        iomuxc::{gpio, lpi2c},
        lpi2c::{Direction, Lpi2c},
    },
    pins::common::{P3, P18, P19},
    ral,
};

use super::gpio::output_at;

/// SCL (GPIO_AD_B1_00: LPI2C1_SCL, or GPIO1_IO16).
pub type SclPin = P19;
/// SDA (GPIO_AD_B1_01: LPI2C1_SDA, or GPIO1_IO17).
pub type SdaPin = P18;
/// The TCA9548A's RESET, active low (GPIO_EMC_05: GPIO4_IO05); give it a
/// pull-up, so that the mux runs while the Teensy is in reset.
pub type MuxResetPin = P3;

/// Longest time either line may stay low before a transfer fails: far
/// above any low phase at 400 kHz (a byte holds SDA low for 22.5 µs at
/// most), so only a stuck line, or a device stretching the clock for a
/// millisecond, trips it.
pub const PIN_LOW_TIMEOUT_US: u32 = 1_000;

const SPEED: Lpi2cClockSpeed = Lpi2cClockSpeed::KHz400;
/// The timing `board::lpi2c` programs for [`SPEED`].
const TIMING: Lpi2cBaud = board::lpi2c_baud(SPEED);

/// MCFGR3.PINLOW counts 256 prescaled functional-clock cycles.
const PINLOW: u32 = {
    let cycles_per_us = board::LPI2C_FREQUENCY / 1_000_000 / TIMING.prescaler().divider() as u32;
    (PIN_LOW_TIMEOUT_US * cycles_per_us).div_ceil(256)
};
const _: () = assert!(PINLOW > 0 && PINLOW <= 0xFFF, "PINLOW is a 12-bit field");

/// Core cycles per µs, for the recovery's busy waits (`asm::delay` waits at
/// least that many cycles; the M7 often runs its loop at one per cycle).
const CYCLES_PER_US: u32 = board::ARM_FREQUENCY / 1_000_000;
/// Half an SCL period while clocking a slave free: 100 kHz, which every
/// part on the bus takes.
const HALF_PERIOD_US: u32 = 5;
/// How long a released SCL may take to rise (a slave stretching the clock)
/// before recovery gives up on it.
const SCL_RISE_LIMIT_US: u32 = PIN_LOW_TIMEOUT_US;
/// Clocks that free any slave stuck in a byte: eight bits and the ACK.
const RECOVERY_CLOCKS: u32 = 9;
/// RESET low for this long (the TCA9548A needs 6 ns), and as long again
/// before the bus is used (it needs 500 ns to release SDA).
const MUX_RESET_US: u32 = 1;

/// LPI2C1, its pads (to switch them to GPIO for a recovery), and the mux's
/// RESET line.
pub struct Bus {
    lpi2c: Lpi2c,
    /// LPI2C1's registers again, for two fields the HAL has no setter for:
    /// used only inside `Lpi2c::disabled`, which holds the driver mutably
    /// with the controller off, as MCFGR1 and MCFGR3 require.
    regs: ral::lpi2c::LPI2C1,
    scl: SclPin,
    sda: SdaPin,
    /// The pads as GPIO1 outputs (GPR26 at its reset value, 0, picks GPIO1
    /// over GPIO6), open drain (LPI2C's pad setting, kept), so DR high
    /// releases a line and DR low pulls it down; PSR reads the line itself,
    /// SION (also LPI2C's) keeping the pad's input on. They reach the pads
    /// only while the pads are muxed to GPIO, in [`Bus::recover`].
    scl_gpio: Output,
    sda_gpio: Output,
    mux_reset: Output,
}

impl Bus {
    /// The bus, with the pin-low timeout on both lines, and the mux's RESET
    /// released (driven high).
    pub fn open(
        lpi2c1: ral::lpi2c::LPI2C1,
        mut scl: SclPin,
        mut sda: SdaPin,
        gpio1: &mut Port,
        mux_reset: MuxResetPin,
        gpio4: &mut Port,
    ) -> Self {
        // What `board::lpi2c` does (the HAL's `Lpi2c::with_pins`: prepare
        // both pads, then `without_pins`), keeping the pads. The pads are
        // LPI2C's before the GPIO bits below are set, so those never reach
        // them here.
        lpi2c::prepare(&mut scl);
        lpi2c::prepare(&mut sda);
        let lpi2c = Lpi2c::without_pins(lpi2c1, &TIMING);
        let scl_gpio = Output::without_pin(gpio1, <SclPin as gpio::Pin<1>>::OFFSET);
        let sda_gpio = Output::without_pin(gpio1, <SdaPin as gpio::Pin<1>>::OFFSET);
        scl_gpio.set();
        sda_gpio.set();
        // SAFETY: see `Bus::regs`. No interrupt uses LPI2C1.
        let regs = unsafe { ral::lpi2c::LPI2C1::instance() };
        let mut bus = Self {
            lpi2c,
            regs,
            scl,
            sda,
            scl_gpio,
            sda_gpio,
            mux_reset: output_at(gpio4, mux_reset, true),
        };
        bus.configure();
        bus
    }

    /// The timing, FIFO watermarks and pin-low timeout, with the controller
    /// off: what `Lpi2c::without_pins` programs, plus the timeout.
    fn configure(&mut self) {
        let regs = &self.regs;
        self.lpi2c.disabled(|bus| {
            bus.set_timings(&TIMING);
            bus.set_watermark(Direction::Rx, 1);
            bus.set_watermark(Direction::Tx, 1);
            ral::modify_reg!(ral::lpi2c, regs, MCFGR1, TIMECFG: TIMECFG_1);
            ral::write_reg!(ral::lpi2c, regs, MCFGR3, PINLOW: PINLOW);
        });
    }

    /// Frees the bus: up to nine SCL clocks, until SDA is released, and a
    /// STOP, with the pads driven as open-drain GPIO; a pulse on the mux's
    /// RESET; then the controller reset (MCR.RST) and configured again.
    /// True if both lines read high after, before the controller has them
    /// back. Takes about 25 µs on a free bus and 130 µs with all nine
    /// clocks, plus whatever a slave stretches them (1 ms each at most).
    pub fn recover(&mut self) -> bool {
        self.lpi2c.set_controller_enable(false);
        // Released (DR high) since `open`: the pads float up when muxed.
        gpio::prepare(&mut self.scl);
        gpio::prepare(&mut self.sda);
        self.clock_out();
        self.mux_reset.clear();
        delay_us(MUX_RESET_US);
        self.mux_reset.set();
        delay_us(MUX_RESET_US);
        let free = self.scl_gpio.is_pad_high() && self.sda_gpio.is_pad_high();
        lpi2c::prepare(&mut self.scl);
        lpi2c::prepare(&mut self.sda);
        // Whatever MCR.RST leaves of the configuration (the HAL's
        // `reset_controller` keeps MCR's other bits), all of it is
        // programmed again, and the controller enabled.
        self.lpi2c.reset_controller();
        self.configure();
        self.lpi2c.set_controller_enable(true);
        free
    }

    /// Clocks SCL until SDA is released (nine at most), then sends a STOP.
    /// Stops early if SCL does not rise. Leaves both lines released.
    fn clock_out(&mut self) {
        for _ in 0..RECOVERY_CLOCKS {
            if self.sda_gpio.is_pad_high() {
                break;
            }
            self.scl_gpio.clear();
            delay_us(HALF_PERIOD_US);
            if !self.release_scl() {
                return;
            }
        }
        // STOP: SDA falls while SCL is low, then rises while SCL is high.
        self.scl_gpio.clear();
        delay_us(HALF_PERIOD_US);
        self.sda_gpio.clear();
        delay_us(HALF_PERIOD_US);
        let risen = self.release_scl();
        self.sda_gpio.set();
        if risen {
            delay_us(HALF_PERIOD_US);
        }
    }

    /// Releases SCL and waits, a bounded time, for it to rise; then the high
    /// half period. False if it stayed low.
    fn release_scl(&mut self) -> bool {
        self.scl_gpio.set();
        let risen = (0..SCL_RISE_LIMIT_US).any(|_| {
            delay_us(1);
            self.scl_gpio.is_pad_high()
        });
        if risen {
            delay_us(HALF_PERIOD_US);
        }
        risen
    }
}

/// Waits at least `us` µs.
fn delay_us(us: u32) {
    cortex_m::asm::delay(us * CYCLES_PER_US);
}

impl ErrorType for Bus {
    type Error = Lpi2cError;
}

impl I2c for Bus {
    fn transaction(
        &mut self,
        address: u8,
        operations: &mut [Operation<'_>],
    ) -> Result<(), Lpi2cError> {
        self.lpi2c
            .transaction(address, operations)
            .map_err(|status| Lpi2cError(status.bits()))
    }
}

impl RecoverableBus for Bus {
    fn recover(&mut self) -> bool {
        Bus::recover(self)
    }
}

//! The otosense firmware for the Teensy 4.0: wires the board's pins, buses,
//! USB, watchdog and alarm pin to the firmware library's device loop, and
//! runs it.
//!
//! # One loop, one interrupt
//!
//! Every part of the device loop is a non-blocking poll, so a superloop
//! that polls USB, then the device, then feeds the watchdog keeps
//! everything responsive with nothing shared to lock: the loop owns every
//! part. The exception is the TMCL line, whose LPUART holds a single word
//! each way while one pass of the loop can block in I²C transfers for about
//! 1.5 ms; its interrupt fills and drains two small rings
//! ([`board::tmcl_port`]). USB needs only to be polled within a few ms.
//!
//! RTIC would pay for itself once the loop could no longer give some part
//! its latency: USB served from its interrupt (blocking transfers grown
//! long), work at fixed rates rather than as the sensors finish, or
//! several interrupt-driven parts that share state and need priorities.
//!
//! # The watchdog and the reset cause
//!
//! Started right after the alarm pin, with [`BOOT_WATCHDOG_TIMEOUT_MS`],
//! so that a hang in the bus recovery, the sensor scan, the calibration's
//! decode or USB set-up resets the chip; tightened to
//! [`WATCHDOG_TIMEOUT_MS`] before the loop. Fed once per completed cycle,
//! not per pass: a loop that still spins but no longer completes cycles has
//! stopped the alarm's work as surely as a hung one. The device ends a
//! cycle at the latest `max_cycle_us` (12 ms) after the last, whatever the
//! sensors do, so the timeout leaves a margin of eight.
//!
//! Why the chip last reset (SRC_SRSR, read and cleared at boot) is logged
//! at boot, a warning when it follows a failure.
//!
//! # Panics and CPU faults
//!
//! The panic handler, HardFault, MemManage, BusFault, UsageFault and the
//! default handler all end in `fail`: the alarm raised register by register
//! (pin to its active level, LED on), then a chip reset, by the watchdog if
//! it runs, else at once; the device then boots with the alarm raised.
//! Wiring and level: [`board::alarm`].
#![no_std]
#![no_main]
#![deny(clippy::undocumented_unsafe_blocks)]

mod board;

use cortex_m::peripheral::{SCB, scb::Exception};
use firmware::{
    Device, DeviceConfig,
    mprls::{self, Mprls},
    mux::{self, Tca9548a},
    reset_cause,
    tmcl::SyringeGeometry,
};
use protocol::{LogLevel, status::Fault};
use teensy4_bsp::{self as bsp, ral};

use board::{
    alarm,
    clock::Micros,
    i2c::Bus,
    tmcl_port::TmclPort,
    usb::Usb,
    watchdog::{self, Watchdog},
};

/// Actuators on the rig: sensors, pumps and calibration entries alike.
const ACTUATORS: usize = 6;
/// Mux channel of each actuator's sensor (actuator i on channel i - 1, the
/// order of the mux's `channels()`).
const SENSOR_CHANNELS: [u8; ACTUATORS] = [0, 1, 2, 3, 4, 5];

/// The pumps: a 1 mL syringe (bore 4.61 mm, about 60 mm of stroke per mL)
/// on a lead screw advancing 0.5 mm per turn of a 200-step motor driven at
/// 256 microsteps: about 1.6e-4 µL per microstep.
const SYRINGE_BORE_MM: f32 = 4.61;
/// Lead screw advance per motor turn (mm).
const LEAD_MM_PER_REV: f32 = 0.5;
/// Full steps per motor turn (1.8° steppers).
const STEPS_PER_REV: u16 = 200;
/// The TMCM-6214's microstep resolution.
const MICROSTEPS: u16 = 256;

/// No completed cycle for this long resets the board.
const WATCHDOG_TIMEOUT_MS: u32 = 100;
/// Until the loop starts: boot (bus recovery, sensor scan, calibration
/// decode, USB set-up) takes milliseconds, and none of it may hang.
const BOOT_WATCHDOG_TIMEOUT_MS: u32 = 1_000;

/// The compiled-in default calibration (postcard `Calibration<f32>`, made
/// by build.rs); an upload from the host replaces it until reset.
static DEFAULT_CALIBRATION: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/calibration.postcard"));
/// The settings compiled in (`otosense flash` settings flags, checked by
/// build.rs); the host's `SetSettings` replaces them until reset.
const BOOT_SETTINGS: estimator_core::Settings<f32> =
    include!(concat!(env!("OUT_DIR"), "/settings.rs"));
const _: () = assert!(
    include!(concat!(env!("OUT_DIR"), "/calibration_actuators.rs")) == ACTUATORS,
    "the compiled-in calibration is for another number of actuators: set OTOSENSE_CALIBRATION"
);

#[bsp::rt::entry]
fn main() -> ! {
    let bsp::board::Resources {
        pins,
        mut gpio1,
        mut gpio2,
        mut gpio4,
        gpt1,
        lpi2c1,
        lpuart6,
        usb,
        mut ccm,
        ..
    } = bsp::board::t40(bsp::board::instances());
    // SAFETY: `t40` took every peripheral instance and dropped RTWDOG's and
    // SRC's unused (Resources has neither); these are the program's only
    // handles.
    let (rtwdog, mut src) = unsafe { (ral::rtwdog::RTWDOG::instance(), ral::src::SRC::instance()) };

    // MemManage, BusFault and UsageFault run their own handlers rather than
    // escalate to HardFault, which then still takes a fault inside them.
    let mut core = cortex_m::Peripherals::take().expect("the core peripherals, taken once here");
    for fault in [
        Exception::MemoryManagement,
        Exception::BusFault,
        Exception::UsageFault,
    ] {
        core.SCB.enable(fault);
    }

    // Raised before anything else can go wrong.
    let output = alarm::output(&mut gpio4, pins.p2, &mut gpio2, pins.p13);
    // Then the watchdog, before the bus, the calibration and USB, any of
    // which could hang.
    let started = Watchdog::start::<BOOT_WATCHDOG_TIMEOUT_MS>(rtwdog, &mut ccm, &mut src);
    let reset = board::reset::take(&mut src);
    let reset_cause = reset_cause::decode_srsr(reset.bits);
    let clock = Micros::start(gpt1);

    let mut bus = Bus::open(lpi2c1, pins.p19, pins.p18, &mut gpio1, pins.p3, &mut gpio4);
    // A reset in the middle of a transfer leaves a sensor holding SDA, and
    // the mux on whatever channel it had.
    let bus_free = bus.recover();
    let mux = Tca9548a::new(bus, mux::DEFAULT_ADDRESS);
    let found = mux::find_sensors(&mux, &SENSOR_CHANNELS, mprls::DEFAULT_ADDRESS);
    let sensors = mux
        .channels::<ACTUATORS>()
        .map(|channel| Mprls::new(channel, mprls::DEFAULT_ADDRESS));

    let pumps = TmclPort::open(lpuart6, pins.p1, pins.p0);

    let usb_bus = board::usb::bus(usb);
    let mut usb = Usb::new(&usb_bus);

    let syringe = SyringeGeometry::from_mechanics(
        SYRINGE_BORE_MM,
        LEAD_MM_PER_REV,
        STEPS_PER_REV,
        MICROSTEPS,
    );
    // Fed even if left at the boot timeout: it still resets a hung loop,
    // later. Not running at the loop's timeout is a fault of its own.
    let (mut watchdog, tightened) = match started {
        Ok(mut watchdog) => {
            let tightened = watchdog.set_timeout::<WATCHDOG_TIMEOUT_MS>();
            (Some(watchdog), tightened)
        }
        Err(e) => (None, Err(e)),
    };
    let watchdog_running = tightened.is_ok();
    let config = DeviceConfig {
        settings: BOOT_SETTINGS,
        reset_cause,
        // Without its watchdog a hung loop would leave the alarm as it was.
        latched_faults: if watchdog_running {
            Fault::empty()
        } else {
            Fault::NO_WATCHDOG
        },
        ..DeviceConfig::new([syringe; ACTUATORS])
    };
    let mut device = Device::new(sensors, pumps, output, config, DEFAULT_CALIBRATION);
    if watchdog_running {
        device.log(
            LogLevel::Info,
            format_args!("watchdog running: {WATCHDOG_TIMEOUT_MS} ms"),
        );
    } else if let Err(e) = tightened {
        let text = if watchdog.is_some() {
            "watchdog left at its boot timeout"
        } else {
            "watchdog not started: a hung loop is never reset"
        };
        device.log(LogLevel::Error, format_args!("{text}: {e:?}"));
    }

    let level = if reset_cause.after_failure() {
        LogLevel::Warn
    } else {
        LogLevel::Info
    };
    device.log(
        level,
        format_args!(
            "reset cause: {reset_cause:?} (SRC_SRSR {:#05x}, left set {:#05x})",
            reset.bits, reset.stuck
        ),
    );
    if !bus_free {
        device.log(
            LogLevel::Error,
            format_args!("I2C bus still held low after recovery (SCL pin 19, SDA pin 18)"),
        );
    }
    match found {
        Ok(mask) => device.log(
            LogLevel::Info,
            format_args!(
                "{} of {ACTUATORS} sensors answer: mux channel mask {mask:#010b} (bit n = channel n)",
                mask.count_ones()
            ),
        ),
        Err(e) => device.log(LogLevel::Error, format_args!("sensor scan failed: {e}")),
    }

    loop {
        let host = usb.poll();
        if device.poll(&clock, host).is_some()
            && let Some(watchdog) = &mut watchdog
        {
            watchdog.feed();
        }
    }
}

/// Where every failure the program cannot handle ends: raises the alarm
/// register by register, whoever owns the pins, and resets the chip, through
/// the watchdog when it runs, else at once (SCB AIRCR.SYSRESETREQ).
fn fail() -> ! {
    cortex_m::interrupt::disable();
    alarm::raise_from_panic();
    if watchdog::is_running() {
        loop {
            core::hint::spin_loop();
        }
    }
    SCB::sys_reset()
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    fail()
}

// imxrt-rt's linker script (imxrt-link.x) PROVIDEs HardFault as
// cortex-m-rt's `HardFault_` and the other exceptions as `DefaultHandler_`,
// loops that leave the alarm as it was: the handlers below take their
// symbols instead.

/// Every fault the configurable handlers do not take, and any fault inside
/// them. Called from the vector table, with no trampoline: the stacked frame
/// is of no use here.
#[bsp::rt::exception(trampoline = false)]
unsafe fn HardFault() -> ! {
    fail()
}

/// An access the MPU refused (enabled in SHCSR at boot).
#[bsp::rt::exception]
fn MemoryManagement() -> ! {
    fail()
}

/// A bus error on a load, store or fetch (enabled in SHCSR at boot).
#[bsp::rt::exception]
fn BusFault() -> ! {
    fail()
}

/// An undefined instruction, an invalid state, a division by zero if
/// trapped (enabled in SHCSR at boot).
#[bsp::rt::exception]
fn UsageFault() -> ! {
    fail()
}

/// Any exception or interrupt without a handler of its own (NMI among
/// them): none is expected, so one means the program is not what it seems.
#[bsp::rt::exception]
unsafe fn DefaultHandler(_irqn: i16) -> ! {
    fail()
}

//! The simulated bus behaves like the rig's chips, and the firmware's
//! checked mux makes sense of it: a missing sensor through the real
//! controller's NACK, a mux on the wrong channel, a bus held low.

use std::{
    cell::{Cell, RefCell},
    rc::Rc,
    task::Poll,
};

use embedded_hal::i2c::I2c;
use estimator_core::{
    Actuator, Calibration, Curve, ErrorLevel, Estimator, calibration::CALIBRATION_VERSION,
};
use firmware::{
    Clock,
    lpi2c::Lpi2cError,
    mprls::{self, Conversion, DEFAULT_ADDRESS, Mprls, Timing},
    mux::{self, Channel, Diagnose, Diagnosis, RecoverableBus, Tca9548a, find_sensors},
};
use virtual_rig::{
    MemoryPort, Plant, Rig, Script, SimTime,
    sensors::{BusFaults, CONVERSION_US, MUX_ADDRESS, SensorFaults, SimBus},
};

const SENSORS: usize = 6;

/// Channel `i`'s sensor reads this at rest: every channel its own pressure.
fn ambient_kpa(channel: usize) -> f64 {
    80.0 + 5.0 * channel as f64
}

fn actuator(i: usize) -> Actuator<f64> {
    Actuator {
        phi_deg: [90.0, 210.0, 330.0, 270.0, 30.0, 150.0][i],
        z_mm: if i < 3 { 3.5 } else { -3.5 },
        ambient_kpa: ambient_kpa(i),
        max_volume_ul: 760.0,
        volume_range_ul: [285.0, 665.0],
        noise_floor_mn: 20.0,
        p_int_gauge_kpa: Curve::constant(0.0, 0.0),
        transmission_mn_per_kpa: Curve::constant(285.0, 50.0),
        stiffness_n_per_mm: Curve::constant(285.0, 0.4),
        // The script's noise, as calibration would find it.
        error_model: std::iter::once(ErrorLevel {
            volume_ul: 475.0,
            pressure_noise_kpa: 0.1,
            p_int_residual_kpa: 0.0,
            hysteresis_kpa: 0.0,
            force_residual_mn: 0.0,
            transmission_sd_mn_per_kpa: 0.5,
            stiffness_sd_n_per_mm: 0.004,
            shared_offset_kpa: 0.0,
        })
        .collect(),
        hysteresis: Default::default(),
    }
}

/// The parts of a bus under test, and the handles that change them.
struct Parts {
    time: SimTime,
    sensors: Rc<RefCell<Vec<SensorFaults>>>,
    bus: Rc<Cell<BusFaults>>,
}

fn calibration() -> Calibration<f64> {
    Calibration {
        version: CALIBRATION_VERSION,
        id: 1,
        sensor_range_kpa: [0.0, 172.369],
        actuators: (0..SENSORS).map(actuator).collect(),
    }
}

/// Six sensors at rest (the script never leaves it) with `noise_kpa`.
fn sim(noise_kpa: f64) -> (SimBus, Parts) {
    let calibration = calibration();
    let script = Script {
        rest_s: 1e9,
        noise_kpa,
        ..Script::default()
    };
    let plant = Plant::new(Estimator::new(calibration).unwrap(), script);
    let parts = Parts {
        time: SimTime::default(),
        sensors: Rc::new(RefCell::new(vec![SensorFaults::default(); SENSORS])),
        bus: Rc::new(Cell::new(BusFaults::default())),
    };
    let bus = SimBus::new(
        parts.time.clone(),
        Rc::new(RefCell::new(plant)),
        parts.sensors.clone(),
        parts.bus.clone(),
    );
    (bus, parts)
}

type Sensor<'a> = Mprls<Channel<'a, SimBus>>;

fn sensors(mux: &Tca9548a<SimBus>) -> [Sensor<'_>; SENSORS] {
    mux.channels().map(|c| Mprls::new(c, DEFAULT_ADDRESS))
}

fn bus_error(e: mprls::Error<mux::Error<Lpi2cError>>) -> mux::Error<Lpi2cError> {
    match e {
        mprls::Error::I2c(e) => e,
        other => panic!("not a bus error: {other:?}"),
    }
}

/// What one sensor gave in one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Outcome {
    Kpa(f32),
    Failed(Diagnosis),
    /// Started its first conversion, nothing to read yet.
    Started,
}

/// The device loop's order, one cycle: each sensor's finished conversion
/// read, then the next started; then the conversion time passes.
fn cycle(
    sensors: &mut [Sensor],
    conversions: &mut [Option<Conversion>],
    time: &SimTime,
) -> Vec<Outcome> {
    let outcomes = sensors
        .iter_mut()
        .zip(conversions.iter_mut())
        .map(|(sensor, conversion)| {
            let read = conversion.take().map(|c| match c.poll(sensor, time, None) {
                Poll::Ready(Ok(sample)) => Outcome::Kpa(sample.pressure_kpa),
                Poll::Ready(Err(e)) => Outcome::Failed(bus_error(e).diagnosis()),
                Poll::Pending => panic!("polled before the conversion time"),
            });
            let started = match Conversion::start(sensor, time, Timing::DEFAULT) {
                Ok(c) => {
                    *conversion = Some(c);
                    Outcome::Started
                }
                Err(e) => Outcome::Failed(bus_error(e).diagnosis()),
            };
            read.unwrap_or(started)
        })
        .collect();
    time.advance_us(CONVERSION_US);
    outcomes
}

fn all_at_their_own_pressure(outcomes: &[Outcome]) -> bool {
    outcomes.iter().enumerate().all(
        |(i, o)| matches!(o, Outcome::Kpa(kpa) if (f64::from(*kpa) - ambient_kpa(i)).abs() < 0.05),
    )
}

#[test]
fn a_missing_sensor_is_missing_through_the_controllers_nack() {
    let (bus, parts) = sim(0.0);
    parts.sensors.borrow_mut()[2].absent = true;
    let mux = Tca9548a::new(bus, MUX_ADDRESS);
    let e = bus_error(sensors(&mux)[2].start_conversion().unwrap_err());
    let mux::Error::Device(raw) = e else {
        panic!("{e:?}");
    };
    // The controller's word: NACK with BUS_BUSY, which imxrt-hal 0.6.0's
    // kind() calls a bus error.
    assert_eq!(raw.0 & Lpi2cError::NACK_DETECTED, Lpi2cError::NACK_DETECTED);
    assert_eq!(raw.0 & Lpi2cError::BUS_BUSY, Lpi2cError::BUS_BUSY);
    assert_eq!(e.diagnosis(), Diagnosis::Missing);
    assert_eq!(
        find_sensors(&mux, &[0, 1, 2, 3, 4, 5, 6, 7], DEFAULT_ADDRESS),
        Ok(0b0011_1011)
    );
}

#[test]
fn the_wrong_mux_really_goes_to_the_next_channel() {
    // Without a read-back: select channel 1, read the sensor, get channel
    // 2's healthy pressure.
    let (mut bus, parts) = sim(0.0);
    parts.bus.set(BusFaults {
        mux_wrong: true,
        ..BusFaults::default()
    });
    bus.write(MUX_ADDRESS, &[0b10]).unwrap();
    let mut register = [0];
    bus.read(MUX_ADDRESS, &mut register).unwrap();
    assert_eq!(register, [0b100]);
    let mut sensor = Mprls::new(&mut bus, DEFAULT_ADDRESS);
    sensor.start_conversion().unwrap();
    parts.time.advance_us(CONVERSION_US);
    let sample = sensor.read().unwrap();
    assert!((f64::from(sample.pressure_kpa) - ambient_kpa(2)).abs() < 0.05);
    // Channel 7 wraps round to 0.
    bus.write(MUX_ADDRESS, &[0x80]).unwrap();
    bus.read(MUX_ADDRESS, &mut register).unwrap();
    assert_eq!(register, [0x01]);
}

#[test]
fn a_wrong_mux_is_a_mismatch_never_another_channels_pressure() {
    let (bus, parts) = sim(0.0);
    let mux = Tca9548a::new(bus, MUX_ADDRESS);
    let mut sensors = sensors(&mux);
    let mut conversions = [None; SENSORS];
    cycle(&mut sensors, &mut conversions, &parts.time);
    assert!(all_at_their_own_pressure(&cycle(
        &mut sensors,
        &mut conversions,
        &parts.time
    )));
    parts.bus.set(BusFaults {
        mux_wrong: true,
        ..BusFaults::default()
    });
    for _ in 0..5 {
        let outcomes = cycle(&mut sensors, &mut conversions, &parts.time);
        assert_eq!(outcomes, [Outcome::Failed(Diagnosis::MuxMismatch); SENSORS]);
    }
    let e = bus_error(sensors[3].read().unwrap_err());
    assert_eq!(
        e,
        mux::Error::Mismatch {
            wanted: 0b1000,
            read: 0b1_0000
        }
    );
    parts.bus.set(BusFaults::default());
    // The failed starts left no conversions: one cycle starts them again.
    assert_eq!(
        cycle(&mut sensors, &mut conversions, &parts.time),
        [Outcome::Started; SENSORS]
    );
    assert!(all_at_their_own_pressure(&cycle(
        &mut sensors,
        &mut conversions,
        &parts.time
    )));
}

#[test]
fn a_stuck_bus_is_bus_stuck_on_every_sensor_within_one_cycle_and_recovers_by_itself() {
    let (bus, parts) = sim(0.0);
    let mux = Tca9548a::new(bus, MUX_ADDRESS);
    let mut sensors = sensors(&mux);
    let mut conversions = [None; SENSORS];
    cycle(&mut sensors, &mut conversions, &parts.time);
    assert!(all_at_their_own_pressure(&cycle(
        &mut sensors,
        &mut conversions,
        &parts.time
    )));

    parts.bus.set(BusFaults {
        stuck: true,
        ..BusFaults::default()
    });
    let stuck_from_us = parts.time.now_us();
    const STUCK_CYCLES: u64 = 40;
    for _ in 0..STUCK_CYCLES {
        let outcomes = cycle(&mut sensors, &mut conversions, &parts.time);
        assert_eq!(outcomes, [Outcome::Failed(Diagnosis::BusStuck); SENSORS]);
    }
    // Refused transactions cost no bus time: only the one that found the
    // bus stuck (1 ms, the pin-low timeout) and the recoveries (25 µs each)
    // did; a second transaction on the stuck bus would cost another 1 ms.
    let stuck_us = parts.time.now_us() - stuck_from_us;
    assert!(
        stuck_us < STUCK_CYCLES * CONVERSION_US + 2_000,
        "{stuck_us} µs"
    );

    parts.bus.set(BusFaults::default());
    let back = (1..=10)
        .find(|_| all_at_their_own_pressure(&cycle(&mut sensors, &mut conversions, &parts.time)))
        .expect("the bus came back by itself");
    // At most 32 transactions (6 a cycle: the starts) until a recovery is
    // tried, one cycle to start the conversions again, one to read them.
    assert!(back <= 8, "back after {back} cycles");
    let bus = mux.release();
    // 240 transactions while stuck, at most one recovery every 32 after
    // the first five.
    assert!(
        bus.recoveries <= 5 + 240 / 32 + 1,
        "{} recoveries",
        bus.recoveries
    );
}

#[test]
fn recovery_fails_while_the_line_is_held_and_resets_the_mux() {
    let (mut bus, parts) = sim(0.0);
    bus.write(MUX_ADDRESS, &[0b100]).unwrap();
    parts.bus.set(BusFaults {
        stuck: true,
        ..BusFaults::default()
    });
    let mut register = [0];
    let e = bus.read(MUX_ADDRESS, &mut register).unwrap_err();
    assert_eq!(
        e,
        Lpi2cError(Lpi2cError::PIN_LOW_TIMEOUT | Lpi2cError::BUS_BUSY)
    );
    assert!(!bus.recover());
    parts.bus.set(BusFaults::default());
    assert!(bus.recover());
    bus.read(MUX_ADDRESS, &mut register).unwrap();
    assert_eq!(register, [0], "the RESET pulse clears the selection");
}

#[test]
fn a_frozen_sensor_answers_ok_always_with_the_same_count() {
    let (bus, parts) = sim(0.5);
    let mux = Tca9548a::new(bus, MUX_ADDRESS);
    let [mut healthy, mut frozen, ..] = sensors(&mux);
    let counts = |sensor: &mut Sensor| {
        sensor.start_conversion().unwrap();
        parts.time.advance_us(CONVERSION_US);
        sensor.read().unwrap().counts
    };
    let first = counts(&mut frozen);
    parts.sensors.borrow_mut()[1].stuck = true;
    let frozen_counts: Vec<u32> = (0..10).map(|_| counts(&mut frozen)).collect();
    assert_eq!(frozen_counts, [first; 10]);
    let healthy_counts: Vec<u32> = (0..10).map(|_| counts(&mut healthy)).collect();
    assert!(
        healthy_counts.windows(2).any(|w| w[0] != w[1]),
        "{healthy_counts:?}"
    );
}

#[test]
fn sensors_selected_together_answer_together_without_an_error() {
    let (mut bus, parts) = sim(0.0);
    let mut alone = [[0u8; 4]; 2];
    for (channel, answer) in alone.iter_mut().enumerate() {
        bus.write(MUX_ADDRESS, &[1 << channel]).unwrap();
        bus.write(DEFAULT_ADDRESS, &mprls::START_CONVERSION)
            .unwrap();
        parts.time.advance_us(CONVERSION_US);
        bus.read(DEFAULT_ADDRESS, answer).unwrap();
    }
    assert_ne!(alone[0], alone[1]);
    bus.write(MUX_ADDRESS, &[0b11]).unwrap();
    let mut both = [0u8; 4];
    bus.read(DEFAULT_ADDRESS, &mut both).unwrap();
    let anded: Vec<u8> = alone[0].iter().zip(alone[1]).map(|(a, b)| a & b).collect();
    assert_eq!(both.to_vec(), anded);
}

#[test]
fn six_checked_sensors_fit_in_one_conversion() {
    let (bus, parts) = sim(0.0);
    let mux = Tca9548a::new(bus, MUX_ADDRESS);
    let mut sensors = sensors(&mux);
    for s in &mut sensors {
        s.start_conversion().unwrap();
    }
    parts.time.advance_us(CONVERSION_US);
    let from_us = parts.time.now_us();
    for s in &mut sensors {
        s.read().unwrap();
        s.start_conversion().unwrap();
    }
    let cycle_us = parts.time.now_us() - from_us;
    // Per sensor: select 50 + read-back 50 + read 118 + select 50 +
    // read-back 50 + start 95 µs (20, 20, 47, 20, 20, 38 clocks).
    assert_eq!(cycle_us, 6 * 413);
    assert!(cycle_us < CONVERSION_US);
    assert_eq!(mux.release().transactions, 6 * 3 + 6 * 6);
}

/// The device on the rig: each bus fault raises the alarm within a cycle,
/// no sensor reports a pressure meanwhile, and it clears by itself.
fn device_round_trip(inject: impl Fn(&mut BusFaults, bool)) {
    let cal = calibration();
    let script = Script {
        translation_mm: 0.0,
        rotation_deg: 0.0,
        ..Script::default()
    };
    let mut rig: Rig<SENSORS> = Rig::new(cal.clone(), &cal, script, |_| {}).unwrap();
    let (_host, mut port) = MemoryPort::pair(1 << 20);
    let settled = rig.run(4_000_000, 100, &mut port);
    let last = settled.last().unwrap();
    assert!(last.faults.is_empty() && !last.alarm, "{:?}", last.faults);
    rig.injector().bus(|f| inject(f, true));
    let during = rig.run(200_000, 100, &mut port);
    for c in &during {
        assert!(!c.faults.is_empty() && c.alarm, "{:?}", c.faults);
        assert!(
            c.reading.pressures_kpa[..SENSORS]
                .iter()
                .all(|p| p.is_nan()),
            "{:?}",
            c.reading.pressures_kpa
        );
    }
    rig.injector().bus(|f| inject(f, false));
    let after = rig.run(500_000, 100, &mut port);
    let cleared = after
        .iter()
        .position(|c| c.faults.is_empty())
        .expect("the fault clears by itself");
    assert!(cleared <= 12, "cleared after {cleared} cycles");
    assert!(!after.last().unwrap().alarm);
}

#[test]
fn the_device_on_a_wrong_mux_raises_the_alarm_and_reads_nothing() {
    device_round_trip(|f, on| f.mux_wrong = on);
}

#[test]
fn the_device_on_a_stuck_bus_raises_the_alarm_and_recovers_by_itself() {
    device_round_trip(|f, on| f.stuck = on);
}

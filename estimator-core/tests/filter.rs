//! The rows' history (`estimator_core::filter`) through the real step, the
//! filter and the alarm latch, as the device runs them: a step of the tip
//! is alarmed within two cycles, faults and moving volumes are never
//! smoothed, off is the per-row estimate, and on a still robot the
//! filtered tip is nearer the truth than the row's.

mod common;

use common::{paper_calibration, reading_for};
use estimator_core::{
    AlarmLatch, Estimate, Estimator, Filter, History, Reading, Settings, Status, tip_vector_mm,
};
use nalgebra::Vector4;

const VOLUME_UL: f64 = 500.0;
/// Enough that every actuator holds the robot up to a tip of 1.5 mm.
const PRELOAD_MN: f64 = 1500.0;
/// The calibration's white pressure noise (kPa), which the rows get.
const NOISE_KPA: f64 = 0.1;
/// The device's cycle (µs), about 180 Hz.
const CYCLE_US: u32 = 5_500;

fn estimator() -> Estimator<f64> {
    Estimator::new(paper_calibration()).unwrap()
}

/// A small deterministic normal generator (xorshift and Box–Muller).
struct Noise(u64);

impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    fn normal(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

/// The reading of the robot translated so that its tip is `tip_mm` along
/// x, every actuator a spring about its preload, with white pressure noise.
fn reading(est: &Estimator<f64>, tip_mm: f64, noise: &mut Noise) -> Reading<f64> {
    noisy_reading(est, tip_mm, NOISE_KPA, noise)
}

/// As [`reading`], with white pressure noise of `noise_kpa`.
fn noisy_reading(
    est: &Estimator<f64>,
    tip_mm: f64,
    noise_kpa: f64,
    noise: &mut Noise,
) -> Reading<f64> {
    let u = Vector4::new(tip_mm, 0.0, 0.0, 0.0);
    let q = est.geometry().actuator_displacements(&u);
    let forces: Vec<f64> = est
        .calibration()
        .actuators
        .iter()
        .zip(&q)
        .map(|(a, q)| PRELOAD_MN + a.stiffness_n_per_mm.eval(VOLUME_UL) * 1e3 * q)
        .collect();
    let mut r = reading_for(est, VOLUME_UL, &forces);
    for p in r.pressures_kpa.iter_mut().take(6) {
        *p += noise_kpa * noise.normal();
    }
    r
}

/// The device's loop: the step with its history, the filter, the latch.
struct Device {
    est: Estimator<f64>,
    settings: Settings<f64>,
    history: History<f64>,
    filter: Filter<f64>,
    latch: AlarmLatch,
}

impl Device {
    fn new(filter: bool) -> Self {
        Self::of(estimator(), filter)
    }

    fn of(est: Estimator<f64>, filter: bool) -> Self {
        Self {
            est,
            settings: Settings {
                filter,
                ..Settings::default()
            },
            history: History::default(),
            filter: Filter::default(),
            latch: AlarmLatch::lowered(),
        }
    }

    /// One cycle: the per-row estimate, the filtered one, the latched alarm.
    fn cycle(&mut self, r: &Reading<f64>) -> (Estimate<f64>, Estimate<f64>, bool) {
        let row = self.history.step(&self.est, &self.settings, r, 0);
        let mut e = row;
        self.filter.apply(&self.settings, CYCLE_US, &mut e);
        let alarm = self.latch.update(e.alarm, e.tip_mm, &self.settings);
        (row, e, alarm)
    }
}

/// Cycles from a tip at `from_mm` (long enough for the filter to settle)
/// to one at `to_mm`, until the alarm: how many cycles after the step.
fn cycles_to_alarm(from_mm: f64, to_mm: f64, seed: u64) -> usize {
    cycles_to_alarm_on(Device::new(true), NOISE_KPA, from_mm, to_mm, seed)
}

/// As [`cycles_to_alarm`] on `device`, with white pressure noise of
/// `noise_kpa`.
fn cycles_to_alarm_on(
    mut device: Device,
    noise_kpa: f64,
    from_mm: f64,
    to_mm: f64,
    seed: u64,
) -> usize {
    let mut noise = Noise(seed);
    for i in 0..1200 {
        let r = noisy_reading(&device.est, from_mm, noise_kpa, &mut noise);
        let (row, e, alarm) = device.cycle(&r);
        // Past the volumes' settling, filtered and the alarm down.
        if i >= 1000 {
            assert!(!alarm, "a tip at {from_mm} mm raised the alarm: {e:?}");
            assert!(row.noise.is_some() && row.status.is_empty(), "{row:?}");
        }
    }
    (0..100)
        .find(|_| {
            let r = noisy_reading(&device.est, to_mm, noise_kpa, &mut noise);
            device.cycle(&r).2
        })
        .unwrap_or(usize::MAX)
}

#[test]
fn a_step_of_the_tip_out_of_the_radius_is_alarmed_within_two_cycles() {
    let radius = Settings::<f64>::default().admissible_radius_mm;
    let mut latest = 0;
    for seed in 1..=20 {
        // Well inside to well outside, and a smaller step that ends just
        // outside (the radius 1.45 mm).
        for (from, to) in [(0.3, 2.0), (1.0, radius + 0.05)] {
            let late = cycles_to_alarm(from, to, seed);
            assert!(
                late < 2,
                "{from} → {to} mm, seed {seed}: alarm {late} cycles late"
            );
            latest = latest.max(late);
        }
    }
    println!("alarmed at most {latest} cycles after the step's own");
}

#[test]
fn a_step_too_small_for_the_gate_is_alarmed_in_its_cycle() {
    // All the calibration's error white noise, and much of it: the filter
    // smooths hard and its gate is wide. Rows with little noise, so that
    // nothing but the step moves the filter: a step from well inside to
    // just outside is within the gate, and smoothed it would be alarmed
    // cycles late. Such a row's own tip is outside: it passes through.
    const WHITE_KPA: f64 = 2.0;
    let mut calibration = common::paper_calibration();
    for a in &mut calibration.actuators {
        a.error_model = common::error_model(WHITE_KPA);
        for l in &mut a.error_model {
            l.p_int_residual_kpa = 0.0;
            l.force_residual_mn = 0.0;
            l.transmission_sd_mn_per_kpa = 0.0;
            l.stiffness_sd_n_per_mm = 0.0;
        }
    }
    let radius = Settings::<f64>::default().admissible_radius_mm;
    // From 0.95 mm the step was 5 cycles late before such rows passed.
    for from in [0.3, 0.6, 0.85, 0.95, 1.05] {
        let device = Device::of(Estimator::new(calibration.clone()).unwrap(), true);
        let late = cycles_to_alarm_on(device, 0.001, from, radius + 0.02, 1);
        assert_eq!(
            late, 0,
            "{from} mm → just outside: alarm {late} cycles late"
        );
    }
}

#[test]
fn faults_and_moving_volumes_pass_through_unsmoothed() {
    let mut device = Device::new(true);
    let mut noise = Noise(7);
    let mut filtered = 0;
    for i in 0..600 {
        let mut r = reading(&device.est, 0.5, &mut noise);
        if i % 100 == 50 {
            r.pressures_kpa[2] = f64::NAN;
        }
        let (row, e, _) = device.cycle(&r);
        let after_fault = i % 100 == 51;
        if i % 100 == 50 {
            assert!(e.status.contains(Status::SENSOR_FAULT) && e.alarm);
            assert!(e.tip_mm.is_nan() && e.forces_mn[2].is_nan());
        }
        if !row.status.is_empty() || after_fault {
            // The fault's row as the step made it, and the row after it
            // the filter's new start.
            assert_eq!(format!("{e:?}"), format!("{row:?}"), "row {i}");
        } else if format!("{e:?}") != format!("{row:?}") {
            filtered += 1;
        }
    }
    assert!(filtered > 400, "only {filtered} rows filtered");
    // A volume that moves: the step's `moving` bits pass the row through.
    let mut r = reading(&device.est, 0.5, &mut noise);
    r.volumes_ul[0] += 20.0;
    let (row, e, _) = device.cycle(&r);
    assert_ne!(row.moving, 0);
    assert_eq!(format!("{e:?}"), format!("{row:?}"));
}

#[test]
fn off_is_the_per_row_estimate() {
    let mut device = Device::new(false);
    let mut noise = Noise(3);
    for i in 0..300 {
        let r = reading(&device.est, 0.2 + 0.004 * i as f64, &mut noise);
        let (row, e, _) = device.cycle(&r);
        assert_eq!(format!("{e:?}"), format!("{row:?}"), "row {i}");
    }
}

#[test]
fn on_a_still_robot_the_filtered_tip_is_nearer_the_truth() {
    let mut device = Device::new(true);
    let mut noise = Noise(11);
    let truth = 0.8;
    let (mut row_sq, mut filtered_sq) = (0.0, 0.0);
    for i in 0..2000 {
        let r = reading(&device.est, truth, &mut noise);
        let (row, e, _) = device.cycle(&r);
        if i >= 200 {
            let x = |e: &Estimate<f64>| {
                let d = &e.deflection;
                let u = Vector4::new(d.dx_mm, d.dy_mm, d.thx_rad, d.thy_rad);
                tip_vector_mm(&u, 12.5)[0]
            };
            row_sq += (x(&row) - truth).powi(2);
            filtered_sq += (x(&e) - truth).powi(2);
        }
    }
    let ratio = (filtered_sq / row_sq).sqrt();
    println!("filtered tip error / per-row: {ratio:.3}");
    assert!(ratio < 0.8, "{ratio}");
}

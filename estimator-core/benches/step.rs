//! The estimate step on the host, on the sample calibration and a typical
//! reading (`trans_1.csv` at t = 10 s: every actuator in contact, the full
//! path through contact, forces, wrench, K, solve, tip and alarm), in f32
//! as the device runs it and in f64. Target: under 1 µs.

use criterion::{Criterion, criterion_group, criterion_main};
use estimator_core::{
    Actuator, Calibration, Curve, Estimator, Reading, Real, Settings,
    calibration::CALIBRATION_VERSION,
};
use std::hint::black_box;

/// `trans_1.csv` line 1002: volumes (µL), then pressures (kPa).
const VOLUMES_UL: [f64; 6] = [578.891, 626.955, 594.735, 595.112, 597.391, 579.283];
const PRESSURES_KPA: [f64; 6] = [130.3626, 141.7930, 152.8982, 152.0455, 142.6034, 140.9823];

/// Reads `data/sample/calibration.toml`: the subset of TOML that the
/// calibration file uses (`key = number`, `key = [numbers]`, `[[actuator]]`
/// and `[actuator.CURVE]` headers). This crate has no TOML parser among its
/// dependencies; anything else in the file stops the bench.
fn sample_calibration() -> Calibration<f64> {
    let text = include_str!("../../data/sample/calibration.toml");
    let mut calibration = Calibration {
        version: CALIBRATION_VERSION,
        id: 0,
        sensor_range_kpa: [0.0; 2],
        actuators: heapless::Vec::new(),
    };
    let mut curve = None;
    for (number, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        let at = || format!("calibration.toml:{}: {line}", number + 1);
        if line.is_empty() {
            continue;
        }
        if line == "[[actuator]]" {
            let blank = Curve::constant(0.0, 0.0);
            let actuator = Actuator {
                phi_deg: f64::NAN,
                z_mm: f64::NAN,
                ambient_kpa: f64::NAN,
                max_volume_ul: f64::NAN,
                volume_range_ul: [f64::NAN; 2],
                noise_floor_mn: f64::NAN,
                p_int_gauge_kpa: blank.clone(),
                transmission_mn_per_kpa: blank.clone(),
                stiffness_n_per_mm: blank,
            };
            assert!(calibration.actuators.push(actuator).is_ok(), "{}", at());
            curve = None;
            continue;
        }
        if let Some(name) = line
            .strip_prefix("[actuator.")
            .and_then(|l| l.strip_suffix(']'))
        {
            curve = Some(name.to_string());
            continue;
        }
        let (key, value) = line.split_once('=').unwrap_or_else(|| panic!("{}", at()));
        let (key, value) = (key.trim(), value.trim());
        if key == "format" {
            continue;
        }
        let numbers: Vec<f64> = value
            .trim_start_matches('[')
            .trim_end_matches(']')
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| s.parse().unwrap_or_else(|_| panic!("{}", at())))
            .collect();
        let scalar = || match numbers.as_slice() {
            [x] => *x,
            _ => panic!("{}", at()),
        };
        let pair =
            || <[f64; 2]>::try_from(numbers.as_slice()).unwrap_or_else(|_| panic!("{}", at()));
        let list = || heapless::Vec::from_slice(&numbers).unwrap_or_else(|_| panic!("{}", at()));
        match (calibration.actuators.last_mut(), curve.as_deref(), key) {
            (None, _, "id") => calibration.id = scalar() as u32,
            (None, _, "sensor_range_kpa") => calibration.sensor_range_kpa = pair(),
            (Some(a), None, _) => match key {
                "phi_deg" => a.phi_deg = scalar(),
                "z_mm" => a.z_mm = scalar(),
                "ambient_kpa" => a.ambient_kpa = scalar(),
                "max_volume_ul" => a.max_volume_ul = scalar(),
                "volume_range_ul" => a.volume_range_ul = pair(),
                "noise_floor_mn" => a.noise_floor_mn = scalar(),
                _ => panic!("{}", at()),
            },
            (Some(a), Some(name), _) => {
                let c = match name {
                    "p_int_gauge_kpa" => &mut a.p_int_gauge_kpa,
                    "transmission_mn_per_kpa" => &mut a.transmission_mn_per_kpa,
                    "stiffness_n_per_mm" => &mut a.stiffness_n_per_mm,
                    _ => panic!("{}", at()),
                };
                match key {
                    "knots" => c.knots = list(),
                    "values" => c.values = list(),
                    "slopes" => c.slopes = list(),
                    _ => panic!("{}", at()),
                }
            }
            _ => panic!("{}", at()),
        }
    }
    calibration
}

fn reading<T: Real>() -> Reading<T> {
    let mut r = Reading::default();
    for i in 0..6 {
        // Through f32, as the host parses a trial.
        r.volumes_ul[i] = T::of(f64::from(VOLUMES_UL[i] as f32));
        r.pressures_kpa[i] = T::of(f64::from(PRESSURES_KPA[i] as f32));
    }
    r
}

fn bench<T: Real>(c: &mut Criterion, name: &str, calibration: Calibration<T>) {
    let estimator = Estimator::new(calibration).expect("the sample calibration is valid");
    let settings = Settings::<T>::default();
    let reading = reading::<T>();
    let e = estimator.step(&settings, &reading);
    // The full path: every actuator in contact, K solved, no flag.
    assert_eq!(u32::from(e.contact), (1 << 6) - 1);
    assert!(e.status.is_empty() && e.tip_mm.is_finite());
    c.benchmark_group("step").bench_function(name, |b| {
        b.iter(|| estimator.step(black_box(&settings), black_box(&reading)))
    });
}

fn step(c: &mut Criterion) {
    let calibration = sample_calibration();
    bench(c, "f32", calibration.cast::<f32>());
    bench(c, "f64", calibration);
}

criterion_group!(benches, step);
criterion_main!(benches);

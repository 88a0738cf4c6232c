//! The estimate step on the host, on the sample calibration and a typical
//! reading (`trans_1.csv` at t = 10 s: every actuator in contact, the full
//! path through contact, forces, wrench, K, solve, tip and alarm), in f32
//! as the device runs it and in f64. Target: under 1 µs.

use criterion::{Criterion, criterion_group, criterion_main};
use estimator_core::hysteresis::Branch;
use estimator_core::{Calibration, ContactState, Estimator, Preload, Reading, Real, Settings};
use std::hint::black_box;

/// `trans_1.csv` line 1002: volumes (µL), then pressures (kPa).
const VOLUMES_UL: [f64; 6] = [578.891, 626.955, 594.735, 595.112, 597.391, 579.283];
const PRESSURES_KPA: [f64; 6] = [130.3626, 141.7930, 152.8982, 152.0455, 142.6034, 140.9823];

/// The sample robot's calibration.
fn sample_calibration() -> Calibration<f64> {
    calfile::parse(include_str!("../../data/sample/calibration.toml"))
        .expect("the sample calibration is valid")
        .calibration()
        .clone()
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
    let e = estimator.step(
        &settings,
        &reading,
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    // The full path: every actuator in contact, K solved, no flag.
    assert_eq!(u32::from(e.contact), (1 << 6) - 1);
    assert!(e.status.is_empty() && e.tip_mm.is_finite());
    // One window across the calls, as the device keeps it: each call ticks
    // it and learns this row (a fresh window per call would time its making).
    let mut preload = Preload::default();
    let mut contact = ContactState::default();
    c.benchmark_group("step").bench_function(name, |b| {
        b.iter(|| {
            estimator.step(
                black_box(&settings),
                black_box(&reading),
                0,
                &Branch::default(),
                &mut preload,
                &mut contact,
            )
        })
    });
}

fn step(c: &mut Criterion) {
    let calibration = sample_calibration();
    bench(c, "f32", calibration.cast::<f32>());
    bench(c, "f64", calibration);
}

criterion_group!(benches, step);
criterion_main!(benches);

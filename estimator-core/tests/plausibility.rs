//! The plausibility monitors: a frozen sensor and a pressure below the
//! free-inflation curve are flagged after their runs, and only then.

use estimator_core::{
    Estimator, Reading, Status,
    plausibility::{IMPLAUSIBLE_READINGS, Plausibility, STUCK_READINGS},
};

mod common;
use common::paper_calibration;

/// A reading of free inflation at 500 µL: every pressure on its curve, plus `offset_kpa`.
fn reading(est: &Estimator<f64>, offset_kpa: f64, jitter: f64) -> Reading<f64> {
    let mut r = Reading::default();
    for (i, a) in est.calibration().actuators.iter().enumerate() {
        r.volumes_ul[i] = 500.0;
        r.pressures_kpa[i] = a.ambient_kpa + a.p_int_gauge_kpa.eval(500.0) + offset_kpa + jitter;
    }
    r
}

#[test]
fn a_pressure_repeated_to_the_bit_is_a_stuck_sensor() {
    let est = Estimator::new(paper_calibration()).unwrap();
    let mut p = Plausibility::default();
    for k in 0..STUCK_READINGS - 1 {
        assert_eq!(
            p.check(&est, &reading(&est, 0.0, 0.0)),
            Status::empty(),
            "{k}"
        );
    }
    assert_eq!(
        p.check(&est, &reading(&est, 0.0, 0.0)),
        Status::SENSOR_STUCK
    );
    // One new value ends the run.
    assert_eq!(p.check(&est, &reading(&est, 0.0, 1e-3)), Status::empty());
    // Noise never repeats: nothing is flagged.
    let mut p = Plausibility::default();
    for k in 0..1000 {
        let jitter = f64::from(k % 97) * 1e-3;
        assert_eq!(p.check(&est, &reading(&est, 0.0, jitter)), Status::empty());
    }
}

#[test]
fn a_pressure_below_the_free_curve_beyond_the_noise_is_implausible_after_its_run() {
    let est = Estimator::new(paper_calibration()).unwrap();
    let a = &est.calibration().actuators[0];
    // Below the curve by twice the noise floor, in kPa.
    let below_kpa = -2.0 * a.noise_floor_mn / a.transmission_mn_per_kpa.eval(500.0);
    let mut p = Plausibility::default();
    for k in 0..IMPLAUSIBLE_READINGS - 1 {
        let flags = p.check(&est, &reading(&est, below_kpa, f64::from(k) * 1e-4));
        assert_eq!(flags, Status::empty(), "{k}");
    }
    let flags = p.check(&est, &reading(&est, below_kpa, 0.01));
    assert_eq!(flags, Status::PRESSURE_IMPLAUSIBLE);
    // Back on the curve, it clears at once.
    assert_eq!(p.check(&est, &reading(&est, 0.0, 0.02)), Status::empty());
    // Within the noise floor below the curve is never flagged.
    let mut p = Plausibility::default();
    for k in 0..1000 {
        let flags = p.check(&est, &reading(&est, below_kpa * 0.4, f64::from(k) * 1e-5));
        assert_eq!(flags, Status::empty());
    }
}

#[test]
fn a_missing_reading_breaks_a_run_and_is_not_flagged_here() {
    let est = Estimator::new(paper_calibration()).unwrap();
    let mut p = Plausibility::default();
    let mut missing = reading(&est, 0.0, 0.0);
    missing.pressures_kpa = [f64::NAN; estimator_core::MAX_ACTUATORS];
    for _ in 0..100 {
        assert_eq!(p.check(&est, &missing), Status::empty());
    }
}

//! The error model between and beyond its levels.

use estimator_core::{ErrorLevel, error_model::errors_at};

fn level(volume_ul: f64, sd: f64) -> ErrorLevel<f64> {
    ErrorLevel {
        volume_ul,
        pressure_noise_kpa: sd,
        p_int_residual_kpa: -sd,
        hysteresis_kpa: 9.0,
        force_residual_mn: 10.0 * sd,
        transmission_sd_mn_per_kpa: 2.0 * sd,
        stiffness_sd_n_per_mm: 0.01 * sd,
        shared_offset_kpa: 0.0,
    }
}

#[test]
fn deviations_are_linear_between_levels_and_held_beyond() {
    let levels = [level(300.0, 0.1), level(500.0, 0.3), level(600.0, 0.2)];
    let at = |v: f64| errors_at(&levels, v).unwrap();
    // Halfway between 300 and 500: every deviation 0.2-scaled, then squared.
    let mid = at(400.0);
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    assert!(
        close(mid.pressure_kpa2, 0.2f64.powi(2) * 2.0),
        "noise and offset"
    );
    assert!(close(mid.force_mn2, 2.0f64.powi(2)));
    assert!(close(mid.transmission, 0.4f64.powi(2)));
    assert!(close(mid.stiffness, 0.002f64.powi(2)));
    // At a level, that level's; beyond the ends, the ends'.
    assert!(close(at(500.0).force_mn2, 9.0));
    assert_eq!(at(100.0), at(300.0));
    assert_eq!(at(900.0), at(600.0));
    assert!(at(f64::NAN).pressure_kpa2.is_nan());
    assert!(errors_at::<f64>(&[], 400.0).is_none());
}

#[test]
fn an_error_model_of_zeros_is_refused_and_one_deviation_suffices() {
    use estimator_core::error_model::{ErrorModelError, validate};
    // Hysteresis alone is not in the bound at rest: still all zero.
    let zeros = [level(300.0, 0.0), level(500.0, 0.0)];
    assert_eq!(validate(&zeros), Err(ErrorModelError::AllZero));
    let mut one = zeros;
    one[1].stiffness_sd_n_per_mm = 1e-4;
    assert_eq!(validate(&one), Ok(()));
    assert_eq!(validate::<f64>(&[]), Ok(()), "no model: unknown, not wrong");
}

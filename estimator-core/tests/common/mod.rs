//! A synthetic robot shared by the core's tests: smooth, plausible curves
//! built through the public API (as a user's calibration would be).

#![allow(dead_code)]

use estimator_core::{
    Actuator, Calibration, Curve, ErrorLevel, Estimator, Reading, calibration::CALIBRATION_VERSION,
    error_model::MAX_ERROR_LEVELS,
};

/// `y = c0 + c1 x + c2 x² + c3 x³` as an exact two-knot Hermite curve on `[x0, x1]`.
pub fn cubic(x0: f64, x1: f64, c: [f64; 4]) -> Curve<f64> {
    let y = |x: f64| c[0] + x * (c[1] + x * (c[2] + x * c[3]));
    let m = |x: f64| c[1] + x * (2.0 * c[2] + x * 3.0 * c[3]);
    Curve {
        knots: [x0, x1].into_iter().collect(),
        values: [y(x0), y(x1)].into_iter().collect(),
        slopes: [m(x0), m(x1)].into_iter().collect(),
    }
}

/// One actuator with the given direction and stiffness scale.
pub fn actuator(phi_deg: f64, z_mm: f64, k_scale: f64) -> Actuator<f64> {
    Actuator {
        phi_deg,
        z_mm,
        ambient_kpa: 101.3,
        max_volume_ul: 760.0,
        volume_range_ul: [285.0, 665.0],
        noise_floor_mn: 20.0,
        p_int_gauge_kpa: cubic(0.0, 760.0, [0.0, 0.08, -1.0e-4, 5.0e-8]),
        transmission_mn_per_kpa: cubic(285.0, 665.0, [80.0, -0.06, 0.0, 0.0]),
        stiffness_n_per_mm: cubic(285.0, 665.0, [0.0, k_scale * 1.0e-3, 0.0, 0.0]),
        error_model: error_model(0.1),
        hysteresis: Default::default(),
    }
}

/// Errors as a calibration might measure them: `noise_kpa` of pressure
/// noise, small residuals, `a` known to 1 % and `k` to 0.5 %, at three levels.
pub fn error_model(noise_kpa: f64) -> heapless::Vec<ErrorLevel<f64>, MAX_ERROR_LEVELS> {
    [285.0, 475.0, 665.0]
        .into_iter()
        .map(|v| ErrorLevel {
            volume_ul: v,
            pressure_noise_kpa: noise_kpa,
            p_int_residual_kpa: 0.01,
            hysteresis_kpa: 0.3,
            force_residual_mn: 1.0,
            transmission_sd_mn_per_kpa: 0.01 * (80.0 - 0.06 * v),
            stiffness_sd_n_per_mm: 0.005 * 1.0e-3 * v,
            shared_offset_kpa: 0.0,
        })
        .collect()
}

/// The paper's geometry with synthetic curves.
pub fn paper_calibration() -> Calibration<f64> {
    let phi = [90.0, 210.0, 330.0, 270.0, 30.0, 150.0];
    let z = [3.5, 3.5, 3.5, -3.5, -3.5, -3.5];
    Calibration {
        version: CALIBRATION_VERSION,
        id: 7,
        sensor_range_kpa: [0.0, 172.369],
        actuators: phi
            .iter()
            .zip(z)
            .enumerate()
            .map(|(i, (&p, z))| actuator(p, z, 0.8 + 0.1 * i as f64))
            .collect(),
    }
}

/// A reading at `volume` everywhere whose pressures imply `forces` (mN).
pub fn reading_for(est: &Estimator<f64>, volume: f64, forces: &[f64]) -> Reading<f64> {
    let mut r = Reading::default();
    for (i, (a, f)) in est.calibration().actuators.iter().zip(forces).enumerate() {
        r.volumes_ul[i] = volume;
        r.pressures_kpa[i] = a.ambient_kpa
            + a.p_int_gauge_kpa.eval(volume)
            + f / a.transmission_mn_per_kpa.eval(volume);
    }
    r
}

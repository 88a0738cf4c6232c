//! The estimate step: contact, forces, wrench, deflection, tip, alarm and flags.

mod common;

use common::{actuator, paper_calibration, reading_for};
use estimator_core::hysteresis::Branch;
use estimator_core::{
    CalibrationError, ContactState, Estimator, MAX_ACTUATORS, Preload, Reading, Settings, Status,
    calibration::Field,
    curve::CurveError,
    error_model::ErrorModelError,
    zeroing::{AmbientZeroing, MIN_ZERO_SAMPLES},
};
use nalgebra::Vector4;
use proptest::prelude::*;

fn estimator() -> Estimator<f64> {
    Estimator::new(paper_calibration()).unwrap()
}

#[test]
fn forces_are_recovered_and_give_the_wrench_and_deflection() {
    let est = estimator();
    let forces = [450.0, 470.0, 430.0, 455.0, 440.0, 460.0];
    let e = est.step(
        &Settings::default(),
        &reading_for(&est, 600.0, &forces),
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert_eq!(e.status, Status::empty());
    assert_eq!(e.contact, 0b11_1111);
    for (got, want) in e.forces_mn.iter().zip(forces) {
        assert!((got - want).abs() < 1e-9, "{got} vs {want}");
    }
    let w = est.geometry().wrench(&forces);
    assert!((e.wrench.fx_mn - w[0]).abs() < 1e-9);
    assert!((e.wrench.tx_nmm - w[2] * 1e-3).abs() < 1e-12);
    // u solves K u = w (in N, N·mm).
    let k: Vec<f64> = est
        .calibration()
        .actuators
        .iter()
        .map(|a| a.stiffness_n_per_mm.eval(600.0))
        .collect();
    let u = Vector4::new(
        e.deflection.dx_mm,
        e.deflection.dy_mm,
        e.deflection.thx_rad,
        e.deflection.thy_rad,
    );
    let residual = est.geometry().stiffness(&k) * u - w * 1e-3;
    assert!(residual.norm() < 1e-12, "{residual}");
    let tip = ((u[0] + 12.5 * u[3]).powi(2) + (u[1] - 12.5 * u[2]).powi(2)).sqrt();
    assert!((e.tip_mm - tip).abs() < 1e-12);
    assert_eq!(e.alarm, tip > 1.45);
}

#[test]
fn contact_needs_force_above_the_threshold() {
    let est = estimator();
    // Noise floor is 20 mN for every actuator of the synthetic robot.
    let forces = [19.0, 21.0, -5.0, -0.5, 100.0, 19.5];
    let e = est.step(
        &Settings::default(),
        &reading_for(&est, 400.0, &forces),
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert_eq!(e.contact, 0b01_0010);
    assert_eq!(e.forces_mn[0], 0.0, "below the floor reads as no contact");
    assert!((e.forces_mn[1] - 21.0).abs() < 1e-9);
    assert_eq!(e.forces_mn[2], 0.0, "a membrane can only push");
    // The paper's rule: threshold 0.
    let paper = Settings {
        contact_threshold_mn: Some(0.0),
        ..Settings::default()
    };
    let e = est.step(
        &paper,
        &reading_for(&est, 400.0, &forces),
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert_eq!(e.contact, 0b11_0011);
}

#[test]
fn unsafe_tip_raises_the_alarm() {
    let est = estimator();
    // A large push by actuator 1 (φ = 90°, z = +r) over the others'
    // preload tilts the robot.
    let mut forces = [400.0; 6];
    forces[0] = 2400.0;
    let e = est.step(
        &Settings::default(),
        &reading_for(&est, 300.0, &forces),
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert!(e.status.is_empty());
    assert!(e.tip_mm > 1.45, "{}", e.tip_mm);
    assert!(e.alarm);
    // The alarm judges the bound, not the tip: a radius between them alarms.
    let between = Settings {
        admissible_radius_mm: 0.5 * (e.tip_mm + e.alarm_bound_mm),
        ..Settings::default()
    };
    assert!(
        est.step(
            &between,
            &reading_for(&est, 300.0, &forces),
            0,
            &Branch::default(),
            &mut Preload::default(),
            &mut ContactState::default()
        )
        .alarm
    );
    let lenient = Settings {
        admissible_radius_mm: e.alarm_bound_mm * 1.01,
        ..Settings::default()
    };
    assert!(
        !est.step(
            &lenient,
            &reading_for(&est, 300.0, &forces),
            0,
            &Branch::default(),
            &mut Preload::default(),
            &mut ContactState::default()
        )
        .alarm
    );
}

#[test]
fn a_missing_reading_is_a_sensor_fault() {
    let est = estimator();
    let mut r = reading_for(&est, 500.0, &[100.0; 6]);
    r.pressures_kpa[3] = f64::NAN;
    let e = est.step(
        &Settings::default(),
        &r,
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert!(e.status.contains(Status::SENSOR_FAULT));
    assert!(e.alarm);
    assert!(e.forces_mn[3].is_nan());
    assert!(
        (e.forces_mn[0] - 100.0).abs() < 1e-9,
        "the other actuators are still estimated"
    );
    assert!(e.wrench.fx_mn.is_nan() && e.deflection.dx_mm.is_nan() && e.tip_mm.is_nan());
    let faulted = |r: &Reading<f64>| {
        let (mut preload, mut contact) = (Preload::default(), ContactState::default());
        est.step(
            &Settings::default(),
            r,
            0,
            &Branch::default(),
            &mut preload,
            &mut contact,
        )
        .status
        .contains(Status::SENSOR_FAULT)
    };
    // Outside the sensor's range is a fault too.
    r.pressures_kpa[3] = 200.0;
    assert!(faulted(&r));
    r.pressures_kpa[3] = 120.0;
    r.volumes_ul[2] = f64::INFINITY;
    assert!(faulted(&r));
}

#[test]
fn volume_outside_the_characterised_range_is_flagged_but_estimated() {
    let est = estimator();
    let r = reading_for(&est, 100.0, &[50.0; 6]);
    let e = est.step(
        &Settings::default(),
        &r,
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert_eq!(e.status, Status::VOLUME_OUT_OF_RANGE);
    assert!(e.alarm);
    assert!(e.tip_mm.is_finite());
    // a(V) is held at its edge value below the range: the force is still recovered.
    let a = &est.calibration().actuators[0];
    let expected = (r.pressures_kpa[0] - a.ambient_kpa - a.p_int_gauge_kpa.eval(100.0))
        * a.transmission_mn_per_kpa.eval(285.0);
    assert!((e.forces_mn[0] - expected).abs() < 1e-9);
}

#[test]
fn ill_conditioned_stiffness_is_flagged_not_solved() {
    let mut cal = paper_calibration();
    // Actuators 4–6 (the proximal ring) almost without stiffness: rotations
    // are barely resisted.
    for a in cal.actuators.iter_mut().skip(3) {
        a.stiffness_n_per_mm = common::cubic(285.0, 665.0, [1e-7, 0.0, 0.0, 0.0]);
    }
    let est = Estimator::new(cal).unwrap();
    let e = est.step(
        &Settings::default(),
        &reading_for(&est, 500.0, &[100.0; 6]),
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    // Every actuator holds, so the stiffness itself is at fault, not contact.
    assert_eq!(e.status, Status::ILL_CONDITIONED);
    assert!(e.alarm);
    assert!(e.deflection.dx_mm.is_nan() && e.tip_mm.is_nan());
    assert!(e.wrench.fx_mn.is_finite(), "the wrench does not need K");
}

#[test]
fn calibration_is_validated() {
    let bad = |f: fn(&mut estimator_core::Calibration<f64>)| {
        let mut c = paper_calibration();
        f(&mut c);
        Estimator::new(c).err()
    };
    assert_eq!(bad(|c| c.version = 9), Some(CalibrationError::Version(9)));
    assert_eq!(
        bad(|c| c.actuators.clear()),
        Some(CalibrationError::NoActuators)
    );
    assert_eq!(
        bad(|c| c.sensor_range_kpa = [10.0, 5.0]),
        Some(CalibrationError::SensorRange)
    );
    assert_eq!(
        bad(|c| c.actuators[2].ambient_kpa = f64::NAN),
        Some(CalibrationError::Value {
            actuator: 3,
            field: Field::Ambient
        })
    );
    assert_eq!(
        bad(|c| c.actuators[0].volume_range_ul = [700.0, 300.0]),
        Some(CalibrationError::Value {
            actuator: 1,
            field: Field::VolumeRange
        })
    );
    assert_eq!(
        bad(|c| c.actuators[1].p_int_gauge_kpa.knots[1] = -1.0),
        Some(CalibrationError::Curve {
            actuator: 2,
            field: Field::InternalPressure,
            error: CurveError::Unordered
        })
    );
    assert_eq!(
        bad(|c| {
            c.actuators[4].stiffness_n_per_mm.values.pop();
        }),
        Some(CalibrationError::Curve {
            actuator: 5,
            field: Field::Stiffness,
            error: CurveError::Shape
        })
    );
    // a(V) crossing zero inside the valid range.
    let e = bad(|c| {
        c.actuators[5].transmission_mn_per_kpa =
            common::cubic(285.0, 665.0, [10.0, -0.03, 0.0, 0.0])
    });
    assert!(
        matches!(
            e,
            Some(CalibrationError::NotPositive {
                actuator: 6,
                field: Field::Transmission,
                ..
            })
        ),
        "{e:?}"
    );
    assert_eq!(
        bad(|c| c.actuators[3].error_model[1].pressure_noise_kpa = -0.1),
        Some(CalibrationError::ErrorModel {
            actuator: 4,
            error: ErrorModelError::Value
        })
    );
    assert_eq!(
        bad(|c| c.actuators[0].error_model[2].p_int_residual_kpa = f64::NAN),
        Some(CalibrationError::ErrorModel {
            actuator: 1,
            error: ErrorModelError::Value
        })
    );
    assert_eq!(
        bad(|c| c.actuators[5].error_model.swap(0, 1)),
        Some(CalibrationError::ErrorModel {
            actuator: 6,
            error: ErrorModelError::Unordered
        })
    );
    const PLAY: estimator_core::hysteresis::Hysteresis<f64> =
        estimator_core::hysteresis::Hysteresis::play(0.3, 40.0, 0.5);
    assert_eq!(bad(|c| c.actuators[2].hysteresis = PLAY), None);
    assert_eq!(
        bad(|c| {
            c.actuators[2].hysteresis = estimator_core::hysteresis::Hysteresis {
                rate_ul_s: 60.0,
                ..PLAY
            }
        }),
        Some(CalibrationError::Value {
            actuator: 3,
            field: Field::Hysteresis
        })
    );
    // All actuators in one plane cannot resist torques.
    assert_eq!(
        bad(|c| c.actuators.iter_mut().for_each(|a| a.z_mm = 0.0)),
        Some(CalibrationError::RankDeficient)
    );
}

#[test]
fn single_precision_agrees_with_double() {
    let est64 = estimator();
    let est32 = Estimator::<f32>::new(paper_calibration().cast()).unwrap();
    let forces = [450.0, 470.0, 430.0, 455.0, 440.0, 460.0];
    let r64 = reading_for(&est64, 600.0, &forces);
    let mut r32 = Reading::<f32>::default();
    for i in 0..6 {
        r32.volumes_ul[i] = r64.volumes_ul[i] as f32;
        r32.pressures_kpa[i] = r64.pressures_kpa[i] as f32;
    }
    let (a, b) = (
        est64.step(
            &Settings::default(),
            &r64,
            0,
            &Branch::default(),
            &mut Preload::default(),
            &mut ContactState::default(),
        ),
        est32.step(
            &Settings::default(),
            &r32,
            0,
            &Branch::default(),
            &mut Preload::default(),
            &mut ContactState::default(),
        ),
    );
    assert_eq!(a.contact, b.contact);
    for i in 0..6 {
        // Pressures near 140 kPa carry ~1e-5 kPa of f32 rounding; × a ≈ 60 mN/kPa.
        assert!((a.forces_mn[i] - f64::from(b.forces_mn[i])).abs() < 2e-3);
    }
    assert!((a.deflection.dx_mm - f64::from(b.deflection.dx_mm)).abs() < 1e-5);
}

#[test]
fn zeroing_takes_the_leading_zero_volume_mean() {
    let mut est = estimator();
    let cal = est.calibration().clone();
    let mut z = AmbientZeroing::default();
    let mut r = Reading::default();
    for k in 0..MIN_ZERO_SAMPLES + 5 {
        for i in 0..6 {
            r.volumes_ul[i] = 0.5; // below 1 % of 760 µL
            r.pressures_kpa[i] = 103.3 + if k % 2 == 0 { 0.1 } else { -0.1 };
        }
        r.pressures_kpa[2] = if k == 3 { f64::NAN } else { r.pressures_kpa[2] };
        assert!(z.push(&cal, &r));
    }
    // A volume not known yet says nothing: skipped, the block goes on.
    let mut unknown = r;
    unknown.volumes_ul[1] = f64::NAN;
    unknown.pressures_kpa[0] = 150.0;
    assert!(z.push(&cal, &unknown));
    r.volumes_ul[0] = 100.0;
    assert!(!z.push(&cal, &r), "a rising volume ends the block");
    r.volumes_ul[0] = 0.0;
    assert!(!z.push(&cal, &r), "and it stays ended");
    let ambient = z.ambient_kpa(&cal);
    assert!(
        (ambient[0] - 103.3).abs() < 0.1 / 15.0 + 1e-9,
        "{}",
        ambient[0]
    );
    // Weather: every sensor reads 2 kPa above calibration, no force anywhere.
    let mut drift = reading_for(&est, 500.0, &[0.0; 6]);
    for p in &mut drift.pressures_kpa[..6] {
        *p += 2.0;
    }
    let unzeroed = est.step(
        &Settings::default(),
        &drift,
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert_eq!(unzeroed.contact, 0b11_1111, "2 kPa read as force");
    est.set_ambient_kpa(&ambient);
    let zeroed = est.step(
        &Settings::default(),
        &drift,
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert_eq!(zeroed.contact, 0);
    assert!(zeroed.forces_mn[..6].iter().all(|&f| f == 0.0));
}

#[test]
fn too_few_zero_samples_keep_the_calibrated_ambient() {
    let cal = paper_calibration();
    let mut z = AmbientZeroing::default();
    let r = Reading {
        volumes_ul: [0.0; MAX_ACTUATORS],
        pressures_kpa: [110.0; MAX_ACTUATORS],
    };
    for _ in 1..MIN_ZERO_SAMPLES {
        z.push(&cal, &r);
    }
    assert_eq!(z.ambient_kpa(&cal)[0], cal.actuators[0].ambient_kpa);
}

fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => 0.0f64..800.0,
        2 => 50.0f64..200.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(1e30),
        1 => Just(-1e30),
        1 => Just(f64::MAX),
        1 => Just(0.0),
        1 => -1e6f64..1e6,
    ]
}

fn check_flags<T: estimator_core::Real>(
    e: &estimator_core::Estimate<T>,
    n: usize,
) -> Result<(), TestCaseError> {
    let values = e.forces_mn[..n]
        .iter()
        .chain([
            &e.wrench.fx_mn,
            &e.wrench.fy_mn,
            &e.wrench.tx_nmm,
            &e.wrench.ty_nmm,
        ])
        .chain([
            &e.deflection.dx_mm,
            &e.deflection.dy_mm,
            &e.deflection.thx_rad,
            &e.deflection.thy_rad,
            &e.tip_mm,
            &e.tip_bound_mm,
            &e.alarm_bound_mm,
        ])
        .chain([
            &e.wrench_sd.fx_mn,
            &e.wrench_sd.ty_nmm,
            &e.deflection_sd.dx_mm,
            &e.deflection_sd.thy_rad,
        ]);
    for v in values {
        if !v.is_finite() {
            prop_assert!(!e.status.is_empty(), "unflagged non-finite value");
        }
    }
    prop_assert!(e.alarm || (e.status.is_empty() && e.alarm_bound_mm.is_finite()));
    if e.status.is_empty() {
        // A bound is never below the estimate it bounds.
        prop_assert!(e.tip_bound_mm >= e.tip_mm && e.alarm_bound_mm >= e.tip_mm);
    }
    Ok(())
}

proptest! {
    #[test]
    fn any_input_gives_flags_not_panics(
        v in proptest::collection::vec(wild(), 6),
        p in proptest::collection::vec(wild(), 6),
        threshold in prop_oneof![Just(None), (0.0f64..100.0).prop_map(Some)],
    ) {
        let est = estimator();
        let est32 = Estimator::<f32>::new(paper_calibration().cast()).unwrap();
        let mut r = Reading::default();
        let mut r32 = Reading::<f32>::default();
        for i in 0..6 {
            r.volumes_ul[i] = v[i];
            r.pressures_kpa[i] = p[i];
            r32.volumes_ul[i] = v[i] as f32;
            r32.pressures_kpa[i] = p[i] as f32;
        }
        let settings = Settings { contact_threshold_mn: threshold, ..Settings::default() };
        check_flags(&est.step(&settings, &r, 0, &Branch::default(), &mut Preload::default(), &mut ContactState::default()), 6)?;
        let s32 = Settings { contact_threshold_mn: threshold.map(|t| t as f32), ..Settings::default() };
        check_flags(&est32.step(&s32, &r32, 0, &Branch::default(), &mut Preload::default(), &mut ContactState::default()), 6)?;
    }

    #[test]
    fn any_geometry_and_calibration_gives_flags_not_panics(
        phi in proptest::collection::vec(0.0f64..360.0, 1..=8),
        z in proptest::collection::vec(-8.0f64..8.0, 8),
        k in proptest::collection::vec(1e-9f64..10.0, 8),
        v in proptest::collection::vec(wild(), 8),
        p in proptest::collection::vec(wild(), 8),
    ) {
        let mut cal = paper_calibration();
        cal.actuators.clear();
        for (i, &phi) in phi.iter().enumerate() {
            let mut a = actuator(phi, z[i], 1.0);
            a.stiffness_n_per_mm = common::cubic(285.0, 665.0, [k[i], 0.0, 0.0, 0.0]);
            cal.actuators.push(a).unwrap();
        }
        let n = phi.len();
        let Ok(est) = Estimator::new(cal) else { return Ok(()) };
        let mut r = Reading::default();
        r.volumes_ul.copy_from_slice(&v);
        r.pressures_kpa.copy_from_slice(&p);
        check_flags(&est.step(&Settings::default(), &r, 0, &Branch::default(), &mut Preload::default(), &mut ContactState::default()), n)?;
    }
}

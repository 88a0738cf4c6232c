//! An actuator that loses the lumen (paper eqs. 7–9): its stiffness leaves
//! `K`, an uncertain one is counted both ways, and where those left cannot
//! hold the robot the step says so (`contact_lost`) and raises the alarm.

mod common;

use common::{paper_calibration, reading_for};
use estimator_core::hysteresis::Branch;
use estimator_core::{ContactState, Estimate, Estimator, Preload, Settings, Status, tip_vector_mm};
use nalgebra::Vector4;

const VOLUME_UL: f64 = 500.0;
/// Preloads with a push that deflects the robot.
const PUSHED: [f64; 6] = [700.0, 400.0, 380.0, 420.0, 400.0, 390.0];

fn estimator() -> Estimator<f64> {
    Estimator::new(paper_calibration()).unwrap()
}

/// `u` and its tip from `K` of the actuators in `holding`, by the
/// geometry's own `K` and nalgebra's Cholesky (not the step's solver).
fn solved(est: &Estimator<f64>, e: &Estimate<f64>, holding: &[bool; 6]) -> (Vector4<f64>, f64) {
    let k: Vec<f64> = est
        .calibration()
        .actuators
        .iter()
        .zip(holding)
        .map(|(a, &h)| {
            if h {
                a.stiffness_n_per_mm.eval(VOLUME_UL)
            } else {
                0.0
            }
        })
        .collect();
    let w = &e.wrench;
    let w = Vector4::new(w.fx_mn * 1e-3, w.fy_mn * 1e-3, w.tx_nmm, w.ty_nmm);
    let u = est.geometry().stiffness(&k).cholesky().unwrap().solve(&w);
    let [x, y] = tip_vector_mm(&u, 12.5);
    (u, (x * x + y * y).sqrt())
}

fn deflection(e: &Estimate<f64>) -> Vector4<f64> {
    let d = &e.deflection;
    Vector4::new(d.dx_mm, d.dy_mm, d.thx_rad, d.thy_rad)
}

#[test]
fn a_lost_actuator_leaves_the_robot_between_the_two_ends_and_under_the_bound() {
    let est = estimator();
    // The truth: balanced preloads of 400 mN, the lumen moved the robot
    // 1 mm along +y, away from actuator 4 (φ = 270°), which lets go (its
    // membrane free: 0 mN); the others follow as springs.
    let preload_mn = 400.0;
    let truth = Vector4::new(0.0, 1.0, 0.0, 0.0);
    let q = est.geometry().actuator_displacements(&truth);
    let forces: Vec<f64> = est
        .calibration()
        .actuators
        .iter()
        .zip(&q)
        .map(|(a, q)| (preload_mn + a.stiffness_n_per_mm.eval(VOLUME_UL) * 1e3 * q).max(0.0))
        .collect();
    assert_eq!(forces[3], 0.0, "actuator 4 lets go");
    assert!(forces.iter().enumerate().all(|(i, &f)| i == 3 || f > 100.0));
    let e = est.step(
        &Settings::default(),
        &reading_for(&est, VOLUME_UL, &forces),
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert_eq!(e.status, Status::empty());
    assert_eq!(e.contact, 0b11_0111);
    let mut holding = [true; 6];
    holding[3] = false;
    let (ua, tip_a) = solved(&est, &e, &holding);
    let (ub, tip_b) = solved(&est, &e, &[true; 6]);
    // The truth is on the segment between the ends ...
    let ab = ub - ua;
    let along = (truth - ua).dot(&ab) / ab.norm_squared();
    assert!((0.0..=1.0).contains(&along), "{along}");
    assert!(
        (ua + ab * along - truth).norm() < 1e-6 * truth.norm(),
        "{ua} {ub}"
    );
    // ... the estimate is the end where all hold (eq. 9), and the bound
    // covers the whole.
    assert!((deflection(&e) - ub).norm() < 1e-9);
    assert!(e.tip_bound_mm >= tip_a.max(tip_b), "{e:?}");
    assert!(e.tip_bound_mm >= 1.0, "the true tip is 1 mm: {e:?}");
}

#[test]
fn an_uncertain_contact_is_counted_both_ways() {
    let est = estimator();
    let mut forces = PUSHED;
    // Just over the noise floor (20 mN): read as touching, but whether it
    // holds is within its noise.
    forces[3] = 21.0;
    let e = est.step(
        &Settings::default(),
        &reading_for(&est, VOLUME_UL, &forces),
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert_eq!(e.status, Status::empty());
    assert_eq!(e.contact, 0b11_1111);
    let mut holding = [true; 6];
    holding[3] = false;
    let (ua, tip_a) = solved(&est, &e, &holding);
    let (ub, tip_b) = solved(&est, &e, &[true; 6]);
    // The estimate is the end where all hold; the other is another.
    assert!((deflection(&e) - ub).norm() < 1e-9);
    assert!((ua - ub).norm() > 1e-3 * ub.norm());
    assert!(e.tip_bound_mm > tip_a.max(tip_b), "{e:?}");
    // Just under it, read as free: the same two ends.
    forces[3] = 19.0;
    let e = est.step(
        &Settings::default(),
        &reading_for(&est, VOLUME_UL, &forces),
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    let (_, tip_a) = solved(&est, &e, &holding);
    let (ub, tip_b) = solved(&est, &e, &[true; 6]);
    assert!((deflection(&e) - ub).norm() < 1e-9);
    assert!(e.tip_bound_mm > tip_a.max(tip_b), "{e:?}");
    // Pressed well beyond its noise, it surely holds: one `K`, all of them.
    forces[3] = 400.0;
    let e = est.step(
        &Settings::default(),
        &reading_for(&est, VOLUME_UL, &forces),
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    let (u, _) = solved(&est, &e, &[true; 6]);
    assert!((deflection(&e) - u).norm() < 1e-9);
}

#[test]
fn a_ring_off_the_wall_cannot_hold_the_tilt_and_raises_the_alarm() {
    let est = estimator();
    let mut forces = PUSHED;
    // Actuators 1–3 (the distal ring) surely free: the proximal ring alone
    // resists no tilt.
    forces[..3].fill(-300.0);
    let e = est.step(
        &Settings::default(),
        &reading_for(&est, VOLUME_UL, &forces),
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert_eq!(e.status, Status::CONTACT_LOST);
    assert!(e.alarm);
    assert!(e.tip_bound_mm.is_nan() && e.alarm_bound_mm.is_nan());
    // Uncertain instead: still no bound, but the deflection if all hold.
    forces[..3].fill(20.0);
    let e = est.step(
        &Settings::default(),
        &reading_for(&est, VOLUME_UL, &forces),
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert_eq!(e.status, Status::CONTACT_LOST);
    assert!(e.alarm && e.tip_bound_mm.is_nan());
    let (u, _) = solved(&est, &e, &[true; 6]);
    assert!((deflection(&e) - u).norm() < 1e-9);
}

#[test]
fn nothing_pressed_holds_nothing() {
    let est = estimator();
    let e = est.step(
        &Settings::default(),
        &reading_for(&est, VOLUME_UL, &[0.0; 6]),
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert_eq!(e.status, Status::CONTACT_LOST);
    assert!(e.alarm);
    // A threshold above every force: every membrane read as free.
    let high = Settings {
        contact_threshold_mn: Some(5000.0),
        ..Settings::default()
    };
    let e = est.step(
        &high,
        &reading_for(&est, VOLUME_UL, &PUSHED),
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert_eq!(e.status, Status::CONTACT_LOST);
    assert!(e.alarm && e.tip_bound_mm.is_nan());
}

//! The preloads learnt from the rows where all hold (paper eqs. 7–9): with
//! them the step's deflection is the truth whether the actuator it is not
//! sure of still holds or has let go.

mod common;

use common::{paper_calibration, reading_for};
use estimator_core::{Estimate, Estimator, History, Settings, Status, preload::PRELOAD_ROWS};
use nalgebra::Vector4;

const VOLUME_UL: f64 = 500.0;

fn estimator() -> Estimator<f64> {
    Estimator::new(paper_calibration()).unwrap()
}

/// Balanced preloads (`H p = 0`) that differ per actuator: 400 mN plus a
/// vector of `H`'s null space.
fn preloads(est: &Estimator<f64>) -> Vec<f64> {
    let d = [60.0, -35.0, 10.0, 45.0, -20.0, -25.0];
    let g = est.geometry();
    let back = g.min_norm_forces(&g.wrench(&d)).unwrap();
    let p: Vec<f64> = d.iter().zip(&back).map(|(d, b)| 400.0 + d - b).collect();
    assert!(g.wrench(&p).norm() < 1e-9, "balanced");
    assert!(p.iter().any(|&x| (x - 400.0).abs() > 10.0), "unequal");
    p
}

/// The forces the lumen presses with at deflection `u`: `p + k q` in
/// contact, `lost` (mN) for actuator `j` where it is given.
fn forces(
    est: &Estimator<f64>,
    p: &[f64],
    u: &Vector4<f64>,
    lost: Option<(usize, f64)>,
) -> Vec<f64> {
    let q = est.geometry().actuator_displacements(u);
    let mut f: Vec<f64> = est
        .calibration()
        .actuators
        .iter()
        .zip(p)
        .zip(&q)
        .map(|((a, p), q)| p + a.stiffness_n_per_mm.eval(VOLUME_UL) * 1e3 * q)
        .collect();
    if let Some((j, f_lost)) = lost {
        f[j] = f_lost;
    }
    f
}

/// Rows where all hold, the volumes still and the robot moving a little:
/// enough for the volumes to count as still and the preloads to be learnt.
fn learnt(est: &Estimator<f64>, p: &[f64]) -> History<f64> {
    let mut history = History::default();
    for r in 0..140 {
        let t = r as f64 * 0.05;
        let u = Vector4::new(0.1 * t.sin(), 0.1 * t.cos(), 0.002 * t.sin(), 0.0);
        let e = history.step(
            est,
            &Settings::default(),
            &reading_for(est, VOLUME_UL, &forces(est, p, &u, None)),
            0,
        );
        assert_eq!(e.contact, 0b11_1111, "row {r}: all hold");
    }
    history
}

fn deflection(e: &Estimate<f64>) -> Vector4<f64> {
    let d = &e.deflection;
    Vector4::new(d.dx_mm, d.dy_mm, d.thx_rad, d.thy_rad)
}

#[test]
fn with_the_preloads_learnt_a_lost_actuator_leaves_the_deflection_exact() {
    let est = estimator();
    let p = preloads(&est);
    // 1 mm along +y, away from actuator 4 (φ = 270°), which lets go.
    let truth = Vector4::new(0.0, 1.0, 0.0, 0.0);
    let f = forces(&est, &p, &truth, None);
    assert!(f[3] < 0.0, "actuator 4 would pull: it has let go");
    // Free (0 mN) or still pressed lightly under the threshold (12 mN):
    // its force does not enter. Free, it is out of contact; pressed
    // lightly, within the band below the threshold, it is the contact the
    // rows before saw, held (`estimator_core::contact`) with the filter on.
    for (f_lost, held) in [(0.0, false), (12.0, true)] {
        let reading = reading_for(
            &est,
            VOLUME_UL,
            &forces(&est, &p, &truth, Some((3, f_lost))),
        );
        let e = learnt(&est, &p).step(&est, &Settings::default(), &reading, 0);
        assert_eq!(e.status, Status::empty(), "{f_lost} mN");
        assert_eq!(e.contact & 0b1000 != 0, held, "{f_lost} mN: actuator 4");
        let off = Settings {
            filter: false,
            ..Settings::default()
        };
        let rule = learnt(&est, &p).step(&est, &off, &reading, 0);
        assert_eq!(rule.contact & 0b1000, 0, "{f_lost} mN, filter off: out");
        assert_eq!(rule.deflection, e.deflection, "the same end either way");
        let error = (deflection(&e) - truth).abs().max();
        assert!(
            error < 1e-9,
            "{f_lost} mN: deflection off the truth by {error}"
        );
        assert!(e.tip_bound_mm >= e.tip_mm && e.tip_bound_mm < e.tip_mm + 0.2);
        // Without the preloads the step cannot know where it is.
        let fresh = History::default().step(&est, &Settings::default(), &reading, 0);
        assert!(
            (deflection(&fresh) - truth).abs().max() > 0.05,
            "fresh: {:?}",
            fresh.deflection
        );
    }
}

#[test]
fn with_the_preloads_learnt_an_actuator_near_its_threshold_leaves_the_deflection_exact() {
    let est = estimator();
    let p = preloads(&est);
    // Along +y far enough that actuator 4 presses 30 mN: in contact
    // (threshold 20 mN), but not surely, so its force does not enter.
    let k4 = est.calibration().actuators[3]
        .stiffness_n_per_mm
        .eval(VOLUME_UL);
    let dy = (p[3] - 30.0) / (k4 * 1e3);
    let truth = Vector4::new(0.0, dy, 0.0, 0.0);
    let f = forces(&est, &p, &truth, None);
    assert!((f[3] - 30.0).abs() < 1e-9);
    let e = learnt(&est, &p).step(
        &est,
        &Settings::default(),
        &reading_for(&est, VOLUME_UL, &f),
        0,
    );
    assert_eq!(e.status, Status::empty());
    assert_eq!(e.contact, 0b11_1111, "actuator 4 still in contact");
    let error = (deflection(&e) - truth).abs().max();
    assert!(error < 1e-9, "deflection off the truth by {error}");
    // Without the preloads the end where it let go is far off, and the
    // bound is wide.
    let fresh = History::default().step(
        &est,
        &Settings::default(),
        &reading_for(&est, VOLUME_UL, &f),
        0,
    );
    assert!(
        fresh.tip_bound_mm - fresh.tip_mm > 2.0 * (e.tip_bound_mm - e.tip_mm),
        "tip {}, bound {} learnt, {} fresh",
        e.tip_mm,
        e.tip_bound_mm,
        fresh.tip_bound_mm
    );
}

#[test]
fn a_volume_that_moves_forgets_the_preloads() {
    let est = estimator();
    let p = preloads(&est);
    let truth = Vector4::new(0.0, 1.0, 0.0, 0.0);
    let mut history = learnt(&est, &p);
    let mut reading = reading_for(&est, VOLUME_UL, &forces(&est, &p, &truth, Some((3, 0.0))));
    reading.volumes_ul[5] += 0.25;
    let e = history.step(&est, &Settings::default(), &reading, 0);
    assert!(
        (deflection(&e) - truth).abs().max() > 0.05,
        "{:?}",
        e.deflection
    );
}

#[test]
fn a_preload_not_confirmed_for_preload_rows_readings_is_forgotten() {
    let est = estimator();
    let p = preloads(&est);
    let truth = Vector4::new(0.0, 1.0, 0.0, 0.0);
    let reading = reading_for(&est, VOLUME_UL, &forces(&est, &p, &truth, Some((3, 0.0))));
    let mut history = learnt(&est, &p);
    for row in 1..=PRELOAD_ROWS {
        let e = history.step(&est, &Settings::default(), &reading, 0);
        let error = (deflection(&e) - truth).abs().max();
        assert!(
            error < 1e-9,
            "row {row} after the last learnt: off by {error}"
        );
    }
    let e = history.step(&est, &Settings::default(), &reading, 0);
    assert!(history.preload().learnt().is_none());
    assert!(
        (deflection(&e) - truth).abs().max() > 0.05,
        "{:?}",
        e.deflection
    );
}

#[test]
fn no_preload_is_learnt_from_a_force_within_its_noise_floor_of_the_threshold() {
    let est = estimator();
    let p = preloads(&est);
    // Actuator 4 presses 35 mN: in contact (threshold 20 mN), but a
    // membrane off the wall can read that much (noise floor 20 mN).
    let mut f = forces(&est, &p, &Vector4::zeros(), None);
    f[3] = 35.0;
    let reading = reading_for(&est, VOLUME_UL, &f);
    let mut history = History::default();
    for _ in 0..300 {
        let e = history.step(&est, &Settings::default(), &reading, 0);
        assert_eq!(e.contact, 0b11_1111);
    }
    assert!(history.preload().learnt().is_none());
    // The same with it at its preload: learnt.
    let mut history = History::default();
    let reading = reading_for(&est, VOLUME_UL, &forces(&est, &p, &Vector4::zeros(), None));
    for _ in 0..300 {
        history.step(&est, &Settings::default(), &reading, 0);
    }
    let learnt = history.preload().learnt().unwrap();
    for (a, b) in learnt.preload_mn.iter().zip(&p) {
        assert!((a - b).abs() < 1e-9, "{a} against {b}");
    }
}

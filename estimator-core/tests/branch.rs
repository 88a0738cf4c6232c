//! The hysteresis branch in the step: unknown at first, an interval that
//! shrinks with the volume's travel and collapses onto the true branch,
//! whose known or unknown state sets the pressure's variance while the
//! volume moves; the same in chunks with a lingering play as whole, where
//! the lead-in says it can be; and a calibration without a model
//! estimating as before.

mod common;

use common::{paper_calibration, reading_for};
use estimator_core::{
    ContactState, Estimate, Estimator, History, MAX_ACTUATORS, Preload, Reading, Settings,
    history::LEAD_IN,
    hysteresis::{Branch, Hysteresis, SETTLED},
};

/// A play of 0.3 kPa across 40 µL (relaxing at `relax_per_s`).
fn play(relax_per_s: f64) -> Hysteresis<f64> {
    Hysteresis {
        held_out_kpa: 0.05,
        ..Hysteresis::play(0.3, 40.0, relax_per_s)
    }
}

/// The paper's robot, every actuator with `model`.
fn with_model(model: Hysteresis<f64>) -> Estimator<f64> {
    let mut c = paper_calibration();
    for a in c.actuators.iter_mut() {
        a.hysteresis = model;
    }
    Estimator::new(c).unwrap()
}

/// What the true robot reads at `volume` with `forces` on branch `s`.
fn on_branch(mid: &Estimator<f64>, volume: f64, forces: &[f64], offset_kpa: f64) -> Reading<f64> {
    let mut r = reading_for(mid, volume, forces);
    for p in r.pressures_kpa.iter_mut().take(6) {
        *p += offset_kpa;
    }
    r
}

const CYCLE_US: u32 = 10_000;

#[test]
fn the_interval_shrinks_with_the_travel_and_collapses_at_a_clamp_or_at_rest() {
    let est = with_model(play(0.0));
    let c = est.calibration();
    let mut b = Branch::default();
    let at = |v: f64| [v; MAX_ACTUATORS];
    assert_eq!(b.interval(0), [-1.0, 1.0]);
    // The first reading has no travel: still unknown.
    b.update(c, &at(f64::NAN), &at(400.0), CYCLE_US);
    assert_eq!(b.interval(0), [-1.0, 1.0]);
    b.update(c, &at(400.0), &at(410.0), CYCLE_US);
    assert_eq!(b.interval(0), [-0.5, 1.0]);
    assert!(!b.settled(6));
    b.update(c, &at(410.0), &at(440.0), CYCLE_US);
    assert_eq!(b.interval(0), [1.0, 1.0], "the travel clamps both ends");
    assert!(b.settled(6));
    // A lingering play stays; a deflation of half the width moves it down.
    b.update(c, &at(440.0), &at(440.0), 10 * CYCLE_US);
    assert_eq!(b.interval(0), [1.0, 1.0]);
    b.update(c, &at(440.0), &at(430.0), CYCLE_US);
    assert_eq!(b.interval(0), [0.5, 0.5]);
    // A volume gone missing: unknown again.
    b.update(c, &at(430.0), &at(f64::NAN), CYCLE_US);
    assert_eq!(b.interval(0), [-1.0, 1.0]);

    // Relaxing, both ends reach the mid-curve exactly, in finite time.
    let est = with_model(play(2.0));
    let c = est.calibration();
    let mut b = Branch::default();
    b.update(c, &at(400.0), &at(400.0), 500_000);
    let [lo, hi] = b.interval(0);
    assert!(
        (hi - (-1.0f64).exp()).abs() < 1e-12 && lo == -hi,
        "{lo} {hi}"
    );
    let mut seconds = 0.5;
    while !b.settled(6) {
        b.update(c, &at(400.0), &at(400.0), 500_000);
        seconds += 0.5;
        assert!(seconds < 10.0, "never settles");
    }
    assert_eq!(b.interval(3), [0.0, 0.0]);
    // ln(1024) / 2 s⁻¹ ≈ 3.5 s.
    assert!(
        (seconds - (1.0 / SETTLED).ln() / 2.0).abs() <= 0.5,
        "{seconds}"
    );

    // A rate branch is known at once, but not from a move in no time.
    let rate = with_model(Hysteresis {
        width_ul: 0.0,
        rate_ul_s: 60.0,
        ..play(0.0)
    });
    let mut b = Branch::default();
    b.update(rate.calibration(), &at(400.0), &at(400.6), CYCLE_US);
    assert!((b.interval(2)[0] - 1.0f64.tanh()).abs() < 1e-12);
    assert!(b.settled(6));
    b.update(rate.calibration(), &at(400.6), &at(401.0), 0);
    assert_eq!(b.interval(2), [-1.0, 1.0]);
    // No model: nothing to know.
    let none = Estimator::new(paper_calibration()).unwrap();
    let mut b = Branch::default();
    b.update(none.calibration(), &at(400.0), &at(400.0), CYCLE_US);
    assert!(b.settled(6));
}

#[test]
fn after_a_full_sweep_the_branch_is_known_and_the_bound_takes_the_models_error_while_moving() {
    let est = with_model(play(0.0));
    let mid = Estimator::new(paper_calibration()).unwrap();
    let forces = [450.0; 6];
    let settings = Settings::default();
    let mut history = History::default();
    // Inflated 400 → 500 µL (over twice the width): the upper branch.
    let mut first = None;
    for k in 0..=100 {
        let r = on_branch(&mid, 400.0 + k as f64, &forces, 0.3);
        let e = history.step(&est, &settings, &r, CYCLE_US);
        first.get_or_insert(e);
    }
    assert_eq!(history.branch().interval(4), [1.0, 1.0]);
    let r = on_branch(&mid, 500.0, &forces, 0.3);
    let step = |model: &Estimator<f64>, moving: u8, branch: &Branch<f64>| {
        let (preload, contact) = (&mut Preload::default(), &mut ContactState::default());
        model.step(&settings, &r, moving, branch, preload, contact)
    };
    let moving = 0b11_1111;
    let without = step(&mid, moving, &Branch::default());
    let known = step(&est, moving, history.branch());
    let unknown = step(&est, moving, &Branch::default());
    // The forces are the mid-curve's either way (`P_ext` above it).
    assert_eq!(known.forces_mn[..6], without.forces_mn[..6]);
    // Unknown, while it moved: no narrower than without the model.
    assert!(unknown.tip_bound_mm >= without.tip_bound_mm);
    // Known, moving: the model's held-out error (0.05 kPa) in place of the
    // hysteresis (0.3 kPa): narrower.
    assert!(
        known.tip_bound_mm < without.tip_bound_mm,
        "{} {}",
        known.tip_bound_mm,
        without.tip_bound_mm
    );
    assert!(first.is_some_and(|e| e.tip_bound_mm >= known.tip_bound_mm));
    // At rest, the branch adds nothing: the error model's offsets at rest.
    let at_rest = step(&est, 0, history.branch());
    assert_eq!(
        format!("{at_rest:?}"),
        format!("{:?}", step(&mid, 0, &Branch::default()))
    );
}

/// The step as the device runs it, row by row.
fn replay(est: &Estimator<f64>, readings: &[Reading<f64>]) -> Vec<Estimate<f64>> {
    let mut history = History::default();
    readings
        .iter()
        .map(|r| history.step(est, &Settings::default(), r, CYCLE_US))
        .collect()
}

#[test]
fn in_chunks_a_lingering_play_gives_the_whole_where_the_lead_in_says_it_can() {
    let est = with_model(play(0.0));
    let mid = Estimator::new(paper_calibration()).unwrap();
    let forces = [450.0; 6];
    // Up 400 → 500 (known: upper), held; down 10 µL (a quarter of the
    // width: a fresh interval cannot know it), held; up 60 (known again).
    let mut readings = Vec::new();
    let mut s = 0.0f64;
    let mut v = 400.0;
    let mut go = |to: f64, hold: usize, readings: &mut Vec<Reading<f64>>| {
        while v != to {
            let dv = (to - v).clamp(-1.0, 1.0);
            v += dv;
            s = (s + 2.0 * dv / 40.0).clamp(-1.0, 1.0);
            readings.push(on_branch(&mid, v, &forces, 0.3 * s));
        }
        for _ in 0..hold {
            readings.push(on_branch(&mid, v, &forces, 0.3 * s));
        }
    };
    go(500.0, 2 * LEAD_IN, &mut readings);
    go(490.0, 2 * LEAD_IN, &mut readings);
    go(550.0, 2 * LEAD_IN, &mut readings);
    let whole = replay(&est, &readings);
    let settings = Settings::default();
    let elapsed = vec![CYCLE_US; LEAD_IN];
    let (mut exact, mut deferred) = (0, 0);
    for cut in (LEAD_IN..readings.len()).step_by(97) {
        let mut history = History::default();
        let lead = &readings[cut - LEAD_IN..cut];
        if !history.lead_in(&est, &settings, lead, &elapsed) {
            // Where it cannot know, the rows of the whole need the whole's
            // history: a fresh interval is not the branch.
            let mut all = History::default();
            for r in &readings[..cut] {
                all.step(&est, &settings, r, CYCLE_US);
            }
            assert_ne!(all.branch(), history.branch(), "cut {cut}");
            deferred += 1;
            continue;
        }
        exact += 1;
        for (row, (a, r)) in whole.iter().zip(&readings).enumerate().skip(cut).take(50) {
            let b = history.step(&est, &settings, r, CYCLE_US);
            assert_eq!(
                format!("{a:?}"),
                format!("{b:?}"),
                "row {row} after cut {cut}"
            );
        }
    }
    assert!(
        exact > 10 && deferred > 10,
        "{exact} exact, {deferred} deferred"
    );
}

#[test]
fn a_calibration_without_a_model_steps_as_with_the_mid_curve_alone() {
    // The branch given is ignored: bit for bit whatever it holds.
    let est = Estimator::new(paper_calibration()).unwrap();
    let r = reading_for(&est, 500.0, &[450.0; 6]);
    let mut settled = Branch::default();
    settled.update(
        est.calibration(),
        &[500.0; MAX_ACTUATORS],
        &[500.0; MAX_ACTUATORS],
        CYCLE_US,
    );
    for moving in [0, 0b11_1111] {
        let step = |b: &Branch<f64>| {
            let e = est.step(
                &Settings::default(),
                &r,
                moving,
                b,
                &mut Preload::default(),
                &mut ContactState::default(),
            );
            format!("{e:?}")
        };
        assert_eq!(step(&Branch::default()), step(&settled));
    }
}

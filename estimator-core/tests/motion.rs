//! The volumes' motion: hysteresis in the bound while a volume moved
//! lately, the same whether a recording is replayed whole or in chunks
//! with [`LEAD_IN`] readings of lead-in (the preloads learnt too), stepped
//! one by one or taken whole by [`History::lead_in`].

mod common;

use common::{paper_calibration, reading_for};
use estimator_core::hysteresis::Branch;
use estimator_core::{
    ContactState, Estimate, Estimator, History, Preload, Reading, Settings,
    history::LEAD_IN,
    motion::{MOVED_READINGS, Motion},
};
use proptest::prelude::*;

fn estimator() -> Estimator<f64> {
    Estimator::new(paper_calibration()).unwrap()
}

#[test]
fn a_volume_counts_as_moving_until_it_has_stood_still_long_enough() {
    let est = estimator();
    let r = reading_for(&est, 500.0, &[400.0; 6]);
    let mut motion = Motion::default();
    // Nothing known before: moving, until MOVED_READINGS unchanged ones.
    for k in 0..MOVED_READINGS {
        assert_eq!(motion.update(&r) & 0b11_1111, 0b11_1111, "{k}");
    }
    assert_eq!(motion.update(&r), 0);
    // Actuator 2 moves once: moving for MOVED_READINGS readings after.
    let mut moved = r;
    moved.volumes_ul[1] += 0.5;
    assert_eq!(motion.update(&moved), 0b10);
    for k in 0..MOVED_READINGS - 1 {
        assert_eq!(motion.update(&moved), 0b10, "{k}");
    }
    assert_eq!(motion.update(&moved), 0);
    // A missing volume is a change.
    let mut missing = moved;
    missing.volumes_ul[5] = f64::NAN;
    assert_eq!(motion.update(&missing), 0b10_0000);
}

#[test]
fn hysteresis_widens_the_bound_while_the_volumes_move() {
    let est = estimator();
    let r = reading_for(&est, 500.0, &[500.0, 400.0, 380.0, 420.0, 400.0, 390.0]);
    let settings = Settings::default();
    let still = est.step(
        &settings,
        &r,
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    let moving = est.step(
        &settings,
        &r,
        0b11_1111,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert_eq!(still.deflection, moving.deflection);
    assert!(moving.tip_bound_mm > still.tip_bound_mm);
    assert!(moving.wrench_sd.fx_mn > still.wrench_sd.fx_mn);
    // Without hysteresis in the error model, moving changes nothing.
    let mut cal = paper_calibration();
    for a in cal.actuators.iter_mut() {
        a.error_model
            .iter_mut()
            .for_each(|l| l.hysteresis_kpa = 0.0);
    }
    let est = Estimator::new(cal).unwrap();
    let still = est.step(
        &settings,
        &r,
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert_eq!(
        still.tip_bound_mm,
        est.step(
            &settings,
            &r,
            0b11_1111,
            &Branch::default(),
            &mut Preload::default(),
            &mut ContactState::default()
        )
        .tip_bound_mm
    );
    // Only the actuator that moved gains its hysteresis.
    let est = estimator();
    let one = est.step(
        &settings,
        &r,
        0b1,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert!(one.tip_bound_mm < moving.tip_bound_mm);
}

/// The step as the device and `estimate` run it, row by row.
fn replay(est: &Estimator<f64>, readings: &[Reading<f64>]) -> Vec<Estimate<f64>> {
    let mut history = History::default();
    readings
        .iter()
        .map(|r| history.step(est, &Settings::default(), r, 0))
        .collect()
}

/// After a lead-in taken whole by [`History::lead_in`] at each of `cuts`,
/// the next `rows` steps give the rows of the whole replay.
fn lead_ins_match(
    est: &Estimator<f64>,
    readings: &[Reading<f64>],
    whole: &[Estimate<f64>],
    cuts: impl Iterator<Item = usize>,
    rows: usize,
) {
    let settings = Settings::default();
    for cut in cuts {
        let mut history = History::default();
        history.lead_in(
            est,
            &settings,
            &readings[cut.saturating_sub(LEAD_IN)..cut],
            &[],
        );
        for (row, (a, r)) in whole.iter().zip(readings).enumerate().skip(cut).take(rows) {
            let b = history.step(est, &settings, r, 0);
            assert_eq!(
                format!("{a:?}"),
                format!("{b:?}"),
                "row {row}, cut at {cut}"
            );
        }
    }
}

#[test]
fn a_lead_in_taken_whole_leaves_the_preloads_as_stepping_each_reading_would() {
    let est = estimator();
    let settings = Settings::default();
    // Volumes still throughout, every row a little apart (so each learnt
    // sample differs); actuator 1 lets go for 1200 rows of every 1600, where
    // the step uses what the window kept until it expires, and holds again.
    let readings: Vec<_> = (0..4000)
        .map(|j| {
            let mut forces = [0.0; 6];
            for (i, f) in forces.iter_mut().enumerate() {
                *f = 450.0 + ((j * 7 + i * 3) % 11) as f64;
            }
            if j % 1600 >= 400 {
                forces[0] = -50.0;
            }
            reading_for(&est, 500.0, &forces)
        })
        .collect();
    let whole = replay(&est, &readings);
    let unlearnt = est.step(
        &settings,
        &readings[450],
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert_ne!(format!("{:?}", whole[450]), format!("{unlearnt:?}"));
    // The last row learnt from, 399, is kept to the end of row 1399.
    lead_ins_match(
        &est,
        &readings,
        &whole,
        (0..readings.len()).step_by(53).chain(1395..1405),
        600,
    );
}

#[test]
fn a_lead_in_taken_whole_leaves_the_contact_held_as_stepping_each_reading_would() {
    let est = estimator();
    let threshold_mn = est.calibration().actuators[1].noise_floor_mn;
    // Actuator 2 above its threshold, then just under it (within the band,
    // where its history decides), in runs about as long as the hold.
    let runs = [3, 20, 5, 31, 2, 32, 4, 33, 1, 45, 6, 12];
    let mut readings = Vec::new();
    for (k, &len) in runs.iter().cycle().take(60).enumerate() {
        let dip = if k % 2 == 0 { 3.0 } else { -1e-3 };
        let mut forces = [450.0; 6];
        forces[1] = threshold_mn + dip;
        readings.extend(std::iter::repeat_n(reading_for(&est, 500.0, &forces), len));
    }
    let whole = replay(&est, &readings);
    let held = whole
        .iter()
        .zip(&readings)
        .filter(|(e, r)| {
            e.contact & 0b10 != 0
                && est.raw_force_mn(1, r.volumes_ul[1], r.pressures_kpa[1]) < threshold_mn
        })
        .count();
    assert!(held > 100, "{held} rows held: the band is not exercised");
    lead_ins_match(&est, &readings, &whole, 0..readings.len(), 40);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn a_replay_in_chunks_gives_the_rows_of_the_whole(
        runs in prop::collection::vec(
            (0usize..3, 0u8..64, 1usize..600, -50.0f64..600.0, -50.0f64..600.0),
            1..8,
        ),
        cut in 0usize..4000,
    ) {
        let est = estimator();
        // Runs of readings: volumes that stand or step (per actuator), forces
        // from free to pressed; noise only on the pressures' last bits.
        let mut readings = Vec::new();
        let mut volume = [500.0; 6];
        // Actuator 1's force apart: it lets go where the others hold, after
        // rows that learnt the preloads.
        for (k, &(kind, movers, len, force, lone)) in runs.iter().enumerate() {
            for j in 0..len {
                for (i, v) in volume.iter_mut().enumerate() {
                    if movers & (1 << i) != 0 && (kind == 0 || j == 0) {
                        *v += if k % 2 == 0 { 0.25 } else { -0.25 };
                    }
                }
                let mut forces = [force; 6];
                forces[0] = lone;
                let mut r = reading_for(&est, 500.0, &forces);
                for (i, &v) in volume.iter().enumerate() {
                    r.volumes_ul[i] = v;
                    if kind != 2 {
                        r.pressures_kpa[i] += 1e-6 * ((j * 7 + i) % 5) as f64;
                    }
                }
                readings.push(r);
            }
        }
        let whole = replay(&est, &readings);
        let cut = cut.min(readings.len());
        let lead = cut.saturating_sub(LEAD_IN);
        let chunk = replay(&est, &readings[lead..]);
        for (row, (a, b)) in whole[cut..].iter().zip(&chunk[cut - lead..]).enumerate() {
            prop_assert_eq!(format!("{a:?}"), format!("{b:?}"), "row {} after the cut", row);
        }
        // The lead-in taken whole, the step run only where the window keeps it.
        let mut history = History::default();
        history.lead_in(&est, &Settings::default(), &readings[lead..cut], &[]);
        for (row, (a, r)) in whole[cut..].iter().zip(&readings[cut..]).enumerate() {
            let b = history.step(&est, &Settings::default(), r, 0);
            prop_assert_eq!(format!("{a:?}"), format!("{b:?}"), "row {} after a lead-in", row);
        }
    }
}

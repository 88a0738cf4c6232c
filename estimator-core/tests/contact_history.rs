//! Contact with its history (`estimator_core::contact`): a force that dips
//! into the band below the threshold stays in contact for at most
//! `HOLD_READINGS` readings, with the filter on only; below the band, or
//! with nothing above the threshold to hold, it is out at once; and the
//! decision depends on the last `HOLD_READINGS` + 1 readings alone.

mod common;

use common::{paper_calibration, reading_for};
use estimator_core::{
    Estimator, History, Settings,
    contact::{BAND_Z, HOLD_READINGS},
    error_model::errors_at,
};

const VOLUME_UL: f64 = 500.0;
const PRESSED_MN: f64 = 400.0;

fn estimator() -> Estimator<f64> {
    Estimator::new(paper_calibration()).unwrap()
}

/// Actuator 1's contact threshold (its noise floor) and band depth (mN).
fn threshold_and_band(est: &Estimator<f64>) -> (f64, f64) {
    let a = &est.calibration().actuators[0];
    let e = errors_at(&a.error_model, VOLUME_UL).unwrap();
    let white_mn = a.transmission_mn_per_kpa.eval(VOLUME_UL) * e.noise_kpa2.sqrt();
    (a.noise_floor_mn, BAND_Z * white_mn)
}

/// All pressed, actuator 1 at `f1_mn`.
fn forces(f1_mn: f64) -> [f64; 6] {
    let mut f = [PRESSED_MN; 6];
    f[0] = f1_mn;
    f
}

fn off() -> Settings<f64> {
    Settings {
        filter: false,
        ..Settings::default()
    }
}

#[test]
fn a_force_in_the_band_keeps_the_contact_above_it_for_at_most_the_hold() {
    let est = estimator();
    let (threshold, band) = threshold_and_band(&est);
    assert!(band > 1.0 && band < threshold, "a band below the threshold");
    let settings = Settings::default();
    let pressed = reading_for(&est, VOLUME_UL, &forces(PRESSED_MN));
    let in_band_mn = threshold - 0.5 * band;
    let dipped = reading_for(&est, VOLUME_UL, &forces(in_band_mn));
    let (mut on, mut rule) = (History::default(), History::default());
    assert_eq!(on.step(&est, &settings, &pressed, 0).contact, 0b11_1111);
    rule.step(&est, &off(), &pressed, 0);
    for r in 1..=u32::from(HOLD_READINGS) {
        let e = on.step(&est, &settings, &dipped, 0);
        assert_eq!(e.contact, 0b11_1111, "reading {r} in the band: held");
        assert!((e.forces_mn[0] - in_band_mn).abs() < 1e-6, "its own force");
        // Filter off, the rule alone: out, its force 0.
        let r = rule.step(&est, &off(), &dipped, 0);
        assert_eq!(r.contact, 0b11_1110);
        assert_eq!(r.forces_mn[0], 0.0);
        // Either decision's variance counts the other: the same spread.
        assert_eq!(e.wrench_sd, r.wrench_sd);
    }
    let e = on.step(&est, &settings, &dipped, 0);
    assert_eq!(e.contact, 0b11_1110, "held no longer than the hold");
}

#[test]
fn below_the_band_or_with_nothing_above_to_hold_the_rule_decides() {
    let est = estimator();
    let (threshold, band) = threshold_and_band(&est);
    let settings = Settings::default();
    let pressed = reading_for(&est, VOLUME_UL, &forces(PRESSED_MN));
    let below = reading_for(&est, VOLUME_UL, &forces(threshold - 1.5 * band));
    let dipped = reading_for(&est, VOLUME_UL, &forces(threshold - 0.5 * band));
    let mut history = History::default();
    history.step(&est, &settings, &pressed, 0);
    let e = history.step(&est, &settings, &below, 0);
    assert_eq!(e.contact, 0b11_1110, "below the band: out at once");
    // Once clearly out, a force back in the band is not a contact.
    let e = history.step(&est, &settings, &dipped, 0);
    assert_eq!(e.contact, 0b11_1110, "nothing above the threshold to hold");
    let e = History::default().step(&est, &settings, &dipped, 0);
    assert_eq!(e.contact, 0b11_1110, "no history: the rule");
}

#[test]
fn the_decision_depends_on_the_last_hold_plus_one_readings_only() {
    let est = estimator();
    let (threshold, band) = threshold_and_band(&est);
    let settings = Settings::default();
    // Actuator 1's force: a few readings above the threshold, then runs
    // in the band as long as the hold and longer, now and then below it.
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut uniform = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let hold = f64::from(HOLD_READINGS);
    let mut f_mn = Vec::new();
    while f_mn.len() < 600 {
        let above = 1 + (3.0 * uniform()) as usize;
        f_mn.extend((0..above).map(|_| threshold + band * uniform()));
        let run = (hold * (0.8 + 0.5 * uniform())) as usize;
        f_mn.extend((0..run).map(|_| threshold - band * uniform()));
        if uniform() < 0.3 {
            f_mn.push(threshold - band * (1.0 + uniform()));
        }
    }
    let readings: Vec<_> = f_mn
        .iter()
        .map(|&f| reading_for(&est, VOLUME_UL, &forces(f)))
        .collect();
    let mut whole = History::default();
    let decided: Vec<u8> = readings
        .iter()
        .map(|r| whole.step(&est, &settings, r, 0).contact)
        .collect();
    let held = decided
        .iter()
        .zip(&readings)
        .filter(|(c, r)| {
            let rule = History::default().step(&est, &off(), r, 0).contact;
            **c != rule
        })
        .count();
    assert!(held > 20, "the history decides some: {held}");
    let window = usize::from(HOLD_READINGS) + 1;
    for t in window..readings.len() {
        let mut fresh = History::default();
        let mut last = 0;
        for r in &readings[t + 1 - window..=t] {
            last = fresh.step(&est, &settings, r, 0).contact;
        }
        assert_eq!(last, decided[t], "reading {t}");
    }
}

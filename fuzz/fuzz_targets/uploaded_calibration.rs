//! The device's decoding and validation of an uploaded calibration
//! (`firmware::device::load_calibration`): any blob is refused or gives an
//! estimator for the rig, which then steps any reading without panicking.
#![no_main]

use estimator_core::{Calibration, History, MAX_ACTUATORS, Reading, Settings};
use firmware::device::load_calibration;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&n, blob)) = data.split_first() else {
        return;
    };
    let n = usize::from(n) % MAX_ACTUATORS + 1;
    let (mut staging, mut slot) = (Calibration::empty([f32::NAN; 2]), None);
    if load_calibration(blob, n, &mut staging, &mut slot).is_err() {
        assert!(slot.is_none(), "a refused calibration leaves no estimator");
        return;
    }
    let Some(mut estimator) = slot else {
        panic!("an accepted calibration gives an estimator");
    };
    assert_eq!(estimator.len(), n);
    let settings = Settings::default();
    let readings = [
        Reading::default(),
        Reading {
            volumes_ul: [0.0; MAX_ACTUATORS],
            pressures_kpa: [101.3; MAX_ACTUATORS],
        },
        Reading {
            volumes_ul: [500.0; MAX_ACTUATORS],
            pressures_kpa: [140.0; MAX_ACTUATORS],
        },
    ];
    // As the device steps: with its history (motion, plausibility, preloads).
    let mut history = History::default();
    for reading in &readings {
        let e = history.step(&estimator, &settings, reading, 0);
        assert!(
            e.tip_mm.is_finite() || e.alarm,
            "an unknown tip raises the alarm"
        );
    }
    estimator.set_ambient_kpa(&[101.0; MAX_ACTUATORS]);
    let _ = history.step(&estimator, &settings, &readings[2], 0);
});

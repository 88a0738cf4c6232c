//! The step over its whole input space (issue 11): any calibration that
//! passes validation (any geometry, any curves of up to 17 knots, any
//! magnitudes, any ranges),
//! any settings that pass validation, any reading (every `f32` and `f64`
//! bit pattern: NaN, infinities, subnormals, the extremes), and the
//! plausibility checks and the latch after it, as the device runs them.
//! Never a panic; every value that is not finite is flagged; whenever a
//! flag says the estimate cannot be trusted, the alarm is raised, and the
//! latch raises the device's alarm with it.

use estimator_core::{
    Actuator, AlarmLatch, Calibration, Curve, Estimate, Estimator, History, MAX_ACTUATORS, Reading,
    Real, Settings, calibration::CALIBRATION_VERSION, error_model::ErrorLevel,
};
use proptest::prelude::*;

/// Any `f64`: every bit pattern now and then, the values that break
/// arithmetic often, and plausible magnitudes mostly.
fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        2 => any::<u64>().prop_map(f64::from_bits),
        1 => prop::sample::select(vec![
            f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::MAX, f64::MIN,
            f64::MIN_POSITIVE, -0.0, 0.0, 1e-300, 3.4e38, -3.4e38, 1e39,
        ]),
        4 => -1e4f64..1e4,
    ]
}

/// Any finite `f64`, of any magnitude.
fn finite() -> impl Strategy<Value = f64> + Clone {
    prop_oneof![
        1 => any::<u64>().prop_map(f64::from_bits).prop_filter("finite", |x| x.is_finite()),
        3 => -1e3f64..1e3,
    ]
}

/// Any positive finite `f64`, of any magnitude.
fn positive() -> impl Strategy<Value = f64> + Clone {
    finite()
        .prop_map(f64::abs)
        .prop_filter("positive", |x| *x > 0.0)
}

/// Any curve that validates: 1 to 17 increasing knots over `start..`, values
/// from `value`, slopes up to `steep` times a value per knot gap either way.
fn curve(
    value: impl Strategy<Value = f64> + Clone,
    steep: f64,
) -> impl Strategy<Value = Curve<f64>> {
    (1usize..=17)
        .prop_flat_map(move |n| {
            (
                prop::collection::vec(0.001f64..400.0, n),
                -100.0f64..800.0,
                prop::collection::vec(value.clone(), n),
                prop::collection::vec(-1.0f64..1.0, n),
            )
        })
        .prop_map(move |(gaps, start, values, shares)| {
            let mut x = start;
            let knots: Vec<f64> = gaps
                .iter()
                .map(|g| {
                    x += g;
                    x
                })
                .collect();
            let slopes = values
                .iter()
                .zip(&shares)
                .zip(&gaps)
                .map(|((v, s), g)| steep * s * v / g);
            Curve {
                knots: knots.into_iter().collect(),
                values: values.iter().copied().collect(),
                slopes: slopes.collect(),
            }
        })
}

fn actuator() -> impl Strategy<Value = Actuator<f64>> {
    (
        (finite(), finite(), positive()),
        (1e-3f64..5000.0, 0.0f64..1.0, 0.0f64..1.0),
        prop_oneof![Just(0.0), positive()],
        (
            curve(finite(), 3.0),
            curve(positive(), 1.0),
            curve(positive(), 1.0),
        ),
        prop::option::of(error_level()),
    )
        .prop_map(
            |((phi_deg, z_mm, ambient_kpa), (max, a, b), noise_floor_mn, (p, t, k), errors)| {
                Actuator {
                    phi_deg,
                    z_mm,
                    ambient_kpa,
                    max_volume_ul: max,
                    volume_range_ul: [max * a.min(b), max * a.max(b)],
                    noise_floor_mn,
                    p_int_gauge_kpa: p,
                    transmission_mn_per_kpa: t,
                    stiffness_n_per_mm: k,
                    // With an error model most of the time: the bound is then
                    // computed; without, it is refused (`no_error_model`).
                    error_model: errors
                        .map(|level| ErrorLevel {
                            volume_ul: max * 0.5 * (a + b),
                            ..level
                        })
                        .into_iter()
                        .collect(),
                    hysteresis: Default::default(),
                }
            },
        )
}

/// One level of an error model, its volume set by the actuator.
fn error_level() -> impl Strategy<Value = ErrorLevel<f64>> {
    (
        (0.0f64..2.0, -2.0f64..2.0, 0.0f64..2.0),
        (0.0f64..50.0, 0.0f64..20.0, 0.0f64..0.5, 0.0f64..1.0),
    )
        .prop_map(
            |((noise, offset, hysteresis), (force, a_sd, k_sd, shared))| ErrorLevel {
                volume_ul: 0.0,
                pressure_noise_kpa: noise,
                p_int_residual_kpa: offset,
                hysteresis_kpa: hysteresis,
                force_residual_mn: force,
                transmission_sd_mn_per_kpa: a_sd,
                stiffness_sd_n_per_mm: k_sd,
                shared_offset_kpa: shared,
            },
        )
}

/// Any calibration of 4 to 8 actuators (fewer cannot have rank 4) that
/// the estimator accepts; the few random ones it refuses are skipped.
fn estimator() -> impl Strategy<Value = Estimator<f64>> {
    (
        prop::collection::vec(actuator(), 4..=MAX_ACTUATORS),
        (finite(), positive()),
    )
        .prop_filter_map("a valid calibration", |(actuators, (lo, span))| {
            let calibration = Calibration {
                version: CALIBRATION_VERSION,
                id: 1,
                sensor_range_kpa: [lo, lo + span],
                actuators: actuators.into_iter().collect(),
            };
            Estimator::new(calibration).ok()
        })
}

/// Any settings that validate.
fn settings() -> impl Strategy<Value = Settings<f64>> {
    (
        prop::option::of(0.0f64..1e6),
        0.0f64..1e3,
        1e-6f64..1e3,
        0.0f64..1.0,
        0.0f64..10.0,
    )
        .prop_map(|(threshold, lever, radius, margin_share, z)| Settings {
            contact_threshold_mn: threshold,
            lever_mm: lever,
            admissible_radius_mm: radius,
            clear_margin_mm: radius * margin_share * 0.999,
            alarm_z: z,
            filter: true,
        })
}

/// One reading slot: anything, or a value within `[lo, lo + span]` (the
/// characterised volumes, the sensor's range) most of the time, so that
/// trusted estimates are as common as flagged ones.
fn slot(lo: f64, span: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        1 => wild(),
        15 => (0.0f64..=1.0).prop_map(move |u| lo + span * u),
    ]
}

/// Any calibration, and readings of it.
fn case() -> impl Strategy<Value = (Estimator<f64>, Vec<Reading<f64>>)> {
    estimator().prop_flat_map(|estimator| {
        let calibration = estimator.calibration();
        let [pmin, pmax] = calibration.sensor_range_kpa;
        let slots: Vec<_> = calibration
            .actuators
            .iter()
            .flat_map(|a| {
                let [lo, hi] = a.volume_range_ul;
                [slot(lo, hi - lo).boxed(), slot(pmin, pmax - pmin).boxed()]
            })
            .collect();
        let readings = prop::collection::vec(slots, 1..24).prop_map(|samples| {
            samples
                .iter()
                .map(|values| {
                    let mut r = Reading::default();
                    for (i, pair) in values.chunks_exact(2).enumerate() {
                        r.volumes_ul[i] = pair[0];
                        r.pressures_kpa[i] = pair[1];
                    }
                    r
                })
                .collect::<Vec<_>>()
        });
        (Just(estimator), readings)
    })
}

/// The step's promises for one estimate of `n` actuators.
fn check<T: Real>(e: &Estimate<T>, n: usize, radius: T) -> Result<(), TestCaseError> {
    let values = e.forces_mn[..n]
        .iter()
        .chain([&e.wrench.fx_mn, &e.wrench.fy_mn])
        .chain([&e.wrench.tx_nmm, &e.wrench.ty_nmm])
        .chain([&e.deflection.dx_mm, &e.deflection.dy_mm])
        .chain([&e.deflection.thx_rad, &e.deflection.thy_rad, &e.tip_mm]);
    for v in values {
        prop_assert!(
            v.is_finite() || !e.status.is_empty(),
            "an unflagged non-finite value: {e:?}"
        );
    }
    prop_assert!(
        e.status.is_empty() || e.alarm,
        "flagged without the alarm: {e:?}"
    );
    prop_assert!(
        e.alarm || e.tip_mm <= radius,
        "a tip that is not known within the radius without the alarm: {e:?}"
    );
    prop_assert!(
        u32::from(e.contact) >> n == 0,
        "contact beyond the actuators: {e:?}"
    );
    prop_assert!(
        !(e.tip_bound_mm < e.tip_mm) && !(e.alarm_bound_mm < e.tip_mm),
        "a bound below the estimate: {e:?}"
    );
    prop_assert!(
        e.tip_bound_mm.is_finite() || !e.status.is_empty(),
        "an unflagged unknown bound: {e:?}"
    );
    Ok(())
}

/// `readings` through plausibility, step and latch as the device runs
/// them, in precision `T`.
fn run<T: Real>(
    estimator: &Estimator<T>,
    settings: &Settings<T>,
    readings: &[Reading<T>],
) -> Result<(), TestCaseError> {
    let n = estimator.len();
    let mut history = History::default();
    let mut latch = AlarmLatch::default();
    for r in readings {
        let e = history.step(estimator, settings, r, 0);
        check(&e, n, settings.admissible_radius_mm)?;
        let alarm = latch.update(e.alarm, e.tip_mm, settings);
        prop_assert!(
            alarm || !e.alarm,
            "the latch let an unsafe estimate through"
        );
    }
    Ok(())
}

fn cast(r: &Reading<f64>) -> Reading<f32> {
    Reading {
        volumes_ul: r.volumes_ul.map(|v| v as f32),
        pressures_kpa: r.pressures_kpa.map(|p| p as f32),
    }
}

proptest! {
    #[test]
    fn any_reading_of_any_valid_calibration_is_flagged_and_alarmed_not_a_panic(
        (estimator, readings) in case(),
        settings in settings(),
    ) {
        prop_assume!(settings.validate().is_ok());
        run(&estimator, &settings, &readings)?;
        // The device's precision: the same calibration in f32, if it holds there.
        if let Ok(estimator32) = Estimator::<f32>::new(estimator.calibration().cast()) {
            let settings32 = settings.cast::<f32>();
            prop_assume!(settings32.validate().is_ok());
            let readings32: Vec<_> = readings.iter().map(cast).collect();
            run(&estimator32, &settings32, &readings32)?;
        }
    }

    #[test]
    fn any_f32_bits_in_any_slot_are_flagged_and_alarmed(
        bits in prop::collection::vec(any::<u32>(), 2 * MAX_ACTUATORS),
        ambient in prop::collection::vec(any::<u32>(), MAX_ACTUATORS),
    ) {
        // The sample robot in the device's precision, every slot any bits,
        // and ambient replaced by any bits too (zeroing keeps only finite ones).
        let text = include_str!("../../data/sample/calibration.toml");
        let mut estimator = sample_estimator(text);
        let ambient: Vec<f32> = ambient.into_iter().map(f32::from_bits).collect();
        estimator.set_ambient_kpa(&ambient);
        let mut r = Reading::<f32>::default();
        for (i, pair) in bits.chunks_exact(2).enumerate() {
            r.volumes_ul[i] = f32::from_bits(pair[0]);
            r.pressures_kpa[i] = f32::from_bits(pair[1]);
        }
        run(&estimator, &Settings::default(), &[r, r])?;
    }
}

/// The sample calibration, in `f32`.
fn sample_estimator(text: &str) -> Estimator<f32> {
    let reference = calfile::parse(text).expect("the sample calibration");
    Estimator::new(reference.calibration().cast()).expect("the sample is valid in f32")
}

//! Fitting a calibration from characterisation data.

use estimator_core::{
    Actuator, ErrorLevel,
    fit::{FitError, InflationSample, Kind, LoadingSample, SplineFit, fit_actuator},
    hysteresis::Hysteresis,
};

/// A deterministic standard-normal-ish noise source (sum of uniforms).
struct Noise(u64);

impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        (0..12).map(|_| self.uniform()).sum::<f64>() - 6.0
    }
}

const AMBIENT: f64 = 101.2;
const VMAX: f64 = 760.0;

fn gauge(v: f64) -> f64 {
    // A saturating rise, not a polynomial.
    30.0 * (1.0 - (-v / 250.0).exp()) + 0.004 * v
}
fn a_true(v: f64) -> f64 {
    70.0 - 0.05 * v
}
fn k_true(v: f64) -> f64 {
    0.05 + 0.001 * v
}

fn sweeps(n: usize, sigma: f64, noise: &mut Noise) -> Vec<InflationSample> {
    let mut out = Vec::new();
    for _ in 0..n {
        for _ in 0..100 {
            out.push(InflationSample {
                t_s: f64::NAN,
                volume_ul: 0.0,
                pressure_kpa: AMBIENT + sigma * noise.normal(),
            });
        }
        for i in (0..=400).chain((0..400).rev()) {
            let v = VMAX * f64::from(i) / 400.0;
            out.push(InflationSample {
                t_s: f64::NAN,
                volume_ul: v,
                pressure_kpa: AMBIENT + gauge(v) + sigma * noise.normal(),
            });
        }
    }
    out
}

/// Time between loading samples (s): a level of 201 lasts 4 s.
const LOADING_DT_S: f64 = 0.02;

fn loading(levels: &[f64], noise: &mut Noise) -> Vec<LoadingSample> {
    loading_with(levels, noise, |_, _| 0.0)
}

/// Loading with `extra(noise, i)` kPa added to the `i`th pressure.
fn loading_with(
    levels: &[f64],
    noise: &mut Noise,
    extra: impl FnMut(&mut Noise, usize) -> f64,
) -> Vec<LoadingSample> {
    loading_resting(levels, 0, noise, extra)
}

/// As [`loading_with`], each level with `rest` samples without load
/// (before the tube's contact) before its pressing and as many after.
fn loading_resting(
    levels: &[f64],
    rest: usize,
    noise: &mut Noise,
    mut extra: impl FnMut(&mut Noise, usize) -> f64,
) -> Vec<LoadingSample> {
    let mut out = Vec::new();
    for &v in levels {
        let still = std::iter::repeat_n(0, rest);
        let pressing = (0..=100).chain((0..100).rev());
        for i in still.clone().chain(pressing).chain(still) {
            let c = f64::from(i) / 100.0;
            let f = k_true(v) * c * 1e3;
            let n = out.len();
            let extra = extra(noise, n);
            out.push(LoadingSample {
                t_s: n as f64 * LOADING_DT_S,
                volume_ul: v,
                pressure_kpa: AMBIENT + gauge(v) + f / a_true(v) + 0.05 * noise.normal() + extra,
                force_mn: f + 2.0 * noise.normal(),
                compression_mm: c,
            });
        }
    }
    out
}

#[test]
fn one_segment_is_the_least_squares_cubic() {
    let mut fit = SplineFit::new(1, 0.0, 10.0).unwrap();
    let c = [2.0, -1.0, 0.3, -0.02];
    let y = |x: f64| c[0] + x * (c[1] + x * (c[2] + x * c[3]));
    for i in 0..=50 {
        let x = f64::from(i) * 0.2;
        fit.add(x, y(x));
    }
    let s = fit.solve().unwrap();
    for i in 0..=20 {
        let x = f64::from(i) * 0.5;
        let e = s.eval(x).0 - y(x);
        assert!(e.abs() < 1e-7, "{e}");
    }
    let curve = s.to_curve(0.0);
    assert!((curve.eval(3.3) - y(3.3)).abs() < 1e-7);
}

#[test]
fn recovers_a_known_actuator() {
    let mut noise = Noise(1);
    let inflation = sweeps(2, 0.1, &mut noise);
    let levels = [285.0, 380.0, 475.0, 570.0, 665.0];
    let (act, report) = fit_actuator(90.0, 3.5, &inflation, &loading(&levels, &mut noise)).unwrap();
    assert_eq!(report.sweeps, 2);
    assert_eq!(report.levels.len(), 5);
    assert!(
        (act.ambient_kpa - AMBIENT).abs() < 0.03,
        "{}",
        act.ambient_kpa
    );
    assert_eq!(act.volume_range_ul, [285.0, 665.0]);
    assert_eq!(act.max_volume_ul, VMAX);
    // A saturating curve is not a cubic: the fit takes more than one segment.
    assert!(report.segments > 1, "{report:?}");
    let cv1 = report.cross_validation[0].1;
    let chosen = report
        .cross_validation
        .iter()
        .find(|c| c.0 == report.segments)
        .unwrap()
        .1;
    assert!(chosen < cv1, "{report:?}");
    for i in 0..=76 {
        let v = f64::from(i) * 10.0;
        let err = act.p_int_gauge_kpa.eval(v) - gauge(v);
        assert!(err.abs() < 0.06, "P_int at {v}: {err}");
    }
    for &v in &levels {
        let ea = act.transmission_mn_per_kpa.eval(v) / a_true(v) - 1.0;
        let ek = act.stiffness_n_per_mm.eval(v) / k_true(v) - 1.0;
        assert!(ea.abs() < 0.02 && ek.abs() < 0.01, "at {v}: a {ea}, k {ek}");
    }
    // Noise only (σ 0.1 kPa): |residual| at the 99th percentile ≈ 2.58 σ.
    assert!(
        (report.residual_q99_kpa - 0.258).abs() < 0.03,
        "{}",
        report.residual_q99_kpa
    );
    let expected_floor = report.residual_q99_kpa * a_true(285.0);
    assert!((act.noise_floor_mn / expected_floor - 1.0).abs() < 0.02);
}

#[test]
fn a_cubic_truth_keeps_the_papers_cubic() {
    let mut noise = Noise(2);
    let cubic = |v: f64| 0.06 * v - 6.0e-5 * v * v + 2.0e-8 * v * v * v;
    let mut inflation = Vec::new();
    for _ in 0..2 {
        for i in (0..=400).chain((0..400).rev()) {
            let v = VMAX * f64::from(i) / 400.0;
            inflation.push(InflationSample {
                t_s: f64::NAN,
                volume_ul: v,
                pressure_kpa: AMBIENT + cubic(v) + 0.1 * noise.normal(),
            });
        }
    }
    let (_, report) = fit_actuator(
        0.0,
        0.0,
        &inflation,
        &loading(&[300.0, 450.0, 600.0], &mut noise),
    )
    .unwrap();
    assert_eq!(report.segments, 1, "{report:?}");
}

#[test]
fn a_single_sweep_still_cross_validates() {
    let mut noise = Noise(3);
    let inflation = sweeps(1, 0.1, &mut noise);
    let levels = [300.0, 400.0, 500.0];
    let (act, report) = fit_actuator(0.0, 0.0, &inflation, &loading(&levels, &mut noise)).unwrap();
    assert_eq!(report.sweeps, 1);
    assert_eq!(report.cross_validation.len(), 8);
    assert!((act.stiffness_n_per_mm.eval(400.0) - k_true(400.0)).abs() < 0.01);
}

#[test]
fn bad_data_is_refused_with_the_reason() {
    let mut noise = Noise(4);
    let inflation = sweeps(2, 0.1, &mut noise);
    assert_eq!(
        fit_actuator(0.0, 0.0, &inflation, &[]).err(),
        Some(FitError::NoLoading)
    );
    assert_eq!(
        fit_actuator(0.0, 0.0, &inflation[..5], &loading(&[300.0], &mut noise)).err(),
        Some(FitError::NoInflation)
    );
    let mut nan = inflation.clone();
    nan[7].pressure_kpa = f64::NAN;
    assert_eq!(
        fit_actuator(0.0, 0.0, &nan, &loading(&[300.0], &mut noise)).err(),
        Some(FitError::NonFinite(7))
    );
    // No compression at a level: its stiffness cannot be measured.
    let mut flat = loading(&[300.0, 500.0, 650.0], &mut noise);
    for s in flat.iter_mut().filter(|s| s.volume_ul == 500.0) {
        s.compression_mm = 0.0;
    }
    assert_eq!(
        fit_actuator(0.0, 0.0, &inflation, &flat).err(),
        Some(FitError::DegenerateLevel { volume_ul: 500.0 })
    );
    // Force falling as the membrane is pressed: wired backwards.
    let mut backwards = loading(&[300.0, 500.0, 650.0], &mut noise);
    for s in &mut backwards {
        s.force_mn = -s.force_mn;
    }
    assert!(matches!(
        fit_actuator(0.0, 0.0, &inflation, &backwards).err(),
        Some(FitError::NonPositive {
            volume_ul: 300.0,
            ..
        })
    ));
    let many: Vec<f64> = (0..17).map(|i| 100.0 + 30.0 * f64::from(i)).collect();
    assert_eq!(
        fit_actuator(0.0, 0.0, &inflation, &loading(&many, &mut noise)).err(),
        Some(FitError::TooManyLevels)
    );
    // Two levels: nothing to hold out between them.
    assert_eq!(
        fit_actuator(0.0, 0.0, &inflation, &loading(&[300.0, 500.0], &mut noise)).err(),
        Some(FitError::TooFewLevels(2))
    );
    // Levels of 2 s: too short to hold three blocks of a second out.
    let mut short = loading(&[300.0, 500.0, 650.0], &mut noise);
    for s in &mut short {
        s.t_s *= 0.5;
    }
    assert!(matches!(
        fit_actuator(0.0, 0.0, &inflation, &short).err(),
        Some(FitError::ShortLevel {
            volume_ul: 300.0,
            ..
        })
    ));
}

/// Free sweeps that read `h` kPa high while inflating and low while deflating.
fn hysteretic_sweeps(h: f64, sigma: f64, noise: &mut Noise) -> Vec<InflationSample> {
    let mut out = Vec::new();
    for _ in 0..2 {
        let up = (0..=400).map(|i| (VMAX * f64::from(i) / 400.0, h));
        let down = (0..400).rev().map(|i| (VMAX * f64::from(i) / 400.0, -h));
        for (v, offset) in up.chain(down) {
            out.push(InflationSample {
                t_s: f64::NAN,
                volume_ul: v,
                pressure_kpa: AMBIENT + gauge(v) + offset + sigma * noise.normal(),
            });
        }
    }
    out
}

#[test]
fn the_error_model_measures_noise_hysteresis_and_the_fits() {
    let mut noise = Noise(5);
    let inflation = hysteretic_sweeps(0.3, 0.1, &mut noise);
    let levels = [285.0, 380.0, 475.0, 570.0, 665.0];
    let (act, _) = fit_actuator(90.0, 3.5, &inflation, &loading(&levels, &mut noise)).unwrap();
    let model = &act.error_model;
    assert_eq!(model.len(), 5);
    for (l, &v) in model.iter().zip(&levels) {
        assert_eq!(l.volume_ul, v);
        // The loading's pressure noise is 0.05 kPa (σ of the sum of 12 uniforms).
        assert!(
            (l.pressure_noise_kpa / 0.05 - 1.0).abs() < 0.15,
            "{}",
            l.pressure_noise_kpa
        );
        assert!(
            (l.hysteresis_kpa / 0.3 - 1.0).abs() < 0.1,
            "{}",
            l.hysteresis_kpa
        );
        // The truth is the model: what is left is sampling error.
        assert!(
            l.p_int_residual_kpa.abs() < 0.05,
            "{}",
            l.p_int_residual_kpa
        );
        assert!(l.force_residual_mn < 1.0, "{}", l.force_residual_mn);
        assert!(l.transmission_sd_mn_per_kpa < 0.02 * a_true(v));
        assert!(l.stiffness_sd_n_per_mm < 0.02 * k_true(v));
        // …and each deviation covers the fit's actual error.
        let ea = (act.transmission_mn_per_kpa.eval(v) - a_true(v)).abs();
        assert!(ea < 4.0 * l.transmission_sd_mn_per_kpa, "a at {v}: {ea}");
    }
}

#[test]
fn a_bias_of_p_int_at_rest_and_a_curved_force_show_in_the_model() {
    let mut noise = Noise(6);
    let inflation = sweeps(2, 0.1, &mut noise);
    let mut load = loading(&[300.0, 500.0, 650.0], &mut noise);
    for s in load.iter_mut() {
        if s.volume_ul == 500.0 {
            // 0.2 kPa more at rest, as a hysteresis that stays would give.
            s.pressure_kpa += 0.2;
        } else if s.volume_ul == 650.0 {
            // Force 10 % stiffer at full compression than a line allows.
            s.force_mn *= 1.0 + 0.1 * s.compression_mm * s.compression_mm;
        }
    }
    let (act, report) = fit_actuator(90.0, 3.5, &inflation, &load).unwrap();
    let at = |v: f64| act.error_model.iter().find(|l| l.volume_ul == v).unwrap();
    assert!((at(500.0).p_int_residual_kpa - 0.2).abs() < 0.05);
    assert!(at(300.0).p_int_residual_kpa.abs() < 0.05);
    let (straight, curved) = (at(300.0), at(650.0));
    // The curved force's misfit, held out, is a deviation of its pressure
    // that persists from row to row: with the offset at rest, not noise.
    let total = |l: &ErrorLevel<f64>| l.pressure_noise_kpa.hypot(l.p_int_residual_kpa);
    assert!(total(curved) > 3.0 * total(straight));
    assert!(curved.p_int_residual_kpa > 3.0 * curved.pressure_noise_kpa);
    // The level's own error of k (what interpolation adds is shared).
    let own = |v: f64| {
        report
            .levels
            .iter()
            .find(|l| l.volume_ul == v)
            .unwrap()
            .stiffness_variance
    };
    assert!(own(650.0) > 25.0 * own(300.0));
    assert!(curved.stiffness_sd_n_per_mm > 2.0 * straight.stiffness_sd_n_per_mm);
}

#[test]
fn the_transmission_is_not_flattened_by_pressure_noise() {
    // Soft levels: 1 mm of compression moves the pressure by only 3 kPa,
    // so 0.3 kPa of noise would flatten a plain least-squares slope by 11 %.
    let mut noise = Noise(7);
    let inflation = sweeps(2, 0.1, &mut noise);
    let (a, k) = (60.0, 0.18);
    let mut load = Vec::new();
    for v in [300.0, 400.0, 500.0] {
        for _ in 0..4 {
            for i in (0..=100).chain((0..100).rev()) {
                let c = f64::from(i) / 100.0;
                let f = k * c * 1e3;
                load.push(LoadingSample {
                    t_s: load.len() as f64 * LOADING_DT_S,
                    volume_ul: v,
                    pressure_kpa: AMBIENT + gauge(v) + f / a + 0.3 * noise.normal(),
                    force_mn: f + 2.0 * noise.normal(),
                    compression_mm: c,
                });
            }
        }
    }
    let (act, report) = fit_actuator(0.0, 0.0, &inflation, &load).unwrap();
    let fitted = act.transmission_mn_per_kpa.eval(400.0);
    assert!((fitted / a - 1.0).abs() < 0.04, "a {fitted}");
    let sd = act.error_model[1].transmission_sd_mn_per_kpa;
    assert!((fitted - a).abs() < 3.0 * sd, "{fitted} ± {sd}");
    assert_eq!(report.levels[1].transmission_mn_per_kpa, fitted);
}

#[test]
fn coloured_noise_is_measured_whole_and_the_factor_is_near_one_when_the_model_is_right() {
    let levels = [285.0, 380.0, 475.0, 570.0, 665.0];
    // White: the held-out model is right, so conformal scaling leaves it.
    let mut noise = Noise(9);
    let inflation = sweeps(2, 0.1, &mut noise);
    let (white, report) =
        fit_actuator(0.0, 0.0, &inflation, &loading(&levels, &mut noise)).unwrap();
    let c = report.conformal;
    assert!((0.8..1.25).contains(&c.factor), "{c:?}");
    assert!((0.9..0.99).contains(&c.expected_coverage), "{c:?}");
    // AR(1), ρ = 0.9 per sample, SD 0.2 kPa: second differences see a
    // quarter of it; the held-out blocks see it whole.
    let mut state = 0.0;
    let coloured = loading_with(&levels, &mut noise, |n, _| {
        state = 0.9 * state + (1.0f64 - 0.81).sqrt() * 0.2 * n.normal();
        state
    });
    let (act, report) = fit_actuator(0.0, 0.0, &inflation, &coloured).unwrap();
    for (l, w) in act.error_model.iter().zip(&white.error_model) {
        let total = l.pressure_noise_kpa.hypot(l.p_int_residual_kpa);
        assert!(total > 0.15 && total < 0.35, "{l:?}");
        assert!(total > 2.0 * w.pressure_noise_kpa.hypot(w.p_int_residual_kpa));
        // Only the white part is noise the filter may average: the rest
        // persists from row to row.
        assert!(l.pressure_noise_kpa < 0.5 * total, "{l:?}");
    }
    for level in &report.levels {
        assert!(level.pressure_white_kpa < 0.5 * level.pressure_noise_kpa);
    }
}

#[test]
fn more_levels_than_the_model_holds_are_thinned_keeping_the_ends() {
    let mut noise = Noise(8);
    let inflation = sweeps(2, 0.1, &mut noise);
    let levels: Vec<f64> = (0..9).map(|i| 280.0 + 50.0 * f64::from(i)).collect();
    let (act, report) = fit_actuator(0.0, 0.0, &inflation, &loading(&levels, &mut noise)).unwrap();
    assert_eq!(report.levels.len(), 9);
    let kept: Vec<f64> = act.error_model.iter().map(|l| l.volume_ul).collect();
    assert_eq!(kept.len(), estimator_core::error_model::MAX_ERROR_LEVELS);
    assert_eq!((kept[0], kept[kept.len() - 1]), (280.0, 680.0));
    assert!(kept.windows(2).all(|w| w[0] < w[1]));
}

#[test]
fn a_lingering_inflating_branch_is_the_shared_offset_and_a_loop_under_load_is_not() {
    let levels = [300.0, 450.0, 600.0];
    let inflation = hysteretic_sweeps(0.3, 0.1, &mut Noise(8));
    // Every level reached by inflating: 0.2 kPa of the upper branch stays.
    let lingering = loading_with(&levels, &mut Noise(9), |_, _| 0.2);
    let (act, report) = fit_actuator(90.0, 3.5, &inflation, &lingering).unwrap();
    for l in &act.error_model {
        // Scaled, as every offset at rest is, by the conformal factor.
        let total = l.p_int_residual_kpa.hypot(l.shared_offset_kpa);
        let factor = report.conformal.factor;
        assert!((total / factor - 0.2).abs() < 0.05, "{l:?} {factor}");
        assert!(l.shared_offset_kpa > 0.8 * total, "{l:?}");
    }
    // A loop of the pressing (up while pressed, down while released, none
    // at rest): the actuator's own, never shared.
    let up = |n: usize| n % 201 <= 100;
    let looped = loading_with(&levels, &mut Noise(9), |_, n| {
        let c = (n % 201).min(200 - n % 201) as f64 / 100.0;
        if up(n) { 0.4 * c } else { -0.4 * c }
    });
    let (act, _) = fit_actuator(90.0, 3.5, &inflation, &looped).unwrap();
    for l in &act.error_model {
        assert!(l.shared_offset_kpa < 0.02, "{l:?}");
    }
    // Without hysteresis in the sweeps, an offset at rest is the curve's
    // misfit, each actuator's own.
    let plain = sweeps(2, 0.1, &mut Noise(10));
    let (act, report) = fit_actuator(90.0, 3.5, &plain, &lingering).unwrap();
    for l in &act.error_model {
        let factor = report.conformal.factor;
        assert!(l.shared_offset_kpa < 0.03, "{l:?}");
        assert!((l.p_int_residual_kpa / factor - 0.2).abs() < 0.05, "{l:?}");
    }
}

/// Two sweeps at 76 µL/s sampled at 50 Hz whose `P_int` is on the branch
/// of `play`.
fn play_sweeps(play: &Hysteresis<f64>, noise: &mut Noise) -> Vec<InflationSample> {
    let (mut out, mut s, mut last) = (Vec::new(), 0.0, 0.0);
    for _ in 0..2 {
        for i in (0..=500).chain((0..500).rev()) {
            let v = VMAX * f64::from(i) / 500.0;
            s = play.next(s, v - last, 0.02);
            last = v;
            out.push(InflationSample {
                t_s: out.len() as f64 * 0.02,
                volume_ul: v,
                pressure_kpa: AMBIENT + gauge(v) + play.offset_kpa(s) + 0.1 * noise.normal(),
            });
        }
    }
    out
}

#[test]
fn a_relaxing_play_is_learnt_and_taken_out_of_the_loading_fit() {
    let play = Hysteresis::play(0.3, 40.0, 0.7);
    let levels = [250.0, 350.0, 450.0, 550.0, 650.0];
    // Each level inflated to just before its first sample: the upper
    // branch, relaxing while the level is held, 0.5 s without load before
    // the pressing and after (where the relaxation is told from a loop
    // under load).
    let rest = 25;
    let per_level = 201 + 2 * rest;
    let relaxing = |_: &mut Noise, n: usize| {
        let t = (n % per_level) as f64 * LOADING_DT_S;
        0.3 * (-0.7 * t).exp()
    };
    let loading = loading_resting(&levels, rest, &mut Noise(12), relaxing);
    let bias = |act: &Actuator<f64>| {
        levels
            .iter()
            .map(|&v| act.transmission_mn_per_kpa.eval(v) / a_true(v) - 1.0)
            .sum::<f64>()
            / levels.len() as f64
    };
    let (act, report) =
        fit_actuator(90.0, 3.5, &play_sweeps(&play, &mut Noise(11)), &loading).unwrap();
    assert_eq!(
        report.hysteresis.kind,
        Kind::Play,
        "{:?}",
        report.hysteresis
    );
    let model = act.hysteresis.model().unwrap();
    assert!((model.amplitude_kpa - 0.3).abs() < 0.05, "{model:?}");
    assert!((0.35..=1.41).contains(&model.relax_per_s), "{model:?}");
    // Without the model (sweeps without hysteresis) the same levels read
    // `a` high: the offset falls while the force rises and falls.
    let (plain, _) = fit_actuator(90.0, 3.5, &sweeps(2, 0.1, &mut Noise(11)), &loading).unwrap();
    assert!(plain.hysteresis.model().is_none());
    let (with, without) = (bias(&act), bias(&plain));
    assert!(without > 0.003, "{without}");
    assert!(with.abs() < 0.5 * without, "{with} vs {without}");
}

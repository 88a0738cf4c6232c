//! Fitting a calibration from characterisation data.

use estimator_core::fit::{FitError, InflationSample, LoadingSample, SplineFit, fit_actuator};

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
                volume_ul: 0.0,
                pressure_kpa: AMBIENT + sigma * noise.normal(),
            });
        }
        for i in (0..=400).chain((0..400).rev()) {
            let v = VMAX * f64::from(i) / 400.0;
            out.push(InflationSample {
                volume_ul: v,
                pressure_kpa: AMBIENT + gauge(v) + sigma * noise.normal(),
            });
        }
    }
    out
}

fn loading(levels: &[f64], noise: &mut Noise) -> Vec<LoadingSample> {
    let mut out = Vec::new();
    for &v in levels {
        for i in (0..=100).chain((0..100).rev()) {
            let c = f64::from(i) / 100.0;
            let f = k_true(v) * c * 1e3;
            out.push(LoadingSample {
                volume_ul: v,
                pressure_kpa: AMBIENT + gauge(v) + f / a_true(v) + 0.05 * noise.normal(),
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
                volume_ul: v,
                pressure_kpa: AMBIENT + cubic(v) + 0.1 * noise.normal(),
            });
        }
    }
    let (_, report) =
        fit_actuator(0.0, 0.0, &inflation, &loading(&[300.0, 600.0], &mut noise)).unwrap();
    assert_eq!(report.segments, 1, "{report:?}");
}

#[test]
fn a_single_sweep_still_cross_validates() {
    let mut noise = Noise(3);
    let inflation = sweeps(1, 0.1, &mut noise);
    let (act, report) = fit_actuator(0.0, 0.0, &inflation, &loading(&[400.0], &mut noise)).unwrap();
    assert_eq!(report.sweeps, 1);
    assert_eq!(report.cross_validation.len(), 8);
    // One level: a and k are constants.
    assert_eq!(act.transmission_mn_per_kpa.knots.len(), 1);
    assert!((act.stiffness_n_per_mm.eval(100.0) - k_true(400.0)).abs() < 0.01);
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
    let mut flat = loading(&[300.0, 500.0], &mut noise);
    for s in flat.iter_mut().filter(|s| s.volume_ul == 500.0) {
        s.compression_mm = 0.0;
    }
    assert_eq!(
        fit_actuator(0.0, 0.0, &inflation, &flat).err(),
        Some(FitError::DegenerateLevel { volume_ul: 500.0 })
    );
    // Force falling as the membrane is pressed: wired backwards.
    let mut backwards = loading(&[300.0], &mut noise);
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
}

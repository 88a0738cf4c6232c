//! End to end on the sample recording: the project's calibration against an
//! oracle (the true functions from `truth.json`) and the paper's method done
//! plainly, on every trial and quantity (issue 2).

use std::{collections::BTreeMap, io::Read, path::Path};

use estimator_core::{
    Actuator, Calibration, Curve,
    calibration::{CALIBRATION_VERSION, MPRLS0025PA_RANGE_KPA},
    fit::SplineFit,
    geometry::{PAPER_PHI_DEG, PAPER_Z_MM},
};
use otosense::{
    cmd::{calibrate, estimate::Zero},
    table::Table,
};
use serde_json::Value;
use system_tests::{TRIALS, estimate_and_evaluate, sample};

/// A least-squares spline with the most segments the model allows through
/// tabulated points: the oracle's stand-in for a true function.
fn through(xs: &[f64], ys: &[f64]) -> Curve<f64> {
    let (lo, hi) = (xs[0], xs[xs.len() - 1]);
    let mut fit = SplineFit::new(estimator_core::curve::MAX_SEGMENTS, lo, hi).unwrap();
    for (&x, &y) in xs.iter().zip(ys) {
        fit.add(x, y);
    }
    fit.solve().unwrap().to_curve(0.0)
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// The true functions, with the project's noise floors (the threshold is a
/// decision rule, not a property of the robot, so both use the same one).
fn oracle(project: &Calibration<f64>) -> Calibration<f64> {
    let mut text = String::new();
    flate2::read::GzDecoder::new(std::fs::File::open(sample("truth.json.gz")).unwrap())
        .read_to_string(&mut text)
        .unwrap();
    let truth: Value = serde_json::from_str(&text).unwrap();
    let frac = numbers(&truth["valid_volume_fraction"]);
    let actuators = truth["actuators"].as_array().unwrap();
    Calibration {
        version: CALIBRATION_VERSION,
        id: 1,
        sensor_range_kpa: MPRLS0025PA_RANGE_KPA,
        actuators: actuators
            .iter()
            .zip(&project.actuators)
            .enumerate()
            .map(|(i, (a, ours))| {
                let v = numbers(&a["volume_ul"]);
                let vmax = a["vmax_ul"].as_f64().unwrap();
                Actuator {
                    phi_deg: PAPER_PHI_DEG[i],
                    z_mm: PAPER_Z_MM[i],
                    ambient_kpa: a["ambient_kpa"].as_f64().unwrap(),
                    max_volume_ul: vmax,
                    volume_range_ul: [frac[0] * vmax, frac[1] * vmax],
                    noise_floor_mn: ours.noise_floor_mn,
                    p_int_gauge_kpa: through(&v, &numbers(&a["p_int_gauge_kpa"])),
                    transmission_mn_per_kpa: through(&v, &numbers(&a["transmission_mn_per_kpa"])),
                    stiffness_n_per_mm: through(&v, &numbers(&a["stiffness_n_per_mm"])),
                    error_model: ours.error_model.clone(),
                    hysteresis: ours.hysteresis,
                }
            })
            .collect(),
    }
}

/// `y = c0 + c1 x + c2 x²` on `[x0, x1]`, exactly, as a two-knot curve.
fn quadratic(c: [f64; 3], x0: f64, x1: f64) -> Curve<f64> {
    let y = |x: f64| c[0] + c[1] * x + c[2] * x * x;
    let m = |x: f64| c[1] + 2.0 * c[2] * x;
    Curve {
        knots: [x0, x1].into_iter().collect(),
        values: [y(x0), y(x1)].into_iter().collect(),
        slopes: [m(x0), m(x1)].into_iter().collect(),
    }
}

/// Least-squares quadratic through points.
fn polyfit2(x: &[f64], y: &[f64]) -> [f64; 3] {
    let mut a = nalgebra::Matrix3::<f64>::zeros();
    let mut b = nalgebra::Vector3::<f64>::zeros();
    for (&xi, &yi) in x.iter().zip(y) {
        let p = nalgebra::Vector3::new(1.0, xi, xi * xi);
        a += p * p.transpose();
        b += p * yi;
    }
    let c = a.lu().solve(&b).unwrap();
    [c[0], c[1], c[2]]
}

/// The paper's method done plainly: a cubic `P_int` over all sweep samples;
/// per level, `a` the slope through the origin of force against `P − P_int`
/// and `k` that of force against compression; `a`, `k` quadratic across levels.
fn plain() -> Calibration<f64> {
    let inflation = Table::read(&sample("inflation.csv.gz")).unwrap();
    let loading = Table::read(&sample("loading.csv.gz")).unwrap();
    let col = |t: &Table, n: &str| t.header.require(n).unwrap();
    let mut actuators = heapless::Vec::new();
    for act in 1..=6usize {
        let (ia, iv, ip) = (
            col(&inflation, "actuator"),
            col(&inflation, "volume_ul"),
            col(&inflation, "pressure_kpa"),
        );
        let rows: Vec<(f64, f64)> = (0..inflation.len())
            .filter(|&r| inflation.number(r, ia).unwrap() == act as f64)
            .map(|r| {
                (
                    inflation.number(r, iv).unwrap(),
                    inflation.number(r, ip).unwrap(),
                )
            })
            .collect();
        let vmax = rows.iter().map(|r| r.0).fold(0.0, f64::max);
        let mut fit = SplineFit::new(1, 0.0, vmax).unwrap();
        rows.iter().for_each(|&(v, p)| fit.add(v, p));
        let cubic = fit.solve().unwrap();
        let ambient = cubic.eval(0.0).0;
        let p_int = |v: f64| cubic.eval(v).0;

        let (la, lv, lp, lf, lc) = (
            col(&loading, "actuator"),
            col(&loading, "volume_ul"),
            col(&loading, "pressure_kpa"),
            col(&loading, "force_mn"),
            col(&loading, "compression_mm"),
        );
        let mut levels: BTreeMap<u64, [f64; 4]> = BTreeMap::new();
        for r in (0..loading.len()).filter(|&r| loading.number(r, la).unwrap() == act as f64) {
            let v = loading.number(r, lv).unwrap();
            let pe = loading.number(r, lp).unwrap() - p_int(v);
            let (f, c) = (
                loading.number(r, lf).unwrap(),
                loading.number(r, lc).unwrap(),
            );
            let s = levels.entry(v.to_bits()).or_default();
            *s = [
                s[0] + pe * f,
                s[1] + pe * pe,
                s[2] + c * f * 1e-3,
                s[3] + c * c,
            ];
        }
        let v: Vec<f64> = levels.keys().map(|&k| f64::from_bits(k)).collect();
        let a: Vec<f64> = levels.values().map(|s| s[0] / s[1]).collect();
        let k: Vec<f64> = levels.values().map(|s| s[2] / s[3]).collect();
        let gauge = cubic.to_curve(-ambient);
        let _ = actuators.push(Actuator {
            phi_deg: PAPER_PHI_DEG[act - 1],
            z_mm: PAPER_Z_MM[act - 1],
            ambient_kpa: ambient,
            max_volume_ul: vmax,
            volume_range_ul: [v[0], v[v.len() - 1]],
            noise_floor_mn: 0.0,
            p_int_gauge_kpa: gauge,
            transmission_mn_per_kpa: quadratic(polyfit2(&v, &a), 0.0, vmax),
            stiffness_n_per_mm: quadratic(polyfit2(&v, &k), 0.0, vmax),
            // The paper has no error model.
            error_model: heapless::Vec::new(),
            hysteresis: Default::default(),
        });
    }
    Calibration {
        version: CALIBRATION_VERSION,
        id: 2,
        sensor_range_kpa: MPRLS0025PA_RANGE_KPA,
        actuators,
    }
}

fn write(dir: &Path, name: &str, c: &Calibration<f64>) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, calfile::to_toml(c).unwrap()).unwrap();
    calfile::parse(&std::fs::read_to_string(&path).unwrap())
        .expect("baseline calibration is valid");
    path
}

#[test]
fn at_least_as_good_as_the_paper_and_within_three_times_the_oracle() {
    let dir = tempfile::tempdir().unwrap();
    let ours_path = dir.path().join("ours.toml");
    let (ours, _) = calibrate::run(
        &sample("inflation.csv.gz"),
        &sample("loading.csv.gz"),
        None,
        &ours_path,
    )
    .unwrap();
    let oracle_path = write(dir.path(), "oracle.toml", &oracle(&ours));
    let plain_path = write(dir.path(), "plain.toml", &plain());

    // Per trial kind and quantity: mean over the kind's trials of the MAE.
    let mut table: BTreeMap<(String, String), [f64; 3]> = BTreeMap::new();
    for trial in TRIALS {
        let kind = trial.split('_').next().unwrap().to_string();
        let runs = [
            estimate_and_evaluate(dir.path(), &oracle_path, trial, None, Zero::Auto),
            estimate_and_evaluate(dir.path(), &ours_path, trial, None, Zero::Auto),
            estimate_and_evaluate(dir.path(), &plain_path, trial, Some(0.0), Zero::Off),
        ];
        if kind == "contact" {
            let acc = runs[1].contact_accuracy.unwrap();
            println!(
                "{trial}: contact accuracy {:.2} % (plain {:.2} %)",
                acc * 100.0,
                runs[2].contact_accuracy.unwrap() * 100.0
            );
            assert!(acc >= 0.97, "{trial}: contact accuracy {acc}");
        }
        for q in runs[1].quantities.keys() {
            let n = TRIALS
                .iter()
                .filter(|t| t.starts_with(kind.as_str()))
                .count() as f64;
            let entry = table.entry((kind.clone(), q.clone())).or_default();
            for (slot, run) in entry.iter_mut().zip(&runs) {
                *slot += run.quantities[q].mae / n;
            }
        }
    }
    println!(
        "{:<8} {:<8} {:>10} {:>10} {:>10} {:>8} {:>8}",
        "trials", "quantity", "oracle", "project", "plain", "/oracle", "/plain"
    );
    let mut failures = Vec::new();
    for ((kind, q), [oracle, ours, plain]) in &table {
        println!(
            "{kind:<8} {q:<8} {oracle:>10.4} {ours:>10.4} {plain:>10.4} {:>8.2} {:>8.2}",
            ours / oracle,
            ours / plain
        );
        if ours > plain || *ours > 3.0 * oracle {
            failures.push(format!(
                "{kind} {q}: oracle {oracle:.4}, ours {ours:.4}, plain {plain:.4}"
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn ambient_zeroing_cancels_pressure_drift() {
    let dir = tempfile::tempdir().unwrap();
    let cal = sample("calibration.toml");
    let force_error = |e: &otosense::cmd::evaluate::Evaluation| {
        (1..=6)
            .map(|i| e.quantities[&format!("f{i}_mn")].mae)
            .sum::<f64>()
            / 6.0
    };
    let clean = force_error(&estimate_and_evaluate(
        dir.path(),
        &cal,
        "contact_d1.0",
        None,
        Zero::Auto,
    ));
    let zeroed = force_error(&estimate_and_evaluate(
        dir.path(),
        &cal,
        "drift_d1.0",
        None,
        Zero::Auto,
    ));
    let raw = force_error(&estimate_and_evaluate(
        dir.path(),
        &cal,
        "drift_d1.0",
        None,
        Zero::Off,
    ));
    println!(
        "force MAE: contact_d1.0 {clean:.3} mN, drift zeroed {zeroed:.3} mN, drift unzeroed {raw:.3} mN"
    );
    assert!(
        (zeroed - clean).abs() <= 0.15 * clean,
        "{zeroed} vs {clean}"
    );
    assert!(raw > 10.0 * clean, "{raw} vs {clean}");
}

#[test]
fn the_shipped_calibration_is_what_calibrate_makes_of_the_sample() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cal.toml");
    calibrate::run(
        &sample("inflation.csv.gz"),
        &sample("loading.csv.gz"),
        None,
        &out,
    )
    .unwrap();
    assert_eq!(
        std::fs::read_to_string(out).unwrap(),
        std::fs::read_to_string(sample("calibration.toml")).unwrap(),
        "data/sample/calibration.toml is stale: regenerate it with `otosense calibrate`"
    );
}

//! Single precision on the device against the double-precision reference,
//! over every row of every sample trial (the f32/f64 decision, issue 2).

use estimator_core::{Estimate, Estimator, History, Reading, Real, Settings};
use otosense::table::Table;
use system_tests::{TRIALS, sample};

fn quantities<T: Real>(e: &Estimate<T>) -> [f64; 18] {
    let f = |i: usize| e.forces_mn[i].to_f64();
    [
        f(0),
        f(1),
        f(2),
        f(3),
        f(4),
        f(5),
        e.wrench.fx_mn.to_f64(),
        e.wrench.fy_mn.to_f64(),
        e.wrench.tx_nmm.to_f64(),
        e.wrench.ty_nmm.to_f64(),
        e.deflection.dx_mm.to_f64(),
        e.deflection.dy_mm.to_f64(),
        e.deflection.thx_rad.to_f64().to_degrees(),
        e.deflection.thy_rad.to_f64().to_degrees(),
        e.tip_mm.to_f64(),
        e.tip_bound_mm.to_f64(),
        e.wrench_sd.fx_mn.to_f64(),
        e.deflection_sd.dx_mm.to_f64(),
    ]
}

const NAMES: [&str; 18] = [
    "f1_mn",
    "f2_mn",
    "f3_mn",
    "f4_mn",
    "f5_mn",
    "f6_mn",
    "fx_mn",
    "fy_mn",
    "tx_nmm",
    "ty_nmm",
    "dx_mm",
    "dy_mm",
    "thx_deg",
    "thy_deg",
    "tip_mm",
    "tip_bound_mm",
    "fx_sd_mn",
    "dx_sd_mm",
];

/// Largest tolerated |f32 − f64| per quantity: far below the sensor's own
/// noise (0.1 kPa ≈ 5 mN, the paper's 0.11 mm deflection error); a bound
/// or a deviation that of its quantity.
const TOLERANCE: [f64; 18] = [
    0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 1e-4, 1e-4, 1e-5, 1e-5, 1e-3, 1e-3, 1e-4, 1e-4,
    0.01, 1e-5,
];

#[test]
fn single_precision_matches_the_double_reference() {
    let cal =
        calfile::parse(&std::fs::read_to_string(sample("calibration.toml")).unwrap()).unwrap();
    let e64 = cal.clone();
    let e32 = Estimator::<f32>::new(cal.calibration().cast()).unwrap();
    let mut worst = [0.0f64; 18];
    let (mut rows, mut contact_flips, mut alarm_flips) = (0, 0, 0);
    for trial in TRIALS {
        let t = Table::read(&sample(&format!("{trial}.csv.gz"))).unwrap();
        let v: Vec<usize> = (1..=6)
            .map(|i| t.header.require(&format!("v{i}_ul")).unwrap())
            .collect();
        let p: Vec<usize> = (1..=6)
            .map(|i| t.header.require(&format!("p{i}_kpa")).unwrap())
            .collect();
        // Each precision keeps its own history, as the device and the host would.
        let (mut h64, mut h32) = (History::default(), History::default());
        for r in 0..t.len() {
            let mut r64 = Reading::<f64>::default();
            let mut r32 = Reading::<f32>::default();
            for i in 0..6 {
                r64.volumes_ul[i] = t.number(r, v[i]).unwrap();
                r64.pressures_kpa[i] = t.number(r, p[i]).unwrap();
                // The device reads f32 from its sensors: compare on the same input.
                r32.volumes_ul[i] = r64.volumes_ul[i] as f32;
                r32.pressures_kpa[i] = r64.pressures_kpa[i] as f32;
                r64.volumes_ul[i] = f64::from(r32.volumes_ul[i]);
                r64.pressures_kpa[i] = f64::from(r32.pressures_kpa[i]);
            }
            let (a, b) = (
                h64.step(&e64, &Settings::default(), &r64, 0),
                h32.step(&e32, &Settings::default(), &r32, 0),
            );
            assert_eq!(a.status.bits(), b.status.bits(), "{trial} row {r}");
            contact_flips += (a.contact ^ b.contact).count_ones();
            alarm_flips += u32::from(a.alarm != b.alarm);
            for ((w, x), y) in worst.iter_mut().zip(quantities(&a)).zip(quantities(&b)) {
                if x.is_finite() || y.is_finite() {
                    *w = w.max((x - y).abs());
                }
            }
            rows += 1;
        }
    }
    println!("{rows} rows; contact flips {contact_flips}, alarm flips {alarm_flips}");
    for ((name, w), tol) in NAMES.iter().zip(worst).zip(TOLERANCE) {
        println!("max |f32 - f64| {name:<8} {w:.3e} (tolerance {tol:.0e})");
        assert!(w <= tol, "{name}: {w} > {tol}");
    }
    // A flip can only happen within rounding of the threshold: allow a handful.
    assert!(
        contact_flips <= 5 && alarm_flips <= 5,
        "{contact_flips} {alarm_flips}"
    );
}

//! The error bounds: the first-order propagation against sampling, each
//! error source where it must act, light contact, and a calibration
//! without an error model.

mod common;

use common::{error_model, paper_calibration, reading_for};
use estimator_core::hysteresis::Branch;
use estimator_core::{AlarmLatch, ContactState, Estimator, Preload, Settings, Status, bound};

/// A deterministic standard normal (Box–Muller on a 64-bit LCG).
struct Normal(u64);

impl Normal {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn sample(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// The paper's robot whose only error is white pressure noise `sigma_kpa`.
fn noise_only(sigma_kpa: f64) -> Estimator<f64> {
    let mut c = paper_calibration();
    for a in c.actuators.iter_mut() {
        a.error_model = error_model(sigma_kpa);
        for l in a.error_model.iter_mut() {
            l.p_int_residual_kpa = 0.0;
            l.force_residual_mn = 0.0;
            l.transmission_sd_mn_per_kpa = 0.0;
            l.stiffness_sd_n_per_mm = 0.0;
        }
    }
    Estimator::new(c).unwrap()
}

/// Every actuator pressed, one ring more on one side: the robot tilts, the
/// tip near the admissible radius.
const TILTED: [f64; 6] = [1500.0, 900.0, 900.0, 300.0, 900.0, 900.0];
const VOLUME_UL: f64 = 600.0;

#[test]
fn the_bound_covers_95_percent_of_noisy_readings_and_the_sds_are_the_spread() {
    let sigma = 0.3;
    let est = noise_only(sigma);
    let settings = Settings {
        alarm_z: 3.0,
        ..Settings::default()
    };
    let clean = reading_for(&est, VOLUME_UL, &TILTED);
    let truth = est.step(
        &settings,
        &clean,
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert!(
        truth.tip_mm > 1.0 && truth.tip_mm < 1.45,
        "{}",
        truth.tip_mm
    );
    let mut normal = Normal(11);
    let n = 4000;
    let (mut covered, mut covered_alarm) = (0, 0);
    let (mut sum_dx, mut sum_dx2, mut sum_fx2) = (0.0, 0.0, 0.0);
    let mut sd_dx = 0.0;
    for _ in 0..n {
        let mut r = clean;
        for p in r.pressures_kpa.iter_mut().take(6) {
            *p += sigma * normal.sample();
        }
        let e = est.step(
            &settings,
            &r,
            0,
            &Branch::default(),
            &mut Preload::default(),
            &mut ContactState::default(),
        );
        assert_eq!(e.status, Status::empty());
        covered += usize::from(truth.tip_mm <= e.tip_bound_mm);
        covered_alarm += usize::from(truth.tip_mm <= e.alarm_bound_mm);
        let dx = e.deflection.dx_mm - truth.deflection.dx_mm;
        sum_dx += dx;
        sum_dx2 += dx * dx;
        sum_fx2 += (e.wrench.fx_mn - truth.wrench.fx_mn).powi(2);
        sd_dx = e.deflection_sd.dx_mm;
    }
    let coverage = covered as f64 / n as f64;
    assert!(
        (0.93..=0.97).contains(&coverage),
        "95 % bound covers {coverage}"
    );
    // z = 3: 99.87 %.
    let alarm_coverage = covered_alarm as f64 / n as f64;
    assert!(
        alarm_coverage >= 0.995,
        "alarm bound covers {alarm_coverage}"
    );
    let spread_dx = (sum_dx2 / n as f64 - (sum_dx / n as f64).powi(2)).sqrt();
    assert!(
        (spread_dx / sd_dx - 1.0).abs() < 0.05,
        "{spread_dx} vs {sd_dx}"
    );
    // In contact the force is linear in the pressure: the wrench's SD is exact.
    let spread_fx = (sum_fx2 / n as f64).sqrt();
    let sd_fx = est
        .step(
            &settings,
            &clean,
            0,
            &Branch::default(),
            &mut Preload::default(),
            &mut ContactState::default(),
        )
        .wrench_sd
        .fx_mn;
    assert!(
        (spread_fx / sd_fx - 1.0).abs() < 0.05,
        "{spread_fx} vs {sd_fx}"
    );
}

#[test]
fn the_wrench_sd_is_the_pressure_noise_through_a_and_h() {
    let sigma = 0.2;
    let est = noise_only(sigma);
    let e = est.step(
        &Settings::default(),
        &reading_for(&est, VOLUME_UL, &TILTED),
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    let mut var_fx = 0.0;
    for (a, h) in est
        .calibration()
        .actuators
        .iter()
        .zip(est.geometry().rows())
    {
        let at = a.transmission_mn_per_kpa.eval(VOLUME_UL);
        var_fx += (at * sigma * h[0]).powi(2);
    }
    assert!((e.wrench_sd.fx_mn - var_fx.sqrt()).abs() < 1e-9);
}

#[test]
fn each_error_source_widens_the_bound() {
    let settings = Settings::default();
    let on = |actuators: usize, edit: &dyn Fn(&mut estimator_core::ErrorLevel<f64>)| {
        let mut c = noise_only(0.1).calibration().clone();
        for a in c.actuators.iter_mut().take(actuators) {
            a.error_model.iter_mut().for_each(edit);
        }
        let est = Estimator::new(c).unwrap();
        est.step(
            &settings,
            &reading_for(&est, VOLUME_UL, &TILTED),
            0,
            &Branch::default(),
            &mut Preload::default(),
            &mut ContactState::default(),
        )
    };
    let bound_with = |edit: &dyn Fn(&mut estimator_core::ErrorLevel<f64>)| on(6, edit);
    let base = bound_with(&|_| {});
    let wider = [
        bound_with(&|l| l.pressure_noise_kpa = 0.2),
        on(1, &|l| l.p_int_residual_kpa = -0.1),
        bound_with(&|l| l.force_residual_mn = 5.0),
        bound_with(&|l| l.transmission_sd_mn_per_kpa = 2.0),
        bound_with(&|l| l.stiffness_sd_n_per_mm = 0.02),
    ];
    for (i, e) in wider.iter().enumerate() {
        assert!(e.tip_bound_mm > base.tip_bound_mm + 1e-6, "source {i}");
        assert_eq!(e.tip_mm, base.tip_mm, "the estimate itself is unchanged");
    }
    // The stiffness moves the deflection, not the wrench.
    let soft = &wider[4];
    assert_eq!(soft.wrench_sd, base.wrench_sd);
    assert!(soft.deflection_sd.thx_rad > base.deflection_sd.thx_rad);
    // Hysteresis while moving is not in the bound of a step.
    let moving = bound_with(&|l| l.hysteresis_kpa = 3.0);
    assert_eq!(moving.tip_bound_mm, base.tip_bound_mm);
    // An offset at rest on every actuator, each its own: independent ones.
    let common = bound_with(&|l| l.p_int_residual_kpa = -0.1);
    assert!(common.tip_bound_mm > wider[1].tip_bound_mm);
}

#[test]
fn a_shared_offset_at_rest_is_carried_as_the_one_offset_it_is() {
    let settings = Settings::default();
    let c_kpa = 0.4;
    // Only an offset at rest: shared by every actuator, or each its own.
    let with = |shared: bool| {
        let mut c = paper_calibration();
        for a in c.actuators.iter_mut() {
            a.error_model = error_model(0.0);
        }
        for l in c
            .actuators
            .iter_mut()
            .flat_map(|a| a.error_model.iter_mut())
        {
            (l.p_int_residual_kpa, l.force_residual_mn) = (0.0, 0.0);
            (l.transmission_sd_mn_per_kpa, l.stiffness_sd_n_per_mm) = (0.0, 0.0);
            if shared {
                l.shared_offset_kpa = c_kpa;
            } else {
                l.p_int_residual_kpa = c_kpa;
            }
        }
        Estimator::new(c).unwrap()
    };
    let (shared, own) = (with(true), with(false));
    let reading = reading_for(&shared, VOLUME_UL, &TILTED);
    let step = |est: &Estimator<f64>, r, moving| {
        est.step(
            &settings,
            r,
            moving,
            &Branch::default(),
            &mut Preload::default(),
            &mut ContactState::default(),
        )
    };
    let at_rest = step(&shared, &reading, 0);
    // The offset realised: every pressure `c` above its curve. The shared
    // term's deviations are exactly how far that moves the deflection.
    let mut offset = reading;
    for p in offset.pressures_kpa.iter_mut().take(6) {
        *p += c_kpa;
    }
    let moved = step(&shared, &offset, 0);
    let (d, sd) = (at_rest.deflection, at_rest.deflection_sd);
    let pairs = [
        (moved.deflection.dx_mm - d.dx_mm, sd.dx_mm),
        (moved.deflection.dy_mm - d.dy_mm, sd.dy_mm),
        (moved.deflection.thx_rad - d.thx_rad, sd.thx_rad),
        (moved.deflection.thy_rad - d.thy_rad, sd.thy_rad),
    ];
    for (k, (du, sd)) in pairs.into_iter().enumerate() {
        assert!(
            (du.abs() - sd).abs() <= 1e-9 * (1.0 + sd),
            "component {k}: {du} {sd}"
        );
    }
    let dx = moved.wrench.fx_mn - at_rest.wrench.fx_mn;
    assert!((dx.abs() - at_rest.wrench_sd.fx_mn).abs() < 1e-9);
    // It largely cancels on the paper's robot; counted as six independent
    // offsets it would not.
    let independent = step(&own, &reading, 0);
    assert_eq!(independent.tip_mm, at_rest.tip_mm);
    assert!(
        at_rest.tip_bound_mm - at_rest.tip_mm
            < 0.5 * (independent.tip_bound_mm - independent.tip_mm)
    );
    // While a touching volume moves, its branch's sign is not known: the
    // offset is each actuator's own again.
    let moving = step(&shared, &reading, 0b100);
    assert_eq!(
        moving.tip_bound_mm,
        step(&own, &reading, 0b100).tip_bound_mm
    );
}

#[test]
fn a_light_contact_below_the_threshold_widens_the_bound() {
    let est = noise_only(0.1);
    let threshold = est.calibration().actuators[0].noise_floor_mn;
    let settings = Settings::default();
    let mut forces = TILTED;
    forces[0] = -threshold;
    let free = est.step(
        &settings,
        &reading_for(&est, VOLUME_UL, &forces),
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    forces[0] = 0.8 * threshold;
    let light = est.step(
        &settings,
        &reading_for(&est, VOLUME_UL, &forces),
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    // Both read out of contact, with the same estimate...
    assert_eq!(free.contact & 1, 0);
    assert_eq!(light.contact & 1, 0);
    assert_eq!(free.tip_mm, light.tip_mm);
    // ...but under the light one, the missed force is in the bound.
    assert!(light.wrench_sd.fy_mn > 2.0 * free.wrench_sd.fy_mn);
    assert!(light.tip_bound_mm > free.tip_bound_mm);
    // Its variance is the missed force squared and the noise's.
    let raw = 25.0;
    let f = 0.8 * threshold;
    assert_eq!(bound::force_variance(false, f, raw), f * f + raw);
    // Far below zero the membrane is surely free; in contact, the noise alone.
    assert_eq!(bound::force_variance(false, -3.0 * raw.sqrt(), raw), 0.0);
    assert_eq!(bound::force_variance(true, f, raw), raw);
    // Continuous through zero.
    let (below, above) = (
        bound::force_variance(false, -1e-6, raw),
        bound::force_variance(false, 1e-6, raw),
    );
    assert!((below - above).abs() < 1e-9 && (above - raw).abs() < 1e-9);
    // Never below the exact mean square of max(0, f + e) above −2σ.
    let exact = |x: f64| {
        // E[max(0, x + Z)²] by the trapezoid rule over ±8σ.
        let (n, lo, hi) = (20_000, -8.0, 8.0);
        let dz = (hi - lo) / n as f64;
        (0..=n)
            .map(|i| {
                let z: f64 = lo + dz * i as f64;
                let w = if i == 0 || i == n { 0.5 } else { 1.0 };
                w * (x + z).max(0.0).powi(2) * (-z * z / 2.0).exp()
            })
            .sum::<f64>()
            * dz
            / (std::f64::consts::TAU).sqrt()
    };
    for x in [-1.9, -1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 4.0] {
        let got = bound::force_variance(false, x, 1.0);
        assert!(got >= exact(x) - 1e-9, "x {x}: {got} < {}", exact(x));
    }
    // Beyond, what is left out is under 1 % of σ².
    for x in [-2.0, -2.5, -4.0] {
        let got = bound::force_variance(false, x, 1.0);
        assert!(exact(x) - got < 0.01, "x {x}");
    }
}

#[test]
fn the_bound_near_zero_tip_is_the_spread_and_never_below_the_tip() {
    // Isotropic, t = 0: √σ² + z σ.
    let b = bound::tip_spread::<f64>([0.0, 0.0], [0.04, 0.0, 0.04]).bound(1.645);
    assert!((b - (0.2 + 1.645 * 0.2)).abs() < 1e-12);
    let [along, across] = bound::tip_deviations::<f64>([0.0, 0.0], [0.09, 0.0, 0.01]);
    assert!((along - 0.09).abs() < 1e-12 && (across - 0.01).abs() < 1e-12);
    // Far out, the error along t is one-sided: |t| + z σ∥.
    let b = bound::tip_spread::<f64>([3.0, 4.0], [0.01, 0.0, 0.01]).bound(2.0);
    assert!((b - (5.0 + 2.0 * 0.1)).abs() < 2e-3, "{b}");
    // NaN stays NaN.
    let nan = bound::tip_spread::<f64>([1.0, 0.0], [f64::NAN, 0.0, 0.0]);
    assert!(nan.bound(2.0).is_nan());
}

#[test]
fn without_an_error_model_the_bound_is_refused_and_the_alarm_stays_up() {
    let mut c = paper_calibration();
    c.actuators[2].error_model.clear();
    let est = Estimator::new(c).unwrap();
    let settings = Settings::default();
    let e = est.step(
        &settings,
        &reading_for(&est, VOLUME_UL, &[450.0; 6]),
        0,
        &Branch::default(),
        &mut Preload::default(),
        &mut ContactState::default(),
    );
    assert_eq!(e.status, Status::NO_ERROR_MODEL);
    assert!(
        e.tip_mm.is_finite() && e.tip_mm < 0.1,
        "the estimate stands"
    );
    assert!(e.tip_bound_mm.is_nan() && e.alarm_bound_mm.is_nan());
    assert!(e.wrench_sd.fx_mn.is_nan() && e.deflection_sd.dx_mm.is_nan());
    assert!(e.alarm);
    let mut latch = AlarmLatch::default();
    for _ in 0..1000 {
        assert!(latch.update(e.alarm, e.alarm_bound_mm, &settings));
    }
}

//! Comparing the M7's results with the host's: per quantity, the count of
//! vectors, the largest difference from the host's f32 result and from the
//! f64 reference, each against its tolerance.
//!
//! M7 against host f32: no difference at all is tolerated. Both run the same
//! IEEE-754 single-precision operations in the same order (Rust never fuses
//! a multiply and an add by itself; the M7's `vmla` rounds the product as a
//! separate multiply would), and the only functions beyond them (`sin`,
//! `cos` for `H`, `sqrt` for the tip) come from the same `libm` crate on
//! both sides: the build script's core, like the device's, has nalgebra with
//! its `libm` feature and not `std`, so the host side does not use the C
//! library's versions; `sqrt` is correctly rounded on both. NaN equals NaN
//! (its payload is the machine's own); `0` equals `-0`.
//!
//! f32 against the f64 reference (the same calibration and reading,
//! widened): what single precision costs. Each tolerance is 1 % of what the
//! pressure sensors' own noise already puts into that quantity (σ 0.1 kPa
//! through a ≈ 50 mN/kPa: 5 mN of force; times the 3.5 mm ring offset:
//! 0.0175 N·mm of torque; through k ≈ 0.5 N/mm: 0.01 mm; through the
//! rotational stiffness k r² ≈ 6 N·mm/rad: 3e-3 rad; at the 12.5 mm lever:
//! 0.05 mm of tip), so running in f32 loses nothing that matters. A
//! standard deviation or a bound takes the tolerance of its quantity.

use crate::{say::say, vectors::Outcome};

/// A compared quantity's name, how to read it, and its tolerances.
struct Spec {
    name: &'static str,
    value: fn(&Outcome<f64>, usize) -> f64,
    /// How many values a vector has (8 for the forces, 1 otherwise).
    len: usize,
    /// Largest tolerated |f32 − f64 reference|.
    reference_tolerance: f64,
}

const fn spec(name: &'static str, value: fn(&Outcome<f64>, usize) -> f64, tol: f64) -> Spec {
    Spec {
        name,
        value,
        len: 1,
        reference_tolerance: tol,
    }
}

const SPECS: [Spec; 20] = [
    Spec {
        name: "forces_mn",
        value: |o, i| o.forces_mn[i],
        len: 8,
        reference_tolerance: 0.05,
    },
    spec("fx_mn", |o, _| o.wrench[0], 0.05),
    spec("fy_mn", |o, _| o.wrench[1], 0.05),
    spec("tx_nmm", |o, _| o.wrench[2], 1.75e-4),
    spec("ty_nmm", |o, _| o.wrench[3], 1.75e-4),
    spec("dx_mm", |o, _| o.deflection[0], 1e-4),
    spec("dy_mm", |o, _| o.deflection[1], 1e-4),
    spec("thx_rad", |o, _| o.deflection[2], 3e-5),
    spec("thy_rad", |o, _| o.deflection[3], 3e-5),
    spec("tip_mm", |o, _| o.tip_mm, 5e-4),
    spec("tip_bound_mm", |o, _| o.tip_bound_mm, 5e-4),
    spec("alarm_bound_mm", |o, _| o.alarm_bound_mm, 5e-4),
    spec("fx_sd_mn", |o, _| o.wrench_sd[0], 0.05),
    spec("fy_sd_mn", |o, _| o.wrench_sd[1], 0.05),
    spec("tx_sd_nmm", |o, _| o.wrench_sd[2], 1.75e-4),
    spec("ty_sd_nmm", |o, _| o.wrench_sd[3], 1.75e-4),
    spec("dx_sd_mm", |o, _| o.deflection_sd[0], 1e-4),
    spec("dy_sd_mm", |o, _| o.deflection_sd[1], 1e-4),
    spec("thx_sd_rad", |o, _| o.deflection_sd[2], 3e-5),
    spec("thy_sd_rad", |o, _| o.deflection_sd[3], 3e-5),
];

/// Largest differences so far, per quantity.
#[derive(Clone, Copy, Default)]
struct Worst {
    host: f64,
    reference: f64,
}

/// Every comparison of the run.
pub struct Tally {
    worst: [Worst; SPECS.len()],
    vectors: u32,
    /// Vectors whose contact, alarm or status differ from the host's.
    discrete_host: u32,
    /// Vectors whose contact, alarm or status differ from the reference's.
    discrete_reference: u32,
    /// Vectors with a difference beyond tolerance, of any kind.
    pub failures: u32,
}

/// `|a − b|`; 0 for two NaNs, infinite for a NaN and a number.
fn diff(a: f64, b: f64) -> f64 {
    match (a.is_nan(), b.is_nan()) {
        (true, true) => 0.0,
        (false, false) => (a - b).abs(),
        _ => f64::INFINITY,
    }
}

fn widen(o: &Outcome<f32>) -> Outcome<f64> {
    Outcome {
        contact: o.contact,
        forces_mn: o.forces_mn.map(f64::from),
        wrench: o.wrench.map(f64::from),
        deflection: o.deflection.map(f64::from),
        tip_mm: f64::from(o.tip_mm),
        tip_bound_mm: f64::from(o.tip_bound_mm),
        alarm_bound_mm: f64::from(o.alarm_bound_mm),
        wrench_sd: o.wrench_sd.map(f64::from),
        deflection_sd: o.deflection_sd.map(f64::from),
        alarm: o.alarm,
        status: o.status,
    }
}

fn discrete(o: &Outcome<f64>) -> (u8, bool, u16) {
    (o.contact, o.alarm, o.status)
}

impl Tally {
    pub fn new() -> Self {
        Self {
            worst: [Worst::default(); SPECS.len()],
            vectors: 0,
            discrete_host: 0,
            discrete_reference: 0,
            failures: 0,
        }
    }

    /// Compares one M7 result with the host's and the reference; returns
    /// the first quantity beyond tolerance, if any.
    pub fn add(
        &mut self,
        m7: &Outcome<f32>,
        host: &Outcome<f32>,
        reference: &Outcome<f64>,
    ) -> Option<&'static str> {
        let (m7, host) = (widen(m7), widen(host));
        self.vectors += 1;
        let mut failed = None;
        if discrete(&m7) != discrete(&host) {
            self.discrete_host += 1;
            failed = Some("contact/alarm/status vs host");
        }
        let same_status = discrete(&m7) == discrete(reference);
        if !same_status {
            self.discrete_reference += 1;
            failed = failed.or(Some("contact/alarm/status vs reference"));
        }
        for (spec, worst) in SPECS.iter().zip(&mut self.worst) {
            for i in 0..spec.len {
                let m = (spec.value)(&m7, i);
                let d_host = diff(m, (spec.value)(&host, i));
                worst.host = worst.host.max(d_host);
                if d_host > 0.0 {
                    failed = failed.or(Some(spec.name));
                }
                // Values are comparable only where both decided alike.
                if same_status {
                    let d_ref = diff(m, (spec.value)(reference, i));
                    worst.reference = worst.reference.max(d_ref);
                    if d_ref > spec.reference_tolerance {
                        failed = failed.or(Some(spec.name));
                    }
                }
            }
        }
        self.failures += u32::from(failed.is_some());
        failed
    }

    /// One line per quantity: `vectors NAME COUNT host MAX TOL ref MAX TOL`.
    pub fn report(&self) {
        for (spec, worst) in SPECS.iter().zip(&self.worst) {
            say!(
                "vectors {} {} host {:e} 0 ref {:e} {:e}",
                spec.name,
                self.vectors,
                worst.host,
                worst.reference,
                spec.reference_tolerance
            );
        }
        say!(
            "vectors contact/alarm/status {} host {} 0 ref {} 0",
            self.vectors,
            self.discrete_host,
            self.discrete_reference
        );
    }
}

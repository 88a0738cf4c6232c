//! The estimate step under test, the filter after it as the device runs
//! it ([`estimator_core::filter`]): the core's own, or, built with the
//! `regression-pinv` feature for the checker's test only, the same step
//! with its deflection taken through an SVD pseudo-inverse of `K`, the kind
//! of change to the hot path that the step's instruction budget must catch.

use estimator_core::hysteresis::Branch;
use estimator_core::{ContactState, Estimate, Estimator, Filter, Preload, Reading, Settings};

/// What the step carries from one reading to the next, as the device
/// keeps it: the preloads learnt, the contact's history, the filter, and
/// the membranes' branches (which the step reads; the device's history
/// takes each reading into them before the step).
#[derive(Debug, Clone)]
pub struct Carried {
    pub preload: Preload<f32>,
    pub contact: ContactState,
    pub filter: Filter<f32>,
    pub branch: Branch<f32>,
}

impl Carried {
    /// The core's step before the filter, which takes this reading into
    /// the preloads and the contact's history.
    #[inline(always)]
    fn unfiltered(
        &mut self,
        estimator: &Estimator<f32>,
        settings: &Settings<f32>,
        reading: &Reading<f32>,
        moving: u8,
    ) -> Estimate<f32> {
        estimator.step(
            settings,
            reading,
            moving,
            &self.branch,
            &mut self.preload,
            &mut self.contact,
        )
    }
}

/// One estimate, as the device loop runs it.
#[cfg(not(feature = "regression-pinv"))]
#[inline(never)]
pub fn step(
    estimator: &Estimator<f32>,
    settings: &Settings<f32>,
    reading: &Reading<f32>,
    moving: u8,
    carried: &mut Carried,
    elapsed_us: u32,
) -> Estimate<f32> {
    let mut e = carried.unfiltered(estimator, settings, reading, moving);
    carried.filter.apply(settings, elapsed_us, &mut e);
    e
}

/// One estimate with the deliberate regression: `u = K⁺ w` by SVD.
#[cfg(feature = "regression-pinv")]
#[inline(never)]
pub fn step(
    estimator: &Estimator<f32>,
    settings: &Settings<f32>,
    reading: &Reading<f32>,
    moving: u8,
    carried: &mut Carried,
    elapsed_us: u32,
) -> Estimate<f32> {
    use estimator_core::{MAX_ACTUATORS, tip_mm};
    use nalgebra::Vector4;

    let mut e = carried.unfiltered(estimator, settings, reading, moving);
    if !e.status.is_empty() {
        carried.filter.apply(settings, elapsed_us, &mut e);
        return e;
    }
    let mut k = [0.0f32; MAX_ACTUATORS];
    for (k, (a, &v)) in k.iter_mut().zip(
        estimator
            .calibration()
            .actuators
            .iter()
            .zip(&reading.volumes_ul),
    ) {
        *k = a.stiffness_n_per_mm.eval(v);
    }
    let stiffness = estimator.geometry().stiffness(&k[..estimator.len()]);
    let w = &e.wrench;
    let w = Vector4::new(w.fx_mn * 1e-3, w.fy_mn * 1e-3, w.tx_nmm, w.ty_nmm);
    if let Ok(pinv) = stiffness.pseudo_inverse(1e-6) {
        let u = pinv * w;
        e.deflection.dx_mm = u[0];
        e.deflection.dy_mm = u[1];
        e.deflection.thx_rad = u[2];
        e.deflection.thy_rad = u[3];
        e.tip_mm = tip_mm(&u, settings.lever_mm);
    }
    carried.filter.apply(settings, elapsed_us, &mut e);
    e
}

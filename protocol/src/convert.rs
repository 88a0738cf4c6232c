//! From the core's results to the wire's frame: the one place that says
//! which estimate field travels where, for the device's stream and for the
//! host's offline estimates alike.

use estimator_core::{Estimate, Reading};

type CoreWrench = estimator_core::Wrench<f32>;
type CoreDeflection = estimator_core::Deflection<f32>;

use crate::{
    Deflection, EstimateFrame, PerActuator, Wrench,
    status::{Fault, status_word},
};

/// The first `n` values (a robot's actuators) of a core array.
pub fn per_actuator(values: &[f32], n: usize) -> PerActuator {
    values.iter().take(n).copied().collect()
}

impl EstimateFrame {
    /// The frame of one estimate of `n` actuators, from `reading`, with the
    /// device's `faults` in the status word and its latched `alarm`;
    /// sequence, time and drop count zero (the device's to set).
    pub fn of_estimate(
        reading: &Reading<f32>,
        e: &Estimate<f32>,
        n: usize,
        faults: Fault,
        alarm: bool,
    ) -> Self {
        Self {
            seq: 0,
            t_us: 0,
            volumes_ul: per_actuator(&reading.volumes_ul, n),
            pressures_kpa: per_actuator(&reading.pressures_kpa, n),
            contact: e.contact,
            forces_mn: per_actuator(&e.forces_mn, n),
            wrench: wrench(&e.wrench),
            deflection: deflection(&e.deflection),
            tip_mm: e.tip_mm,
            tip_bound_mm: e.tip_bound_mm,
            wrench_sd: wrench(&e.wrench_sd),
            deflection_sd: deflection(&e.deflection_sd),
            alarm,
            status: status_word(e.status, faults),
            frames_dropped: 0,
        }
    }
}

fn wrench(w: &CoreWrench) -> Wrench {
    Wrench {
        fx_mn: w.fx_mn,
        fy_mn: w.fy_mn,
        tx_nmm: w.tx_nmm,
        ty_nmm: w.ty_nmm,
    }
}

fn deflection(d: &CoreDeflection) -> Deflection {
    Deflection {
        dx_mm: d.dx_mm,
        dy_mm: d.dy_mm,
        thx_rad: d.thx_rad,
        thy_rad: d.thy_rad,
    }
}

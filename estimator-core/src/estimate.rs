//! The estimate step (paper eqs. 4–10 and docs/interfaces.md "The estimator"): from each
//! actuator's volume and pressure to contact, forces, wrench, deflection,
//! needle-tip deflection, their error bounds ([`crate::bound`]) and the
//! alarm on the bound. Allocation-free and panic-free on any input;
//! whatever cannot be trusted is flagged and raises the alarm.

use bitflags::bitflags;
use heapless::Vec;
use nalgebra::Vector4;
use serde::{Deserialize, Serialize};

use crate::{
    MAX_ACTUATORS, Real, Settings,
    bound::{self, ActuatorError, TIP_BOUND_Z},
    calibration::{Actuator, Calibration, CalibrationError},
    contact::{self, ContactState},
    error_model::errors_at,
    geometry::Geometry,
    hysteresis::Branch,
    ldlt::Ldlt4,
    preload::{self, Preload},
};

bitflags! {
    /// Why an estimate cannot be trusted. Any flag raises the alarm.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
    pub struct Status: u16 {
        /// A volume or pressure is missing, not finite, or outside the sensor's range.
        const SENSOR_FAULT = 1 << 0;
        /// A volume is outside the range where `a` and `k` were characterised.
        const VOLUME_OUT_OF_RANGE = 1 << 1;
        /// `K` is not positive definite or too ill-conditioned to invert.
        const ILL_CONDITIONED = 1 << 2;
        /// A result came out non-finite although every input was valid.
        const NUMERIC_FAULT = 1 << 3;
        /// The calibration has no error model (it predates them): the
        /// bounds are unknown, so the alarm cannot judge them.
        const NO_ERROR_MODEL = 1 << 4;
        /// A sensor repeats its reading to the bit: it has frozen
        /// ([`crate::plausibility`]).
        const SENSOR_STUCK = 1 << 5;
        /// An actuator reads below its free-inflation curve beyond its
        /// noise: fluid lost, air, or a sensor offset ([`crate::plausibility`]).
        const PRESSURE_IMPLAUSIBLE = 1 << 6;
        /// The actuators that surely hold the robot (in contact beyond their
        /// force's uncertainty) cannot hold it in some direction: `K` of
        /// those alone is singular or too ill-conditioned, so the robot is
        /// free to move there and no bound can be given.
        const CONTACT_LOST = 1 << 7;
    }
}

impl Status {
    /// Each flag with its name in estimate files (`status` column).
    pub const NAMES: [(Status, &'static str); 8] = [
        (Status::SENSOR_FAULT, "sensor_fault"),
        (Status::VOLUME_OUT_OF_RANGE, "volume_out_of_range"),
        (Status::ILL_CONDITIONED, "ill_conditioned"),
        (Status::NUMERIC_FAULT, "numeric_fault"),
        (Status::NO_ERROR_MODEL, "no_error_model"),
        (Status::SENSOR_STUCK, "sensor_stuck"),
        (Status::PRESSURE_IMPLAUSIBLE, "pressure_implausible"),
        (Status::CONTACT_LOST, "contact_lost"),
    ];
}

/// Largest acceptable condition bound of the scaled `K` (see
/// [`Ldlt4::condition_bound`]): in `f32` this keeps about three significant
/// digits in `u`; the paper's robot sits near 16 (the bound's minimum).
pub const MAX_CONDITION: f64 = 1e4;

/// Deviations of its force by which an actuator's force must clear the
/// contact threshold for the step to be sure it holds the robot: the
/// bound's own one-sided 95 % (the threshold, the noise floor, already
/// keeps a free membrane's noise out of contact).
pub const HOLD_Z: f64 = TIP_BOUND_Z;

/// One sample of the rig: per actuator (first `n` entries) volume and
/// absolute pressure. NaN marks a missing reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading<T: Real> {
    /// Fluid volume (µL).
    pub volumes_ul: [T; MAX_ACTUATORS],
    /// Absolute pressure (kPa).
    pub pressures_kpa: [T; MAX_ACTUATORS],
}

impl<T: Real> Default for Reading<T> {
    fn default() -> Self {
        Self {
            volumes_ul: [T::nan(); MAX_ACTUATORS],
            pressures_kpa: [T::nan(); MAX_ACTUATORS],
        }
    }
}

/// The wrench on the robot's centre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Real")]
pub struct Wrench<T: Real> {
    /// Force along x (mN).
    pub fx_mn: T,
    /// Force along y (mN).
    pub fy_mn: T,
    /// Torque about x (N·mm).
    pub tx_nmm: T,
    /// Torque about y (N·mm).
    pub ty_nmm: T,
}

/// The robot's deflection.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Real")]
pub struct Deflection<T: Real> {
    /// Translation along x (mm).
    pub dx_mm: T,
    /// Translation along y (mm).
    pub dy_mm: T,
    /// Rotation about x (rad).
    pub thx_rad: T,
    /// Rotation about y (rad).
    pub thy_rad: T,
}

/// What one step infers. NaN marks a value that could not be computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate<T: Real> {
    /// Bit `i` set: actuator `i + 1` is in contact (eq. 10 with its
    /// history, [`crate::contact`]).
    pub contact: u8,
    /// Actuator forces (mN), first `n` entries; NaN where the reading was bad.
    pub forces_mn: [T; MAX_ACTUATORS],
    /// `w = H f` (eq. 5).
    pub wrench: Wrench<T>,
    /// `u = K⁻¹ w` (eq. 9).
    pub deflection: Deflection<T>,
    /// Needle-tip deflection at the target (mm).
    pub tip_mm: T,
    /// Upper bound on the true tip deflection with 95 % probability,
    /// one-sided (mm; INTERFACES.md §5.1).
    pub tip_bound_mm: T,
    /// The same bound at the settings' `alarm_z`: what the alarm rule and
    /// its latch hold against the admissible radius (mm).
    pub alarm_bound_mm: T,
    /// Standard deviations of the wrench's components.
    pub wrench_sd: Wrench<T>,
    /// Standard deviations of the deflection's components.
    pub deflection_sd: Deflection<T>,
    /// The alarm bound beyond the admissible radius, or anything flagged
    /// in `status`.
    pub alarm: bool,
    /// Why the estimate cannot be trusted; empty when it can.
    pub status: Status,
    /// Bit `i` set where actuator `i + 1`'s volume moved lately (the
    /// step's input; the filter passes such rows through).
    pub moving: u8,
    /// What of the row's errors is white noise and what persists, where
    /// the bound is one end's ([`crate::filter`] narrows only the first).
    pub noise: Option<NoiseParts<T>>,
}

/// A row's errors split into what averages out over rows (the pressure
/// sensors' white noise) and what does not (offsets, `a`, `k`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseParts<T: Real> {
    /// Each force's white-noise variance (mN²); 0 out of contact.
    pub forces_mn2: [T; MAX_ACTUATORS],
    /// The tip vector's covariance from that noise, `[xx, xy, yy]` (mm²).
    pub tip_noise_mm2: [T; 3],
    /// The rest of the tip vector's covariance (mm²).
    pub tip_systematic_mm2: [T; 3],
}

impl<T: Real> Estimate<T> {
    /// Nothing known: every value NaN, no contact, the alarm raised.
    #[inline]
    pub fn unknown(status: Status) -> Self {
        let nan = T::nan();
        Self {
            contact: 0,
            forces_mn: [nan; MAX_ACTUATORS],
            wrench: Wrench::of([nan; 4]),
            deflection: Deflection::of([nan; 4]),
            tip_mm: nan,
            tip_bound_mm: nan,
            alarm_bound_mm: nan,
            wrench_sd: Wrench::of([nan; 4]),
            deflection_sd: Deflection::of([nan; 4]),
            alarm: true,
            status,
            moving: 0,
            noise: None,
        }
    }
}

impl<T: Real> Wrench<T> {
    /// From `[fx mN, fy mN, tx N·mm, ty N·mm]`.
    #[inline]
    pub fn of([fx_mn, fy_mn, tx_nmm, ty_nmm]: [T; 4]) -> Self {
        Self {
            fx_mn,
            fy_mn,
            tx_nmm,
            ty_nmm,
        }
    }
}

impl<T: Real> Deflection<T> {
    /// From `[dx mm, dy mm, thx rad, thy rad]`.
    #[inline]
    pub fn of([dx_mm, dy_mm, thx_rad, thy_rad]: [T; 4]) -> Self {
        Self {
            dx_mm,
            dy_mm,
            thx_rad,
            thy_rad,
        }
    }
}

/// Each actuator's calibrated ambient pressure; NaN past the last.
fn ambient_of<T: Real>(calibration: &Calibration<T>) -> [T; MAX_ACTUATORS] {
    let mut ambient_kpa = [T::nan(); MAX_ACTUATORS];
    for (slot, a) in ambient_kpa.iter_mut().zip(&calibration.actuators) {
        *slot = a.ambient_kpa;
    }
    ambient_kpa
}

/// A validated calibration, ready to estimate.
#[derive(Debug, Clone)]
pub struct Estimator<T: Real> {
    calibration: Calibration<T>,
    geometry: Geometry<T>,
    ambient_kpa: [T; MAX_ACTUATORS],
}

impl<T: Real> Estimator<T> {
    /// Validates `calibration`; only a valid one can estimate.
    pub fn new(calibration: Calibration<T>) -> Result<Self, CalibrationError> {
        let geometry = calibration.validate()?;
        Ok(Self {
            ambient_kpa: ambient_of(&calibration),
            calibration,
            geometry,
        })
    }

    /// Validates `calibration` and swaps it into `slot`'s estimator (made
    /// if there is none), leaving the estimator's old calibration (or an
    /// empty one) in `calibration`; a refused one leaves both as they were.
    /// [`Self::new`] moves the calibration, which by value passes through
    /// the stack, and a device's stack is small.
    pub fn load(
        slot: &mut Option<Self>,
        calibration: &mut Calibration<T>,
    ) -> Result<(), CalibrationError> {
        let geometry = calibration.validate()?;
        let ambient_kpa = ambient_of(calibration);
        let estimator = match slot {
            Some(estimator) => {
                estimator.geometry = geometry;
                estimator.ambient_kpa = ambient_kpa;
                estimator
            }
            None => slot.insert(Self {
                calibration: Calibration::empty(calibration.sensor_range_kpa),
                geometry,
                ambient_kpa,
            }),
        };
        core::mem::swap(&mut estimator.calibration, calibration);
        Ok(())
    }

    /// The calibration in use.
    pub fn calibration(&self) -> &Calibration<T> {
        &self.calibration
    }

    /// The actuation matrix.
    pub fn geometry(&self) -> &Geometry<T> {
        &self.geometry
    }

    /// Number of actuators.
    #[inline]
    pub fn len(&self) -> usize {
        self.geometry.len()
    }

    /// Always false: a valid calibration has actuators.
    pub fn is_empty(&self) -> bool {
        self.geometry.is_empty()
    }

    /// Actuator `i`'s force before the contact rule (eq. 4 times the force
    /// transmission, mN) at volume `v` and pressure `p`; NaN for no such actuator.
    pub fn raw_force_mn(&self, i: usize, v: T, p: T) -> T {
        match (self.calibration.actuators.get(i), self.ambient_kpa.get(i)) {
            (Some(a), Some(&ambient)) => {
                let (p_ext, transmission) = external_pressure(a, ambient, v, p);
                transmission * p_ext
            }
            _ => T::nan(),
        }
    }

    /// Replaces the ambient pressures (see [`crate::zeroing`]); non-finite
    /// entries keep the calibration's value.
    pub fn set_ambient_kpa(&mut self, ambient_kpa: &[T]) {
        for ((slot, &new), a) in self
            .ambient_kpa
            .iter_mut()
            .zip(ambient_kpa)
            .zip(&self.calibration.actuators)
        {
            *slot = if new.is_finite() { new } else { a.ambient_kpa };
        }
    }

    /// One estimate (docs/interfaces.md "The estimator") with its error
    /// bounds ("Error bounds"). `moving` has bit `i` set where actuator
    /// `i + 1`'s volume moved lately ([`crate::motion::Motion`]). `branch`
    /// holds each actuator's hysteresis branch ([`crate::hysteresis`]):
    /// with a model, while the volume moved lately the pressure's variance
    /// gains the interval's half-width (never less, while it is not one
    /// point, than the error model's hysteresis), once it is one point the
    /// model's held-out error. Without a model, the pressure has the error
    /// model's hysteresis in its variance while the volume moved lately. At
    /// rest the error model's offsets at rest hold what lingers of a branch
    /// either way (measured against the mid-curve on levels reached by
    /// inflating: the step assumes, as it does for the shared offset, that
    /// a volume at rest was last inflated). `preload` is the
    /// window of preloads learnt ([`crate::preload`]): the step takes this
    /// reading into it, and learns from it where every actuator holds.
    /// `contact` is each actuator's contact history ([`crate::contact`]):
    /// the step decides contact with it, and takes this reading into it.
    ///
    /// An actuator that has lost the lumen pushes nothing and holds
    /// nothing: the step is sure one holds when its force is above the
    /// contact threshold by more than [`HOLD_Z`] of its own deviations.
    /// Where one is not, and the preloads `p` are known, the deflection is
    /// exact whether it still holds or not: with `A` the sure ones and the
    /// preloads balanced (`H p = 0`), `K_A u = Σ_A hᵢ fᵢ + Σ_{j∉A} hⱼ pⱼ`,
    /// and the bound adds `pⱼ`'s error in place of `fⱼ`'s to the error all
    /// holding would have (what persists from the rows `p` was learnt on
    /// leaves exactly that; docs/interfaces.md "The estimator"). Where the
    /// preloads are not known, the robot is between two ends (`p_j` is
    /// somewhere between its force now and the force at which it let go):
    /// `u_A = K_A⁻¹ w`, `K_A` of the sure ones (its preload gone from the
    /// balance) and `u_B = K⁻¹ w`, `K` of all (it just let go). The
    /// deflection is then `u_B`, eq. 9 as the paper has it (a preloaded
    /// actuator that only just let go is nearest it); the bound is the
    /// wider of the two ends' (the tip on the segment between them is no
    /// longer than the longer end). Where the sure ones cannot hold the
    /// robot in some direction, [`Status::CONTACT_LOST`].
    pub fn step(
        &self,
        settings: &Settings<T>,
        reading: &Reading<T>,
        moving: u8,
        branch: &Branch<T>,
        preload: &mut Preload<T>,
        contact_state: &mut ContactState,
    ) -> Estimate<T> {
        preload.tick(moving);
        let nan = T::nan();
        let mut status = Status::empty();
        let mut contact = 0u8;
        let mut forces_mn = [nan; MAX_ACTUATORS];
        let mut noise_mn2 = [T::zero(); MAX_ACTUATORS];
        // Stiffnesses in `K` of the actuators that surely hold, and of all.
        let mut held = [T::zero(); MAX_ACTUATORS];
        let mut stiffness = [T::zero(); MAX_ACTUATORS];
        let mut held_bits = 0u8;
        // Those whose force is beyond doubt a spring's: a row to learn the
        // preloads from needs all of them.
        let mut spring_bits = 0u8;
        // Filled in order: used only when every actuator read well.
        let mut errors: Vec<ActuatorError<T>, MAX_ACTUATORS> = Vec::new();
        let [pmin, pmax] = self.calibration.sensor_range_kpa;
        let hold_z2 = T::of(HOLD_Z * HOLD_Z);
        let band_z2 = T::of(contact::BAND_Z * contact::BAND_Z);
        let since_above = contact_state.slots();
        // The shared offset at rest (bound.rs): the least shared part any
        // touching actuator shows, and each touching one's `a`.
        let mut shared_kpa = T::of(f64::INFINITY);
        let mut shared_gain = [T::zero(); MAX_ACTUATORS];
        let inputs = reading.volumes_ul.iter().zip(&reading.pressures_kpa);
        let slots = forces_mn
            .iter_mut()
            .zip(noise_mn2.iter_mut())
            .zip(held.iter_mut().zip(stiffness.iter_mut()));
        for (i, ((a, ((&v, &p), ((force, noise), (held_k, k)))), (&ambient, since))) in self
            .calibration
            .actuators
            .iter()
            .zip(inputs.zip(slots))
            .zip(self.ambient_kpa.iter().zip(since_above.iter_mut()))
            .enumerate()
        {
            if !(v.is_finite() && p.is_finite() && p >= pmin && p <= pmax) {
                status |= Status::SENSOR_FAULT;
                ContactState::forget(since);
                continue;
            }
            let [lo, hi] = a.volume_range_ul;
            if !(v >= lo && v <= hi) {
                status |= Status::VOLUME_OUT_OF_RANGE;
            }
            let (p_ext, transmission) = external_pressure(a, ambient, v, p);
            let bit = 1u8 << i;
            let moved = moving & bit != 0;
            // With a model, its branch's variance in place of the
            // hysteresis (kPa²), and whether the branch is known; `None`:
            // no model, the hysteresis while it moved. `P_ext` stays above
            // the mid-curve: taken above the branch, the models as fitted
            // (a rate the sweeps' one speed cannot identify, a play's
            // relaxation) moved the forces further from the truth than the
            // mid-curve does where the volumes move in contact.
            let on_branch = a.hysteresis.model().map(|m| {
                let [lo, hi] = branch.interval(i);
                let spread = m.offset_kpa((hi - lo) * T::of(0.5));
                (spread * spread, lo == hi, m.held_out_kpa)
            });
            let f_raw = transmission * p_ext;
            // eq. 10, with the noise floor as the default threshold
            let threshold = settings.contact_threshold_mn.unwrap_or(a.noise_floor_mn);
            let above = f_raw - threshold;
            let row_touching = above > T::zero();
            // Without an error model the rule alone decides (and the alarm
            // is up for `no_error_model`).
            let mut touching = row_touching;
            let mut holds = touching;
            // The errors of eq. 4 and of `a`, at this volume.
            match errors_at(&a.error_model, v) {
                Some(e) => {
                    let a2 = transmission * transmission;
                    let white_mn2 = a2 * e.noise_kpa2;
                    // Below the threshold, within the band: its history.
                    let below = above * above > band_z2 * white_mn2;
                    touching = ContactState::decide(since, row_touching, below, settings.filter);
                    let mut pressure_kpa2 = e.pressure_kpa2;
                    let hysteresis_kpa2 = if moved { e.hysteresis_kpa2 } else { T::zero() };
                    pressure_kpa2 += match on_branch {
                        // At rest, and without a model, as without one:
                        // the error model's offsets at rest (measured on
                        // levels reached by inflating, against the
                        // mid-curve) hold what lingers of a branch.
                        _ if !moved => T::zero(),
                        None => hysteresis_kpa2,
                        // Unknown: the interval's, at least as wide as
                        // without the model (safety first).
                        Some((spread_kpa2, false, _)) => wider(spread_kpa2, hysteresis_kpa2),
                        // Known: what the model left on held-out sweeps.
                        Some((_, true, held_out_kpa)) if held_out_kpa > T::zero() => {
                            held_out_kpa * held_out_kpa
                        }
                        Some((_, true, _)) => hysteresis_kpa2,
                    };
                    let raw = a2 * pressure_kpa2 + p_ext * p_ext * e.transmission + e.force_mn2;
                    // Out of contact the force is 0 whatever the noise:
                    // its variance is all kept as it is.
                    *noise = if touching { white_mn2 } else { T::zero() };
                    // A decision held against the row's rule: the force
                    // is `f_raw` or 0 where the truth may be the other,
                    // and the variance counts either.
                    let force_mn2 = if touching == row_touching {
                        bound::force_variance(touching, f_raw, raw)
                    } else {
                        raw + f_raw * f_raw
                    };
                    // At most one per actuator: the capacity holds them all.
                    let _ = errors.push(ActuatorError {
                        force_mn2,
                        noise_mn2: *noise,
                        stiffness: e.stiffness,
                        shared_mn: T::zero(),
                    });
                    if touching {
                        if e.shared_kpa < shared_kpa {
                            shared_kpa = e.shared_kpa;
                        }
                        if let Some(g) = shared_gain.get_mut(i) {
                            *g = transmission;
                        }
                    }
                    // Contact with its uncertainty: sure only beyond HOLD_Z
                    // deviations of the force (NaN: not sure); so beyond
                    // the band, where the row decides alone.
                    holds = touching && above * above > hold_z2 * raw;
                    // A membrane off the wall still reads up to about what
                    // a free one reads, its noise floor, plus what the
                    // lumen's residual touch leaves: learning takes a force
                    // only where it clears that too, beyond its deviations.
                    let clear = above - a.noise_floor_mn;
                    if holds && clear > T::zero() && clear * clear > hold_z2 * raw {
                        spring_bits |= bit;
                    }
                }
                None => {
                    status |= Status::NO_ERROR_MODEL;
                    ContactState::forget(since);
                }
            }
            if touching {
                contact |= bit;
                *force = f_raw;
            } else {
                *force = T::zero();
            }
            *k = a.stiffness_n_per_mm.eval(v);
            if holds {
                *held_k = *k;
                held_bits |= bit;
            }
        }
        // Shared only once the touching volumes stand still: one that moved
        // lately may have deflated, its branch then below the curve.
        if moving & contact == 0 && shared_kpa.is_finite() {
            for (e, &g) in errors.iter_mut().zip(&shared_gain) {
                e.shared_mn = g * shared_kpa;
            }
        }
        let n = self.len();
        let mut estimate = Estimate::unknown(status);
        estimate.moving = moving;
        estimate.contact = contact;
        estimate.forces_mn = forces_mn;
        if status.contains(Status::SENSOR_FAULT) {
            return estimate;
        }
        let modelled = !status.contains(Status::NO_ERROR_MODEL);
        let milli = T::of(1e-3);
        // eq. 5, in mN and mN·mm
        let w = self.geometry.wrench(forces_mn.get(..n).unwrap_or(&[]));
        estimate.wrench = Wrench::of([w[0], w[1], w[2] * milli, w[3] * milli]);
        if modelled {
            let var_w = bound::wrench_variance(self.geometry.rows(), &errors);
            let micro = T::of(1e-6);
            estimate.wrench_sd = Wrench::of([
                var_w[0].root(),
                var_w[1].root(),
                (var_w[2] * micro).root(),
                (var_w[3] * micro).root(),
            ]);
        }
        // eqs. 8–9, in N, N·mm, mm and rad: with the sure actuators and the
        // learnt preloads of the others (exact); without those, with all
        // too, the two ends of where the robot can be.
        let every = u8::MAX >> (8 - n.clamp(1, 8));
        let learnt = if held_bits != every && modelled {
            preload.learnt()
        } else {
            None
        };
        let mut w_sure = w;
        if let Some(p) = &learnt {
            // `Σ_A hᵢ fᵢ + Σ_{j∉A} hⱼ pⱼ`
            let mut f_a = forces_mn;
            for (i, (f, &pj)) in f_a.iter_mut().zip(&p.preload_mn).enumerate() {
                if held_bits & (1 << i) == 0 {
                    *f = pj;
                }
            }
            w_sure = self.geometry.wrench(f_a.get(..n).unwrap_or(&[]));
        }
        let w_n = w * milli;
        let sure = self.solve(&held, &(w_sure * milli));
        let two_ends = held_bits != every && (learnt.is_none() || sure.is_none());
        let all = two_ends.then(|| self.solve(&stiffness, &w_n));
        let lever = settings.lever_mm;
        // An error that persists from the learning rows to now (an offset at
        // rest, a stiffness) enters `p` and `f_A` alike and then leaves
        // exactly the error all holding would have, `K⁻¹ H δf`, carried
        // with the errors as they are; one that does not (noise) enters as
        // the spread of the sure end counts it, with `pⱼ`'s error for
        // `fⱼ`'s (the ends below use these). The bound carries both.
        let mut persistent = None;
        if let (Some(p), Some((_, u))) = (&learnt, &sure) {
            if let Some((full, _)) = &self.solve(&stiffness, &w_n) {
                let rows = self.geometry.rows();
                persistent = Some(bound::spread(rows, full, u, &errors, every, lever));
            }
            let learnt_j = p.variance_mn2.iter();
            for (i, (e, &var)) in errors.iter_mut().zip(learnt_j).enumerate() {
                if held_bits & (1 << i) == 0 {
                    e.force_mn2 = var;
                    e.shared_mn = T::zero();
                }
            }
        }
        let errors = errors.as_slice();
        // The ends refer to the factorisations where they lie: moved, each
        // would be copied.
        let mut ends: [Option<End<'_, T>>; 2] = [None, None];
        let end = End::of;
        match (&sure, &all) {
            (Some(a), None) => ends[0] = end(a, held_bits),
            (Some(a), Some(Some(b))) => ends = [end(a, held_bits), end(b, every)],
            (Some((_, u)), Some(None)) => {
                status |= Status::ILL_CONDITIONED;
                estimate.deflection = Deflection::of([u[0], u[1], u[2], u[3]]);
                estimate.tip_mm = tip_mm(u, lever);
            }
            // The sure ones cannot hold the robot; with all holding, where
            // it would be, but no bound.
            (None, Some(Some((_, u)))) => {
                status |= Status::CONTACT_LOST;
                estimate.deflection = Deflection::of([u[0], u[1], u[2], u[3]]);
                estimate.tip_mm = tip_mm(u, lever);
            }
            // `K` of all fails too: the stiffness itself is at fault.
            (None, _) => status |= Status::ILL_CONDITIONED,
        }
        if let [Some(a), other] = &ends {
            // The point estimate: the end where all hold (see `step`'s doc).
            let u = match other {
                Some(b) => b.u,
                None => a.u,
            };
            estimate.deflection = Deflection::of([u[0], u[1], u[2], u[3]]);
            estimate.tip_mm = tip_mm(u, lever);
            // Every actuator surely a spring, nothing flagged and the
            // volumes still: a row to learn the preloads from.
            if other.is_none() && spring_bits == every && status.is_empty() && moving == 0 {
                let forces = forces_mn.get(..n).unwrap_or(&[]);
                let k = stiffness.get(..n).unwrap_or(&[]);
                let rows = self.geometry.rows();
                preload.learn(preload::sample(rows, a.ldlt, a.u, forces, k, errors));
            }
        }
        let mut bounded = false;
        if modelled {
            for End { ldlt, u, in_k } in ends.iter().flatten() {
                let rows = self.geometry.rows();
                let mut spread = bound::spread(rows, ldlt, u, errors, *in_k, lever);
                if let Some(more) = &persistent {
                    spread.deflection += more.deflection;
                    for (a, b) in spread.tip.iter_mut().zip(more.tip) {
                        *a += b;
                    }
                }
                let d = spread.deflection.map(|x| x.root());
                let tip = bound::tip_spread(tip_vector_mm(u, lever), spread.tip);
                let sd = Deflection::of([d[0], d[1], d[2], d[3]]);
                let (z95, z) = (T::of(TIP_BOUND_Z), settings.alarm_z);
                if bounded {
                    let e = &mut estimate;
                    e.tip_bound_mm = wider(e.tip_bound_mm, tip.bound(z95));
                    e.alarm_bound_mm = wider(e.alarm_bound_mm, tip.bound(z));
                    let w = &mut e.deflection_sd;
                    w.dx_mm = wider(w.dx_mm, sd.dx_mm);
                    w.dy_mm = wider(w.dy_mm, sd.dy_mm);
                    w.thx_rad = wider(w.thx_rad, sd.thx_rad);
                    w.thy_rad = wider(w.thy_rad, sd.thy_rad);
                } else {
                    estimate.tip_bound_mm = tip.bound(z95);
                    estimate.alarm_bound_mm = tip.bound(z);
                    estimate.deflection_sd = sd;
                    bounded = true;
                    let own = spread.tip_noise;
                    estimate.noise = (ends[1].is_none()).then(|| NoiseParts {
                        forces_mn2: noise_mn2,
                        tip_noise_mm2: own,
                        tip_systematic_mm2: [
                            spread.tip[0] - own[0],
                            spread.tip[1] - own[1],
                            spread.tip[2] - own[2],
                        ],
                    });
                }
            }
        }
        let forces = forces_mn.get(..n).unwrap_or(&[]);
        let finite = forces.iter().chain(w.iter()).all(|x| x.is_finite());
        let solved = status.intersects(Status::ILL_CONDITIONED | Status::CONTACT_LOST)
            || (estimate.tip_mm.is_finite()
                && (!bounded
                    || (estimate.tip_bound_mm.is_finite() && estimate.alarm_bound_mm.is_finite())));
        if !(finite && solved) {
            status |= Status::NUMERIC_FAULT;
        }
        estimate.status = status;
        estimate.alarm =
            !status.is_empty() || !(estimate.alarm_bound_mm <= settings.admissible_radius_mm);
        estimate
    }

    /// `K = H diag(k) Hᵀ` factored and `u = K⁻¹ w` (eqs. 8–9); `None`
    /// where `K` is not positive definite or too ill-conditioned. Inlined,
    /// as the factorisations it checks: apart, the step copies them.
    #[inline(always)]
    fn solve(&self, k: &[T; MAX_ACTUATORS], w_n: &Vector4<T>) -> Option<(Ldlt4<T>, Vector4<T>)> {
        let k_task = self.geometry.stiffness(k.get(..self.len()).unwrap_or(&[]));
        // Built where it is returned: a factorisation moved is copied
        // (80 bytes on the M7), and the step solves up to three times.
        Ldlt4::factor(&k_task)
            .filter(|ldlt| !(ldlt.condition_bound(&k_task) > T::of(MAX_CONDITION)))
            .map(|ldlt| {
                let u = ldlt.solve(w_n);
                (ldlt, u)
            })
    }
}

/// One end of where the robot can be: `K` factored, `u = K⁻¹ w`, and bit
/// `i` set where actuator `i + 1`'s stiffness is in `K`.
struct End<'a, T: Real> {
    ldlt: &'a Ldlt4<T>,
    u: &'a Vector4<T>,
    in_k: u8,
}

impl<'a, T: Real> End<'a, T> {
    /// The end of a solution of [`Estimator::solve`], where it lies.
    #[inline]
    fn of((ldlt, u): &'a (Ldlt4<T>, Vector4<T>), in_k: u8) -> Option<Self> {
        Some(Self { ldlt, u, in_k })
    }
}

/// The wider of two bounds; NaN (unknown) wins.
#[inline]
fn wider<T: Real>(a: T, b: T) -> T {
    if a > b {
        a
    } else if b >= a {
        b
    } else {
        T::nan()
    }
}

/// Eq. 4 and the force transmission: `P_ext` ([`Actuator::external_pressure_kpa`])
/// and `a(V)`, whose product is the force before the contact rule.
#[inline]
fn external_pressure<T: Real>(a: &Actuator<T>, ambient: T, v: T, p: T) -> (T, T) {
    let p_ext = a.external_pressure_kpa(ambient, v, p);
    (p_ext, a.transmission_mn_per_kpa.eval(v))
}

/// Where the needle tip is moved to at the target, a lever `L` beyond the
/// centre, small-angle: `(dx + L·θy, dy − L·θx)` (mm, in the x-y plane).
#[inline]
pub fn tip_vector_mm<T: Real>(u: &Vector4<T>, lever_mm: T) -> [T; 2] {
    [u[0] + lever_mm * u[3], u[1] - lever_mm * u[2]]
}

/// Needle-tip deflection at the target: the length of [`tip_vector_mm`].
#[inline]
pub fn tip_mm<T: Real>(u: &Vector4<T>, lever_mm: T) -> T {
    let [x, y] = tip_vector_mm(u, lever_mm);
    (x * x + y * y).root()
}

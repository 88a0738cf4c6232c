//! The robot in a lumen: what the actuators' volumes, forces and pressures
//! really are at any moment of a scripted run.
//!
//! The truth is a calibration's own model (docs/interfaces.md "The estimator"): inflated
//! against the lumen, every actuator presses it with an equal preload; the
//! lumen then moves the robot by a deflection `u(t)`, so each actuator is
//! compressed by `q = Hᵀu` and pushes `f = preload + k(V)·q` (never pulls);
//! its pressure is `ambient + P_int(V) + f / a(V)` plus sensor noise.
//!
//! Out of the canal ([`Script::free_inflation`]) nothing touches the
//! actuators: they are swept 0 → max → 0 [`SWEEPS`] times, all together or
//! one after another, and read `ambient + P_int(V)` plus noise — the
//! free-inflation characterisation, recorded as the rig would.

use std::f64::consts::TAU;

use estimator_core::{Estimator, MAX_ACTUATORS, tip_mm};
use nalgebra::Vector4;
use rand::{Rng, SeedableRng, rngs::StdRng};
use rand_distr::{Distribution, Normal};

/// What happens during a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Script {
    /// Time at zero volume first, so the device can take ambient (s).
    pub rest_s: f64,
    /// Time to inflate to the deployed volumes (s).
    pub inflate_s: f64,
    /// Where in each actuator's characterised range it is deployed (0..1).
    pub deployed_fraction: f64,
    /// Force each actuator presses the lumen with once deployed (mN).
    pub preload_mn: f64,
    /// Amplitude of the lumen's translation of the robot (mm).
    pub translation_mm: f64,
    /// Amplitude of its tilt (degrees).
    pub rotation_deg: f64,
    /// Pressure sensor noise, standard deviation (kPa).
    pub noise_kpa: f64,
    /// Every sensor's offset since calibration, as a change of weather (kPa).
    pub offset_kpa: f64,
    /// Seed of the noise and of the motion's phases.
    pub seed: u64,
    /// Out of the canal, sweeping the actuators (after `rest_s` at zero
    /// volume); `None`: deployed in the lumen.
    pub free_inflation: Option<Sweep>,
}

/// How a free-inflation run sweeps the actuators.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sweep {
    /// All at once.
    Together,
    /// One after another, the others at zero volume.
    InTurn,
}

/// How fast a leaking actuator loses fluid (µL/s), its pump standing still.
pub const LEAK_UL_PER_S: f64 = 100.0;
/// A leaking actuator has left contact once it has lost this share of its
/// volume (its membrane no longer reaches the lumen).
const LEAK_OUT_OF_CONTACT: f64 = 0.2;

/// Sweeps 0 → max → 0 per actuator in a free-inflation run.
pub const SWEEPS: usize = 3;
/// Seconds of one sweep (up and down): about 190 µL/s for the paper's
/// 760 µL, a pace a syringe pump keeps easily.
pub const SWEEP_S: f64 = 8.0;

impl std::str::FromStr for Sweep {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "together" => Ok(Self::Together),
            "in-turn" => Ok(Self::InTurn),
            _ => Err(format!("'{s}': expected together or in-turn")),
        }
    }
}

impl Script {
    /// Checks the numbers: finite, noise and inflation time not negative.
    pub fn validate(&self) -> Result<(), &'static str> {
        let values = [
            self.rest_s,
            self.inflate_s,
            self.deployed_fraction,
            self.preload_mn,
            self.translation_mm,
            self.rotation_deg,
            self.noise_kpa,
            self.offset_kpa,
        ];
        if !values.iter().all(|x| x.is_finite()) || self.noise_kpa < 0.0 || self.inflate_s < 0.0 {
            return Err("the script's numbers must be finite, noise and inflation time ≥ 0");
        }
        Ok(())
    }

    /// How long a free-inflation run of `n` actuators takes (s), or `None`
    /// in the canal.
    pub fn free_inflation_s(&self, n: usize) -> Option<f64> {
        let sweeps = match self.free_inflation? {
            Sweep::Together => SWEEPS,
            Sweep::InTurn => SWEEPS * n,
        };
        Some(self.rest_s + sweeps as f64 * SWEEP_S)
    }
}

impl Default for Script {
    /// One second at rest, two inflating, then a slow wander that now and
    /// then takes the needle tip past the admissible 1.45 mm.
    fn default() -> Self {
        Self {
            rest_s: 1.0,
            inflate_s: 2.0,
            deployed_fraction: 0.7,
            preload_mn: 450.0,
            translation_mm: 0.3,
            rotation_deg: 5.0,
            noise_kpa: 0.1,
            offset_kpa: 0.0,
            seed: 1,
            free_inflation: None,
        }
    }
}

/// The true state at one moment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    /// Fluid volumes (µL).
    pub volumes_ul: [f64; MAX_ACTUATORS],
    /// Actuator forces (mN).
    pub forces_mn: [f64; MAX_ACTUATORS],
    /// `[fx mN, fy mN, tx N·mm, ty N·mm]`.
    pub wrench: [f64; 4],
    /// `[dx mm, dy mm, thx rad, thy rad]`.
    pub deflection: [f64; 4],
}

impl TruthSample {
    /// The true needle-tip deflection with a lever of `lever_mm` (the
    /// device's setting: the truth is judged by the rule the device runs).
    pub fn tip_mm(&self, lever_mm: f64) -> f64 {
        tip_mm(&Vector4::from(self.deflection), lever_mm)
    }
}

/// The robot, its script and its sensors' noise.
pub struct Plant {
    truth: Estimator<f64>,
    script: Script,
    /// Per axis, three (frequency Hz, phase rad) components of the motion.
    motion: [[(f64, f64); 3]; 4],
    deployed_ul: [f64; MAX_ACTUATORS],
    noise: Normal<f64>,
    rng: StdRng,
    /// Since when each actuator leaks (s), if it does.
    leaks: [Option<f64>; MAX_ACTUATORS],
}

impl Plant {
    /// A robot whose true functions are `truth`'s.
    pub fn new(truth: Estimator<f64>, script: Script) -> Self {
        let mut rng = StdRng::seed_from_u64(script.seed);
        let base = [0.13, 0.29, 0.47];
        let motion = core::array::from_fn(|axis| {
            core::array::from_fn(|k| {
                (
                    base[k] * (1.0 + 0.1 * axis as f64),
                    rng.random_range(0.0..TAU),
                )
            })
        });
        let mut deployed_ul = [0.0; MAX_ACTUATORS];
        for (v, a) in deployed_ul.iter_mut().zip(&truth.calibration().actuators) {
            let [lo, hi] = a.volume_range_ul;
            *v = lo + script.deployed_fraction * (hi - lo);
        }
        let noise = Normal::new(0.0, script.noise_kpa.max(0.0))
            .unwrap_or(Normal::new(0.0, 0.0).expect("σ = 0 is valid"));
        Self {
            truth,
            script,
            motion,
            deployed_ul,
            noise,
            rng,
            leaks: [None; MAX_ACTUATORS],
        }
    }

    /// Actuator `i` starts leaking at `from_s`, or (`None`) is mended and
    /// refilled.
    pub fn leak(&mut self, i: usize, from_s: Option<f64>) {
        if let Some(slot) = self.leaks.get_mut(i) {
            *slot = from_s;
        }
    }

    /// Fluid actuator `i` has lost by `t_s` out of `volume_ul` (µL).
    fn leaked_ul(&self, i: usize, volume_ul: f64, t_s: f64) -> f64 {
        match self.leaks.get(i).copied().flatten() {
            Some(from) => (LEAK_UL_PER_S * (t_s - from).max(0.0)).min(volume_ul),
            None => 0.0,
        }
    }

    /// Number of actuators.
    pub fn len(&self) -> usize {
        self.truth.len()
    }

    /// Whether the robot has no actuators (never).
    pub fn is_empty(&self) -> bool {
        self.truth.is_empty()
    }

    /// The run's script.
    pub fn script(&self) -> &Script {
        &self.script
    }

    /// How far deployment has got at `t_s`: 0 at rest, 1 when inflated.
    fn inflation(&self, t_s: f64) -> f64 {
        ((t_s - self.script.rest_s) / self.script.inflate_s.max(1e-9)).clamp(0.0, 1.0)
    }

    /// The lumen's deflection of the robot at `t_s`: zero until deployed,
    /// then ramped in over a second.
    fn deflection(&self, t_s: f64) -> Vector4<f64> {
        let since = t_s - self.script.rest_s - self.script.inflate_s;
        let ramp = since.clamp(0.0, 1.0);
        let amplitude = [
            self.script.translation_mm,
            self.script.translation_mm,
            self.script.rotation_deg.to_radians(),
            self.script.rotation_deg.to_radians(),
        ];
        Vector4::from_fn(|axis, _| {
            let wave: f64 = self.motion[axis]
                .iter()
                .map(|&(f, phase)| (TAU * f * since.max(0.0) + phase).sin() / 3.0)
                .sum();
            ramp * amplitude[axis] * wave
        })
    }

    /// Actuator `i`'s volume in a free-inflation run at `t_s`: a triangle
    /// 0 → max → 0 per sweep, its turn or everyone's.
    fn swept_ul(&self, sweep: Sweep, i: usize, t_s: f64) -> f64 {
        let Some(a) = self.truth.calibration().actuators.get(i) else {
            return 0.0;
        };
        let since = t_s - self.script.rest_s;
        let (start, sweeps) = match sweep {
            Sweep::Together => (0.0, SWEEPS),
            Sweep::InTurn => ((i * SWEEPS) as f64 * SWEEP_S, SWEEPS),
        };
        let into = since - start;
        if !(into > 0.0 && into < sweeps as f64 * SWEEP_S) {
            return 0.0;
        }
        let phase = (into / SWEEP_S).fract();
        a.max_volume_ul * (1.0 - (2.0 * phase - 1.0).abs())
    }

    /// The true state at `t_s`.
    pub fn truth(&self, t_s: f64) -> TruthSample {
        if let Some(sweep) = self.script.free_inflation {
            let mut volumes_ul = [0.0; MAX_ACTUATORS];
            for (i, v) in volumes_ul.iter_mut().enumerate().take(self.len()) {
                *v = self.swept_ul(sweep, i, t_s);
            }
            return TruthSample {
                volumes_ul,
                forces_mn: [0.0; MAX_ACTUATORS],
                wrench: [0.0; 4],
                deflection: [0.0; 4],
            };
        }
        let s = self.inflation(t_s);
        let u = self.deflection(t_s);
        let geometry = self.truth.geometry();
        let q = geometry.actuator_displacements(&u);
        let mut volumes_ul = [0.0; MAX_ACTUATORS];
        let mut forces_mn = [0.0; MAX_ACTUATORS];
        // The preload builds up over the second half of the inflation.
        let preload = self.script.preload_mn * ((s - 0.5) * 2.0).clamp(0.0, 1.0);
        for (i, a) in self.truth.calibration().actuators.iter().enumerate() {
            let v = s * self.deployed_ul[i];
            volumes_ul[i] = v;
            let push = a.stiffness_n_per_mm.eval(v) * 1e3 * q.get(i).copied().unwrap_or(0.0);
            let lost = self.leaked_ul(i, v, t_s) / (LEAK_OUT_OF_CONTACT * v).max(1e-9);
            forces_mn[i] = if preload > 0.0 {
                (preload + push).max(0.0) * (1.0 - lost).clamp(0.0, 1.0)
            } else {
                0.0
            };
        }
        let w = geometry.wrench(&forces_mn[..self.len()]);
        TruthSample {
            volumes_ul,
            forces_mn,
            wrench: [w[0], w[1], w[2] * 1e-3, w[3] * 1e-3],
            deflection: [u[0], u[1], u[2], u[3]],
        }
    }

    /// What sensor `i` reads at `t_s` (kPa, absolute, with noise).
    pub fn pressure_kpa(&mut self, i: usize, t_s: f64) -> f64 {
        let truth = self.truth(t_s);
        let Some(a) = self.truth.calibration().actuators.get(i) else {
            return f64::NAN;
        };
        // What is in the actuator: its pump's volume, less what leaked.
        let v = truth.volumes_ul[i] - self.leaked_ul(i, truth.volumes_ul[i], t_s);
        let external = truth.forces_mn[i] / a.transmission_mn_per_kpa.eval(v);
        let noise = self.noise.sample(&mut self.rng);
        a.ambient_kpa + self.script.offset_kpa + a.p_int_gauge_kpa.eval(v) + external + noise
    }
}

//! Robots of our own, to judge the error bounds on data the project was
//! not built on: other noise (one robot 3× the sample's), other
//! hysteresis (rate-dependent, and a play that lingers at rest), other
//! curve shapes (a stiffening and a balloon-like `P_int`, rising or humped
//! `a`, saturating or falling `k`), other loading levels and compressions.
//!
//! Each robot is characterised as `calibrate` expects (free inflation in
//! the long format, INTERFACES.md §3.1; loading, §3.2) and tried as the
//! paper's rig is (§3.3, with the reference forces, wrench and
//! deflection): deployed, moved by the lumen in translation and in
//! rotation. [`judge`] runs calibrate → estimate → evaluate on it.

use std::{
    f64::consts::TAU,
    fmt::Write as _,
    path::{Path, PathBuf},
};

use estimator_core::{
    Actuator, Calibration, Curve, Settings,
    geometry::{PAPER_PHI_DEG, PAPER_Z_MM},
};
use nalgebra::Vector4;
use otosense::cmd::{
    calibrate,
    estimate::{self, Zero},
    evaluate::{self, AlarmCheck, Evaluation},
};

/// Samples per second of every recording.
const RATE_HZ: f64 = 100.0;
const DT_S: f64 = 1.0 / RATE_HZ;
/// Seconds of each trial.
const TRIAL_S: f64 = 20.0;

/// A function of volume (µL): one of a robot's true curves.
pub type Shape = Box<dyn Fn(f64) -> f64>;

/// How the membrane's pressure departs from `P_int(V)` in free inflation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Hysteresis {
    /// `kpa · tanh(dV/dt / rate_ul_s)`: only while the volume moves.
    Moving {
        /// Amplitude (kPa).
        kpa: f64,
        /// Rate at which it reaches 76 % of its amplitude (µL/s).
        rate_ul_s: f64,
    },
    /// A play: the offset follows the volume's travel, ±`kpa` after
    /// `span_ul` of travel in one direction, and relaxes towards 0 at rest
    /// with time constant `relax_s`.
    Play {
        /// Amplitude (kPa).
        kpa: f64,
        /// Travel to reach it (µL).
        span_ul: f64,
        /// Relaxation at rest (s).
        relax_s: f64,
    },
}

/// The pressure sensors' noise beyond white.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Noise {
    /// Independent from sample to sample.
    White,
    /// AR(1) with correlation `rho` per sample, the same SD as white.
    Ar1 {
        /// Correlation of consecutive samples.
        rho: f64,
    },
    /// White, plus a random walk that starts at 0 with each recording and
    /// reaches an SD of `kpa` after 20 s.
    Walk {
        /// The walk's SD after 20 s (kPa).
        kpa: f64,
    },
}

/// A viscoelastic membrane under load: a play in the force, the pressure
/// off by ±`kpa` once the force has travelled `span_mn` one way; it never
/// relaxes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadingPlay {
    /// Amplitude (kPa).
    pub kpa: f64,
    /// Force travel to reach it (mN).
    pub span_mn: f64,
}

/// One actuator's pressure noise and loading play over one recording.
#[derive(Debug, Clone, Copy, Default)]
struct SensorState {
    coloured_kpa: f64,
    walk_kpa: f64,
    play_kpa: f64,
    last_force_mn: Option<f64>,
}

impl SensorState {
    /// The next noise sample of a sensor with SD `sd_kpa`.
    fn noise(&mut self, noise: Noise, sd_kpa: f64, rng: &mut Rng) -> f64 {
        let n = rng.normal();
        match noise {
            Noise::White => sd_kpa * n,
            Noise::Ar1 { rho } => {
                self.coloured_kpa = rho * self.coloured_kpa + (1.0 - rho * rho).sqrt() * sd_kpa * n;
                self.coloured_kpa
            }
            Noise::Walk { kpa } => {
                self.walk_kpa += kpa / (20.0 * RATE_HZ).sqrt() * rng.normal();
                sd_kpa * n + self.walk_kpa
            }
        }
    }

    /// The loading play's offset once the force is `force_mn`.
    fn play(&mut self, play: Option<LoadingPlay>, force_mn: f64) -> f64 {
        let Some(p) = play else { return 0.0 };
        let df = force_mn - self.last_force_mn.unwrap_or(force_mn);
        self.last_force_mn = Some(force_mn);
        self.play_kpa = (self.play_kpa + 2.0 * p.kpa * df / p.span_mn).clamp(-p.kpa, p.kpa);
        self.play_kpa
    }
}

/// Hysteresis state of one actuator over time.
#[derive(Debug, Clone, Copy, Default)]
struct HysteresisState {
    offset_kpa: f64,
    last_ul: Option<f64>,
}

impl HysteresisState {
    /// Moves to `volume_ul` over one sample; returns the pressure offset.
    fn step(&mut self, h: Hysteresis, volume_ul: f64) -> f64 {
        let dv = volume_ul - self.last_ul.unwrap_or(volume_ul);
        self.last_ul = Some(volume_ul);
        match h {
            Hysteresis::Moving { kpa, rate_ul_s } => {
                self.offset_kpa = kpa * (dv / DT_S / rate_ul_s).tanh();
            }
            Hysteresis::Play {
                kpa,
                span_ul,
                relax_s,
            } => {
                if dv == 0.0 {
                    self.offset_kpa *= (-DT_S / relax_s).exp();
                } else {
                    self.offset_kpa = (self.offset_kpa + 2.0 * kpa * dv / span_ul).clamp(-kpa, kpa);
                }
            }
        }
        self.offset_kpa
    }

    /// The state just after an inflation to `volume_ul` from far below.
    fn inflated(h: Hysteresis, volume_ul: f64) -> Self {
        let offset_kpa = match h {
            Hysteresis::Moving { .. } => 0.0,
            Hysteresis::Play { kpa, .. } => kpa,
        };
        Self {
            offset_kpa,
            last_ul: Some(volume_ul),
        }
    }
}

/// One actuator's truth.
pub struct TrueActuator {
    /// Largest volume (µL).
    pub vmax_ul: f64,
    /// Absolute pressure at zero volume (kPa).
    pub ambient_kpa: f64,
    /// `P_int(V) − ambient` at rest (kPa).
    pub p_int_kpa: Shape,
    /// Force transmission (mN/kPa).
    pub a_mn_per_kpa: Shape,
    /// Stiffness (N/mm).
    pub k_n_per_mm: Shape,
}

/// A robot, its sensors and how it is characterised and tried.
pub struct Robot {
    /// What it is.
    pub name: &'static str,
    /// Seed of its noise and motion.
    pub seed: u64,
    /// Pressure sensor noise (kPa, SD).
    pub noise_kpa: f64,
    /// Reference force sensor noise (mN, SD).
    pub force_noise_mn: f64,
    /// How the pressure noise is correlated.
    pub noise: Noise,
    /// A play in the force while loaded, if the membranes have one.
    pub loading_play: Option<LoadingPlay>,
    /// The membranes' hysteresis.
    pub hysteresis: Hysteresis,
    /// Actuators 1..6 (the paper's geometry).
    pub actuators: Vec<TrueActuator>,
    /// Loading levels as fractions of each actuator's maximum.
    pub levels: Vec<f64>,
    /// The tube's largest compression at a level (mm).
    pub compression_mm: f64,
    /// Free-inflation sweeps per actuator.
    pub sweeps: usize,
    /// Seconds of one sweep up and down.
    pub sweep_s: f64,
    /// Force each actuator presses the lumen with once deployed (mN).
    pub preload_mn: f64,
    /// The least force the lumen leaves on a membrane (mN).
    pub floor_mn: f64,
    /// Deployed volumes as fractions of the maximum, first and last actuator.
    pub deployed: [f64; 2],
    /// Lumen translation amplitude (mm) in translation trials.
    pub translation_mm: f64,
    /// Lumen tilt amplitude (degrees) in rotation trials.
    pub rotation_deg: f64,
}

/// A deterministic normal source (SplitMix64, Box–Muller).
struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (TAU * v).cos()
    }
}

/// Per-actuator spread of a robot's curves: actuator `i` of six, ±`spread`.
fn vary(i: usize, spread: f64) -> f64 {
    1.0 + spread * [0.6, -0.9, 0.2, 1.0, -0.4, -0.7][i % 6]
}

/// The three robots: like the sample's in noise but other shapes; much
/// noisier; and a soft one with a lingering hysteresis.
pub fn robots() -> Vec<Robot> {
    vec![stiffening(), noisy_balloon(), soft_play()]
}

/// Each robot of [`robots`] given one behaviour a real rig has (issue 16's
/// table and its list): what calibration must see, or refuse.
pub fn behaviours() -> Vec<Robot> {
    let named = |mut r: Robot, name: &'static str| {
        r.name = name;
        r
    };
    let mut contact_loss = named(stiffening(), "contact loss");
    contact_loss.preload_mn = 150.0;
    let mut ar1 = named(stiffening(), "AR(1) noise");
    ar1.noise = Noise::Ar1 { rho: 0.9 };
    let mut walk = named(stiffening(), "random walk");
    walk.noise = Noise::Walk { kpa: 0.1 };
    let mut viscoelastic = named(stiffening(), "loading play");
    viscoelastic.loading_play = Some(LoadingPlay {
        kpa: 0.3,
        span_mn: 100.0,
    });
    let mut two = named(noisy_balloon(), "two levels");
    two.levels = vec![0.55, 0.8];
    let mut three = named(noisy_balloon(), "three levels");
    three.levels = vec![0.4, 0.6, 0.8];
    let mut snap = named(stiffening(), "snap");
    for a in &mut snap.actuators {
        let vmax = a.vmax_ul;
        a.map_p_int(move |v, p| p + 1.5 * (1.0 + ((v / vmax - 0.78) / 0.004).tanh()) / 2.0);
    }
    let mut play = named(soft_play(), "3x play");
    play.hysteresis = Hysteresis::Play {
        kpa: 0.9,
        span_ul: 40.0,
        relax_s: f64::INFINITY,
    };
    let mut odd = named(stiffening(), "odd actuator");
    let k = std::mem::replace(&mut odd.actuators[3].k_n_per_mm, Box::new(|_| 0.0));
    odd.actuators[3].k_n_per_mm = Box::new(move |v| 3.0 * k(v));
    vec![
        contact_loss,
        ar1,
        walk,
        viscoelastic,
        two,
        three,
        snap,
        play,
        odd,
    ]
}

impl TrueActuator {
    /// Changes `P_int`: `f(volume µL, old kPa)` is the new one (a snap, or a
    /// membrane changed since calibration).
    pub fn map_p_int(&mut self, f: impl Fn(f64, f64) -> f64 + 'static) {
        let old = std::mem::replace(&mut self.p_int_kpa, Box::new(|_| 0.0));
        self.p_int_kpa = Box::new(move |v| f(v, old(v)));
    }
}

/// Noise as the sample's, a `P_int` that stiffens at full inflation, `a`
/// rising with volume, `k` saturating, rate-dependent hysteresis.
pub fn stiffening() -> Robot {
    let actuators = (0..6)
        .map(|i| {
            let vmax = 760.0 * vary(i, 0.06);
            let (s, t) = (vary(i, 0.12), vary(5 - i, 0.15));
            TrueActuator {
                vmax_ul: vmax,
                ambient_kpa: 101.0 + 0.05 * i as f64,
                p_int_kpa: Box::new(move |v| {
                    let x = v / vmax;
                    s * (20.0 * x + 14.0 * x * x * x)
                }),
                a_mn_per_kpa: Box::new(move |v| t * (22.0 + 40.0 * (v / vmax).powf(1.5))),
                k_n_per_mm: Box::new(move |v| {
                    s * (0.15 + 0.55 * (1.0 - (-(v / vmax - 0.3) / 0.25).exp()).max(0.0))
                }),
            }
        })
        .collect();
    Robot {
        name: "stiffening",
        seed: 101,
        noise_kpa: 0.1,
        force_noise_mn: 3.0,
        noise: Noise::White,
        loading_play: None,
        hysteresis: Hysteresis::Moving {
            kpa: 0.25,
            rate_ul_s: 60.0,
        },
        actuators,
        levels: vec![0.375, 0.5, 0.625, 0.75, 0.875],
        compression_mm: 1.0,
        sweeps: 2,
        sweep_s: 10.0,
        preload_mn: 450.0,
        floor_mn: 25.0,
        deployed: [0.72, 0.84],
        translation_mm: 0.55,
        rotation_deg: 7.0,
    }
}

/// 3× the sample's noise, a balloon's `P_int` (a peak, then falling), a
/// humped `a`, a linear `k`, four loading levels, large hysteresis.
pub fn noisy_balloon() -> Robot {
    let actuators = (0..6)
        .map(|i| {
            let vmax = 800.0 * vary(i, 0.04);
            let (s, t) = (vary(i, 0.1), vary(i + 2, 0.2));
            TrueActuator {
                vmax_ul: vmax,
                ambient_kpa: 100.6 - 0.04 * i as f64,
                p_int_kpa: Box::new(move |v| {
                    let x = v / vmax;
                    s * (38.0 * (x / 0.45) * (1.0 - x / 0.45).exp() + 22.0 * x * x)
                }),
                a_mn_per_kpa: Box::new(move |v| {
                    let x = v / vmax - 0.6;
                    t * (48.0 - 80.0 * x * x)
                }),
                k_n_per_mm: Box::new(move |v| s * (0.1 + 0.6 * v / vmax)),
            }
        })
        .collect();
    Robot {
        name: "noisy balloon",
        seed: 202,
        noise_kpa: 0.3,
        force_noise_mn: 5.0,
        noise: Noise::White,
        loading_play: None,
        hysteresis: Hysteresis::Moving {
            kpa: 0.5,
            rate_ul_s: 20.0,
        },
        actuators,
        levels: vec![0.4, 0.55, 0.7, 0.85],
        compression_mm: 0.8,
        sweeps: 3,
        sweep_s: 8.0,
        preload_mn: 400.0,
        floor_mn: 20.0,
        deployed: [0.68, 0.8],
        translation_mm: 0.6,
        rotation_deg: 7.5,
    }
}

/// A soft robot: `k` falling then rising, `a` falling steeply, a lower
/// preload (light contacts near the threshold), six loading levels, and a
/// play hysteresis that lingers at rest and relaxes in seconds.
pub fn soft_play() -> Robot {
    let actuators = (0..6)
        .map(|i| {
            let vmax = 720.0 * vary(i, 0.08);
            let (s, t) = (vary(5 - i, 0.1), vary(i + 1, 0.15));
            TrueActuator {
                vmax_ul: vmax,
                ambient_kpa: 101.4,
                p_int_kpa: Box::new(move |v| {
                    let x = v / vmax;
                    s * 30.0 * (1.0 / (1.0 + (-(x - 0.3) / 0.12).exp()) - 0.076)
                }),
                a_mn_per_kpa: Box::new(move |v| t * (25.0 + 70.0 * (-2.5 * v / vmax).exp())),
                k_n_per_mm: Box::new(move |v| {
                    let x = v / vmax - 0.55;
                    s * (0.22 + 1.6 * x * x)
                }),
            }
        })
        .collect();
    Robot {
        name: "soft play",
        seed: 303,
        noise_kpa: 0.18,
        force_noise_mn: 2.0,
        noise: Noise::White,
        loading_play: None,
        hysteresis: Hysteresis::Play {
            kpa: 0.3,
            span_ul: 40.0,
            relax_s: 1.5,
        },
        actuators,
        levels: vec![0.35, 0.45, 0.55, 0.65, 0.75, 0.85],
        compression_mm: 1.2,
        sweeps: 2,
        sweep_s: 9.0,
        preload_mn: 300.0,
        floor_mn: 15.0,
        deployed: [0.6, 0.78],
        translation_mm: 0.5,
        rotation_deg: 7.0,
    }
}

/// A trial's script: the robot deployed, the lumen moving it.
#[derive(Debug, Clone, Copy)]
enum Trial {
    Translation,
    Rotation,
    /// Translation at half the amplitude while every volume is let down by
    /// [`REINFLATION`] of itself and inflated again, twice, as a clinician
    /// re-inflates during a procedure: the volumes move in contact.
    Reinflation,
}

/// How far a re-inflation trial lets the volumes down (share of each).
const REINFLATION: f64 = 0.08;
/// The preload's share lost per share of volume let down: a membrane let
/// down presses the lumen less (8 % of volume, 40 % of the preload).
const PRELOAD_PER_VOLUME: f64 = 5.0;

/// The volume's shortfall in a re-inflation trial at `t_s`, 0 to 1: two
/// smooth dips, over 4–8 s and 12–15 s.
fn letdown(t_s: f64) -> f64 {
    let dip = |start: f64, length: f64| {
        let x = (t_s - start) / length;
        if (0.0..=1.0).contains(&x) {
            (1.0 - (TAU * x).cos()) / 2.0
        } else {
            0.0
        }
    };
    dip(4.0, 4.0) + dip(12.0, 3.0)
}

impl Robot {
    fn deployed_ul(&self, i: usize) -> f64 {
        let [a, b] = self.deployed;
        let f = a + (b - a) * i as f64 / 5.0;
        f * self.actuators[i].vmax_ul
    }

    /// Writes the free-inflation and loading recordings into `dir`.
    pub fn characterise(&self, dir: &Path) -> (PathBuf, PathBuf) {
        let mut rng = Rng(self.seed);
        let mut inflation = String::from("t_s,actuator,volume_ul,pressure_kpa\n");
        let mut loading =
            String::from("t_s,actuator,volume_ul,pressure_kpa,force_mn,compression_mm\n");
        let mut t = 0.0;
        for (i, a) in self.actuators.iter().enumerate() {
            let mut state = HysteresisState::default();
            let mut sensor = SensorState::default();
            let mut volumes = vec![0.0; 60];
            let half = (self.sweep_s * RATE_HZ / 2.0) as usize;
            for _ in 0..self.sweeps {
                let up = (0..=half).map(|k| a.vmax_ul * k as f64 / half as f64);
                volumes.extend(up.clone().chain(up.rev().skip(1)));
            }
            for v in volumes {
                let h = state.step(self.hysteresis, v);
                let noise = sensor.noise(self.noise, self.noise_kpa, &mut rng);
                let p = a.ambient_kpa + (a.p_int_kpa)(v) + h + noise;
                let _ = writeln!(inflation, "{t:.2},{},{v:.3},{p:.4}", i + 1);
                t += DT_S;
            }
            // Loading: each level reached by inflating from the one below.
            let mut state = HysteresisState::default();
            let mut sensor = SensorState::default();
            let mut last_ul: f64 = 0.0;
            for &frac in &self.levels {
                let v = frac * a.vmax_ul;
                // The inflation to the level, 1 s, not recorded.
                for k in 1..=100 {
                    state.step(
                        self.hysteresis,
                        last_ul + (v - last_ul) * f64::from(k) / 100.0,
                    );
                }
                last_ul = v;
                let ramp = (2.0 * RATE_HZ) as usize;
                let rest = (0.5 * RATE_HZ) as usize;
                let compression = (0..rest)
                    .map(|_| 0.0)
                    .chain((0..ramp).map(|k| k as f64 / ramp as f64))
                    .chain((0..=ramp).rev().map(|k| k as f64 / ramp as f64))
                    .chain((0..rest).map(|_| 0.0));
                for c in compression.map(|c| c * self.compression_mm) {
                    let h = state.step(self.hysteresis, v);
                    let f = (a.k_n_per_mm)(v) * c * 1e3;
                    let play = sensor.play(self.loading_play, f);
                    let noise = sensor.noise(self.noise, self.noise_kpa, &mut rng);
                    let p = a.ambient_kpa
                        + (a.p_int_kpa)(v)
                        + h
                        + play
                        + f / (a.a_mn_per_kpa)(v)
                        + noise;
                    let f_ref = f + self.force_noise_mn * rng.normal();
                    let _ = writeln!(loading, "{t:.2},{},{v:.3},{p:.4},{f_ref:.3},{c:.5}", i + 1);
                    t += DT_S;
                }
            }
        }
        let paths = (dir.join("inflation.csv"), dir.join("loading.csv"));
        std::fs::write(&paths.0, inflation).expect("write inflation");
        std::fs::write(&paths.1, loading).expect("write loading");
        paths
    }

    /// Writes the robot's trials into `dir`: four translations and two
    /// rotations, the sample's mix.
    pub fn trials(&self, dir: &Path) -> Vec<PathBuf> {
        let kinds = [
            ("trans_1", Trial::Translation),
            ("trans_2", Trial::Translation),
            ("trans_3", Trial::Translation),
            ("trans_4", Trial::Translation),
            ("rot_1", Trial::Rotation),
            ("rot_2", Trial::Rotation),
        ];
        self.write_trials(dir, &kinds, 0)
    }

    /// Writes two trials into `dir` whose volumes move in contact
    /// (`contact_1`, `contact_2`: see [`Trial::Reinflation`]).
    pub fn contact_trials(&self, dir: &Path) -> Vec<PathBuf> {
        let kinds = [
            ("contact_1", Trial::Reinflation),
            ("contact_2", Trial::Reinflation),
        ];
        self.write_trials(dir, &kinds, 6)
    }

    /// Writes each named trial, its seed the robot's and its place after
    /// `first`.
    fn write_trials(&self, dir: &Path, kinds: &[(&str, Trial)], first: u64) -> Vec<PathBuf> {
        kinds
            .iter()
            .zip(first..)
            .map(|((name, kind), k)| {
                let path = dir.join(format!("{name}.csv"));
                let seed = self.seed.wrapping_mul(31).wrapping_add(k);
                std::fs::write(&path, self.trial(*kind, seed)).expect("write trial");
                path
            })
            .collect()
    }

    fn trial(&self, kind: Trial, seed: u64) -> String {
        let mut rng = Rng(seed);
        let geometry = estimator_core::Geometry::<f64>::new(&PAPER_PHI_DEG, &PAPER_Z_MM)
            .expect("the paper's geometry");
        let (translation, rotation, letdown_share) = match kind {
            Trial::Translation => (self.translation_mm, 0.0, 0.0),
            Trial::Rotation => (0.05, self.rotation_deg.to_radians(), 0.0),
            Trial::Reinflation => (0.5 * self.translation_mm, 0.0, REINFLATION),
        };
        // Per axis, three (frequency Hz, phase) components.
        let motion: Vec<[(f64, f64); 3]> = (0..4)
            .map(|axis| {
                let base = [0.08, 0.16, 0.28];
                core::array::from_fn(|k| {
                    (base[k] * (1.0 + 0.13 * axis as f64), TAU * rng.uniform())
                })
            })
            .collect();
        // Inflated just before the recording starts.
        let mut states: Vec<HysteresisState> = (0..6)
            .map(|i| HysteresisState::inflated(self.hysteresis, self.deployed_ul(i)))
            .collect();
        let mut sensors = [SensorState::default(); 6];
        let mut out = String::from(
            "t_s,v1_ul,v2_ul,v3_ul,v4_ul,v5_ul,v6_ul,p1_kpa,p2_kpa,p3_kpa,p4_kpa,p5_kpa,p6_kpa,\
             f1_mn,f2_mn,f3_mn,f4_mn,f5_mn,f6_mn,fx_mn,fy_mn,tx_nmm,ty_nmm,\
             dx_mm,dy_mm,thx_deg,thy_deg\n",
        );
        let rows = (TRIAL_S * RATE_HZ) as usize + 1;
        for r in 0..rows {
            let t = r as f64 * DT_S;
            // The lumen's motion ramps in over the first second.
            let ramp = t.clamp(0.0, 1.0);
            let u = Vector4::from_fn(|axis, _| {
                let amplitude = if axis < 2 { translation } else { rotation };
                let wave: f64 = motion[axis]
                    .iter()
                    .map(|&(f, phase)| (TAU * f * t + phase).sin() / 3.0)
                    .sum();
                ramp * amplitude * wave
            });
            let q = geometry.actuator_displacements(&u);
            let mut volumes = [0.0; 6];
            let mut forces = [0.0; 6];
            let mut pressures = [0.0; 6];
            for (i, a) in self.actuators.iter().enumerate() {
                let v = self.deployed_ul(i) * (1.0 - letdown_share * letdown(t));
                let preload_mn =
                    self.preload_mn * (1.0 - PRELOAD_PER_VOLUME * letdown_share * letdown(t));
                let f = (preload_mn + (a.k_n_per_mm)(v) * 1e3 * q[i]).max(self.floor_mn);
                let h = states[i].step(self.hysteresis, v);
                let play = sensors[i].play(self.loading_play, f);
                let noise = sensors[i].noise(self.noise, self.noise_kpa, &mut rng);
                volumes[i] = v;
                forces[i] = f;
                pressures[i] =
                    a.ambient_kpa + (a.p_int_kpa)(v) + h + play + f / (a.a_mn_per_kpa)(v) + noise;
            }
            let w = geometry.wrench(&forces);
            let _ = write!(out, "{t:.2}");
            for v in volumes {
                let _ = write!(out, ",{v:.3}");
            }
            for p in pressures {
                let _ = write!(out, ",{p:.4}");
            }
            for f in forces {
                let _ = write!(out, ",{f:.3}");
            }
            let fx = w[0] + self.force_noise_mn * rng.normal();
            let fy = w[1] + self.force_noise_mn * rng.normal();
            let _ = writeln!(
                out,
                ",{fx:.3},{fy:.3},{:.4},{:.4},{:.6},{:.6},{:.5},{:.5}",
                w[2] * 1e-3,
                w[3] * 1e-3,
                u[0],
                u[1],
                u[2].to_degrees(),
                u[3].to_degrees()
            );
        }
        out
    }
}

impl Robot {
    /// Issue 17's oracle: a calibration of this robot's true mid-hysteresis
    /// functions and ambient, with `project`'s decision rules and errors
    /// (noise floor, volume range, error model), so that the same step runs
    /// it. Each curve is cubic Hermite through the true values and slopes
    /// at knots most of which are spread over the volumes the trials hold
    /// (from the deepest let-down to the deployed volume), so that it is
    /// exact at a held volume and close between (even across a snap).
    pub fn oracle(&self, project: &Calibration<f64>) -> Calibration<f64> {
        let actuators = self
            .actuators
            .iter()
            .zip(&project.actuators)
            .enumerate()
            .map(|(i, (a, ours))| {
                let deployed = self.deployed_ul(i);
                let lowest = (1.0 - REINFLATION) * deployed;
                // 6 knots below the trials' volumes, 10 over them, 1 at the top.
                let below = (0..6).map(|k| lowest * k as f64 / 6.0);
                let over = (0..10).map(|k| lowest + (deployed - lowest) * k as f64 / 9.0);
                let knots: Vec<f64> = below.chain(over).chain([a.vmax_ul]).collect();
                let h = 1e-4 * a.vmax_ul;
                let hermite = |f: &Shape| Curve {
                    knots: knots.iter().copied().collect(),
                    values: knots.iter().map(|&v| f(v)).collect(),
                    slopes: knots
                        .iter()
                        .map(|&v| {
                            // One-sided at the ends: some truths are not
                            // defined below zero volume.
                            let (lo, hi) = ((v - h).max(0.0), (v + h).min(a.vmax_ul));
                            (f(hi) - f(lo)) / (hi - lo)
                        })
                        .collect(),
                };
                Actuator {
                    ambient_kpa: a.ambient_kpa,
                    max_volume_ul: a.vmax_ul,
                    p_int_gauge_kpa: hermite(&a.p_int_kpa),
                    transmission_mn_per_kpa: hermite(&a.a_mn_per_kpa),
                    stiffness_n_per_mm: hermite(&a.k_n_per_mm),
                    // Row by row on the mid-curve: no branch model.
                    hysteresis: Default::default(),
                    ..ours.clone()
                }
            })
            .collect();
        Calibration {
            id: project.id ^ 0x0AC1E,
            actuators,
            ..project.clone()
        }
    }
}

/// How the bound and the alarms did on one robot, over all its trials.
#[derive(Debug, Clone, Copy)]
pub struct Judgement {
    /// Share of rows whose true tip is under the 95 % bound.
    pub coverage: f64,
    /// Mean of the bound over the estimate (mm).
    pub mean_margin_mm: f64,
    /// RMS error of the estimated tip (mm).
    pub tip_rms_mm: f64,
    /// The alarm on the bound.
    pub alarm: AlarmCheck,
    /// The point-estimate alarm on the same rows.
    pub point_alarm: AlarmCheck,
}

fn add(a: &mut AlarmCheck, b: &AlarmCheck) {
    a.unsafe_rows += b.unsafe_rows;
    a.missed += b.missed;
    a.inside_rows += b.inside_rows;
    a.false_alarms += b.false_alarms;
}

/// Characterises `robot` in `dir`, calibrates, estimates each trial with
/// `settings` and evaluates it against its truth; the files stay in `dir`.
pub fn judge(robot: &Robot, dir: &Path, settings: &Settings<f32>) -> Judgement {
    try_judge(robot, dir, settings).expect("calibrate")
}

/// As [`judge`], or calibrate's refusal of the robot's characterisation.
pub fn try_judge(
    robot: &Robot,
    dir: &Path,
    settings: &Settings<f32>,
) -> Result<Judgement, otosense::error::Error> {
    let (inflation, loading) = robot.characterise(dir);
    let calibration = dir.join("calibration.toml");
    calibrate::run(&inflation, &loading, None, &calibration)?;
    Ok(judge_trials(
        &calibration,
        &robot.trials(dir),
        dir,
        settings,
    ))
}

/// Estimates each of `trials` (with reference deflections) with
/// `calibration` and `settings` into `dir`, and evaluates them together.
pub fn judge_trials(
    calibration: &Path,
    trials: &[PathBuf],
    dir: &Path,
    settings: &Settings<f32>,
) -> Judgement {
    let geometry = estimator_core::Geometry::paper();
    let empty = AlarmCheck {
        unsafe_rows: 0,
        missed: 0,
        inside_rows: 0,
        false_alarms: 0,
    };
    let (mut alarm, mut point_alarm) = (empty, empty);
    let (mut rows, mut covered, mut margin, mut squares, mut tip_rows) = (0, 0.0, 0.0, 0.0, 0.0);
    for (k, trial) in trials.iter().enumerate() {
        let output = dir.join(format!("{k}.estimates.csv"));
        estimate::run(calibration, trial, &output, settings, Zero::Auto).expect("estimate");
        let e: Evaluation =
            evaluate::evaluate(&output, trial, &geometry, settings).expect("evaluate");
        let (Some(b), Some(t), Some(a), Some(p)) = (e.bound, e.tip, e.alarm, e.point_alarm) else {
            panic!("{}: no bound or tip in the evaluation", trial.display());
        };
        rows += b.rows;
        covered += b.coverage * b.rows as f64;
        margin += b.mean_margin_mm * b.rows as f64;
        let n = e.rows as f64;
        squares += (t.mae * t.mae + t.sd * t.sd) * n;
        tip_rows += n;
        add(&mut alarm, &a);
        add(&mut point_alarm, &p);
    }
    Judgement {
        coverage: covered / rows as f64,
        mean_margin_mm: margin / rows as f64,
        tip_rms_mm: (squares / tip_rows).sqrt(),
        alarm,
        point_alarm,
    }
}

//! The calibration model: per actuator, where it sits, its ambient pressure,
//! `P_int(V)`, `a(V)`, `k(V)`, the volume range where they hold, its
//! contact noise floor and its error model. Serialisable (postcard for the device, TOML for
//! people) and checked before use.

use heapless::Vec;
use serde::{
    Deserialize, Deserializer, Serialize,
    de::{self, DeserializeSeed, SeqAccess, Visitor},
};

use crate::{
    MAX_ACTUATORS, Real,
    curve::{Curve, CurveError},
    error_model::{self, ErrorLevel, ErrorModelError, MAX_ERROR_LEVELS},
    geometry::{Geometry, GeometryError},
    hysteresis::{self, Hysteresis},
};

/// The version of the calibration model this code reads and writes, the
/// first field of the device's blob: 2 since the blob carries each
/// actuator's hysteresis model (version 1's does not, and decodes to its
/// version alone, which validation refuses).
pub const CALIBRATION_VERSION: u16 = 2;

/// The MPRLS0025PA's range, 0–25 psi absolute, in kPa.
pub const MPRLS0025PA_RANGE_KPA: [f64; 2] = [0.0, 172.369];

/// One actuator's calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Real")]
pub struct Actuator<T: Real> {
    /// Direction of the actuator in the robot's x-y plane (degrees).
    pub phi_deg: T,
    /// Axial offset from the robot's centre (mm, positive distal).
    pub z_mm: T,
    /// Absolute pressure at zero volume when calibrated (kPa).
    pub ambient_kpa: T,
    /// The largest volume of the free-inflation sweeps (µL).
    pub max_volume_ul: T,
    /// Volumes where `a` and `k` were characterised, `[lowest, highest]` (µL).
    pub volume_range_ul: [T; 2],
    /// Force that free-inflation pressure noise alone reads as (mN): the
    /// default contact threshold.
    pub noise_floor_mn: T,
    /// `P_int(V) − ambient`: free-inflation pressure above ambient (kPa).
    pub p_int_gauge_kpa: Curve<T>,
    /// `a(V)`: force per kPa of external pressure (mN/kPa).
    pub transmission_mn_per_kpa: Curve<T>,
    /// `k(V)`: stiffness along the actuator's axis (N/mm).
    pub stiffness_n_per_mm: Curve<T>,
    /// The errors measured at each loading level, by volume; empty in a
    /// calibration written before error models (its bounds are unknown).
    #[serde(default)]
    pub error_model: Vec<ErrorLevel<T>, MAX_ERROR_LEVELS>,
    /// How `P_int` departs from its mid-curve by the branch the membrane
    /// is on; none (all zero) where the sweeps showed none beyond their
    /// noise, or in a calibration written before hysteresis models. The
    /// device's blob always carries it (its step and the host's must see
    /// the same model); a file's `[actuator.hysteresis]` only where there
    /// is one.
    #[serde(default, serialize_with = "hysteresis::serialize_for_format")]
    pub hysteresis: Hysteresis<T>,
}

/// A whole robot's calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Real")]
pub struct Calibration<T: Real> {
    /// Must equal [`CALIBRATION_VERSION`].
    pub version: u16,
    /// Identifies this calibration on the device and in logs.
    pub id: u32,
    /// Readings outside `[min, max]` (kPa) are sensor faults.
    pub sensor_range_kpa: [T; 2],
    /// Actuators 1..n in order.
    pub actuators: Vec<Actuator<T>, MAX_ACTUATORS>,
}

/// Which part of a calibration is at fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    /// `phi_deg` or `z_mm`.
    Geometry,
    /// `ambient_kpa`.
    Ambient,
    /// `max_volume_ul` or `volume_range_ul`.
    VolumeRange,
    /// `noise_floor_mn`.
    NoiseFloor,
    /// `p_int_gauge_kpa`.
    InternalPressure,
    /// `transmission_mn_per_kpa`.
    Transmission,
    /// `stiffness_n_per_mm`.
    Stiffness,
    /// `error_model`.
    ErrorModel,
    /// `hysteresis`.
    Hysteresis,
}

impl Field {
    /// The field's name in the calibration file.
    pub fn name(self) -> &'static str {
        match self {
            Field::Geometry => "phi_deg/z_mm",
            Field::Ambient => "ambient_kpa",
            Field::VolumeRange => "volume_range_ul",
            Field::NoiseFloor => "noise_floor_mn",
            Field::InternalPressure => "p_int_gauge_kpa",
            Field::Transmission => "transmission_mn_per_kpa",
            Field::Stiffness => "stiffness_n_per_mm",
            Field::ErrorModel => "error_model",
            Field::Hysteresis => "hysteresis",
        }
    }
}

/// Why a calibration was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CalibrationError {
    /// Written by a different version of the model.
    Version(u16),
    /// No actuators.
    NoActuators,
    /// The sensor range is not finite and increasing.
    SensorRange,
    /// An actuator's field is malformed (actuator 1-based).
    Curve {
        /// Actuator, 1-based.
        actuator: usize,
        /// The curve at fault.
        field: Field,
        /// What is wrong with it.
        error: CurveError,
    },
    /// An actuator's number is not finite or out of its sane range.
    Value {
        /// Actuator, 1-based.
        actuator: usize,
        /// The field at fault.
        field: Field,
    },
    /// `a(V)` or `k(V)` is not positive somewhere in the valid range.
    NotPositive {
        /// Actuator, 1-based.
        actuator: usize,
        /// `Transmission` or `Stiffness`.
        field: Field,
        /// The smallest value found over the valid range.
        min: f64,
    },
    /// An actuator's error model is malformed (actuator 1-based).
    ErrorModel {
        /// Actuator, 1-based.
        actuator: usize,
        /// What is wrong with it.
        error: ErrorModelError,
    },
    /// The actuators' directions do not span the task space (`H` rank < 4).
    Geometry(GeometryError),
    /// `H Hᵀ` is singular: the actuators cannot resist every wrench.
    RankDeficient,
}

impl core::fmt::Display for CalibrationError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Version(v) => write!(
                f,
                "calibration version {v}, this program reads version {CALIBRATION_VERSION}"
            ),
            Self::NoActuators => write!(f, "no actuators"),
            Self::SensorRange => write!(f, "sensor_range_kpa must be finite and increasing"),
            Self::Curve {
                actuator,
                field,
                error,
            } => {
                let what = match error {
                    CurveError::Shape => "needs as many knots, values and slopes, at least one",
                    CurveError::NonFinite => "has a value that is not a finite number",
                    CurveError::Unordered => "knots must be strictly increasing",
                };
                write!(f, "actuator {actuator}: {} {what}", field.name())
            }
            Self::Value { actuator, field } => {
                write!(
                    f,
                    "actuator {actuator}: {} is not finite or out of range",
                    field.name()
                )
            }
            // The value is left out: formatting floats would double the
            // firmware's size for one message. `min` has it.
            Self::NotPositive {
                actuator, field, ..
            } => write!(
                f,
                "actuator {actuator}: {} must be > 0 over volume_range_ul",
                field.name()
            ),
            Self::ErrorModel { actuator, error } => {
                let what = match error {
                    ErrorModelError::Value => {
                        "has a value that is not finite, or a deviation below 0"
                    }
                    ErrorModelError::Unordered => "volumes must be strictly increasing",
                    ErrorModelError::AllZero => "every deviation is zero: no bound rests on that",
                };
                write!(f, "actuator {actuator}: error_model {what}")
            }
            Self::Geometry(GeometryError::Count) => write!(f, "too many actuators"),
            Self::Geometry(GeometryError::NonFinite(i)) => {
                write!(f, "actuator {}: phi_deg/z_mm not finite", i + 1)
            }
            Self::RankDeficient => write!(
                f,
                "the actuators' angles and offsets cannot resist every force and torque (H has rank < 4)"
            ),
        }
    }
}

impl<T: Real> Actuator<T> {
    /// Eq. 4: what the lumen adds to the pressure of a free membrane,
    /// `P_ext = P − ambient − P_int(V)` (kPa), at volume `volume_ul` and
    /// absolute pressure `pressure_kpa`.
    pub fn external_pressure_kpa(&self, ambient_kpa: T, volume_ul: T, pressure_kpa: T) -> T {
        pressure_kpa - ambient_kpa - self.p_int_gauge_kpa.eval(volume_ul)
    }

    fn validate(&self, actuator: usize) -> Result<(), CalibrationError> {
        let value = |field| CalibrationError::Value { actuator, field };
        let [lo, hi] = self.volume_range_ul;
        if !(self.ambient_kpa.is_finite() && self.ambient_kpa > T::zero()) {
            return Err(value(Field::Ambient));
        }
        let ordered = T::zero() <= lo && lo <= hi && hi <= self.max_volume_ul;
        if !(ordered && self.max_volume_ul.is_finite() && self.max_volume_ul > T::zero()) {
            return Err(value(Field::VolumeRange));
        }
        if !(self.noise_floor_mn.is_finite() && self.noise_floor_mn >= T::zero()) {
            return Err(value(Field::NoiseFloor));
        }
        let curves = [
            (Field::InternalPressure, &self.p_int_gauge_kpa),
            (Field::Transmission, &self.transmission_mn_per_kpa),
            (Field::Stiffness, &self.stiffness_n_per_mm),
        ];
        for (field, curve) in curves {
            curve.validate().map_err(|error| CalibrationError::Curve {
                actuator,
                field,
                error,
            })?;
        }
        error_model::validate(&self.error_model)
            .map_err(|error| CalibrationError::ErrorModel { actuator, error })?;
        self.hysteresis
            .validate()
            .map_err(|_| value(Field::Hysteresis))?;
        for (field, curve) in &curves[1..] {
            let (min, _) = curve.range_over(lo, hi);
            if !(min > T::zero()) {
                return Err(CalibrationError::NotPositive {
                    actuator,
                    field: *field,
                    min: min.to_f64(),
                });
            }
        }
        Ok(())
    }
}

impl<T: Real> Calibration<T> {
    /// Checks everything the estimate step relies on, and builds `H`.
    pub fn validate(&self) -> Result<Geometry<T>, CalibrationError> {
        if self.version != CALIBRATION_VERSION {
            return Err(CalibrationError::Version(self.version));
        }
        if self.actuators.is_empty() {
            return Err(CalibrationError::NoActuators);
        }
        let [pmin, pmax] = self.sensor_range_kpa;
        if !(pmin.is_finite() && pmax.is_finite() && pmin < pmax) {
            return Err(CalibrationError::SensorRange);
        }
        for (i, a) in self.actuators.iter().enumerate() {
            a.validate(i + 1)?;
        }
        let phi: Vec<T, MAX_ACTUATORS> = self.actuators.iter().map(|a| a.phi_deg).collect();
        let z: Vec<T, MAX_ACTUATORS> = self.actuators.iter().map(|a| a.z_mm).collect();
        let geometry = Geometry::new(&phi, &z).map_err(CalibrationError::Geometry)?;
        let probe = nalgebra::Vector4::zeros();
        if geometry.min_norm_forces(&probe).is_none() {
            return Err(CalibrationError::RankDeficient);
        }
        Ok(geometry)
    }

    /// No actuators and version 0: a buffer for [`Self::deserialize_into`]
    /// to fill, which validation refuses as it is.
    pub const fn empty(sensor_range_kpa: [T; 2]) -> Self {
        Self {
            version: 0,
            id: 0,
            sensor_range_kpa,
            actuators: Vec::new(),
        }
    }

    /// Decodes a calibration from a sequence format (postcard, the
    /// device's) into `place`, one actuator at a time, so that the stack
    /// holds one actuator rather than whole calibrations as the derived
    /// `Deserialize` moves them (a device's stack is small). The derive's
    /// fields in its order; of another [`CALIBRATION_VERSION`], the version
    /// alone (validation refuses it). On an error `place` is left partly
    /// written: decode again before use.
    pub fn deserialize_into<'de, D: Deserializer<'de>>(
        deserializer: D,
        place: &mut Self,
    ) -> Result<(), D::Error> {
        deserializer.deserialize_struct("Calibration", FIELDS, InPlace(place))
    }

    /// Converts to another scalar type (the device keeps `f32`).
    pub fn cast<U: Real>(&self) -> Calibration<U> {
        let c = |x: T| U::of(x.to_f64());
        Calibration {
            version: self.version,
            id: self.id,
            sensor_range_kpa: self.sensor_range_kpa.map(c),
            actuators: self
                .actuators
                .iter()
                .map(|a| Actuator {
                    phi_deg: c(a.phi_deg),
                    z_mm: c(a.z_mm),
                    ambient_kpa: c(a.ambient_kpa),
                    max_volume_ul: c(a.max_volume_ul),
                    volume_range_ul: a.volume_range_ul.map(c),
                    noise_floor_mn: c(a.noise_floor_mn),
                    p_int_gauge_kpa: a.p_int_gauge_kpa.cast(),
                    transmission_mn_per_kpa: a.transmission_mn_per_kpa.cast(),
                    stiffness_n_per_mm: a.stiffness_n_per_mm.cast(),
                    error_model: a.error_model.iter().map(ErrorLevel::cast).collect(),
                    hysteresis: a.hysteresis.cast(),
                })
                .collect(),
        }
    }
}

/// A [`Calibration`]'s fields, in the order the derive encodes them.
const FIELDS: &[&str] = &["version", "id", "sensor_range_kpa", "actuators"];

/// [`Calibration::deserialize_into`]'s visitor: the fields in order, the
/// actuators pushed as they come.
struct InPlace<'a, T: Real>(&'a mut Calibration<T>);

impl<'de, T: Real> Visitor<'de> for InPlace<'_, T> {
    type Value = ();

    fn expecting(&self, f: &mut core::fmt::Formatter) -> core::fmt::Result {
        f.write_str("a calibration: version, id, sensor range, actuators")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        let short = |i| de::Error::invalid_length(i, &"4 calibration fields");
        self.0.version = seq.next_element()?.ok_or_else(|| short(0))?;
        self.0.actuators.clear();
        // Another version's fields are not this one's: read as these, they
        // could be anything. Its version alone says why it is refused.
        if self.0.version != CALIBRATION_VERSION {
            return Ok(());
        }
        self.0.id = seq.next_element()?.ok_or_else(|| short(1))?;
        self.0.sensor_range_kpa = seq.next_element()?.ok_or_else(|| short(2))?;
        seq.next_element_seed(Actuators(&mut self.0.actuators))?
            .ok_or_else(|| short(3))
    }
}

/// The actuators of [`InPlace`], pushed one by one.
struct Actuators<'a, T: Real>(&'a mut Vec<Actuator<T>, MAX_ACTUATORS>);

impl<'de, T: Real> DeserializeSeed<'de> for Actuators<'_, T> {
    type Value = ();

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<(), D::Error> {
        deserializer.deserialize_seq(self)
    }
}

impl<'de, T: Real> Visitor<'de> for Actuators<'_, T> {
    type Value = ();

    fn expecting(&self, f: &mut core::fmt::Formatter) -> core::fmt::Result {
        write!(f, "at most {MAX_ACTUATORS} actuators")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        while let Some(actuator) = seq.next_element::<Actuator<T>>()? {
            if self.0.push(actuator).is_err() {
                return Err(de::Error::invalid_length(MAX_ACTUATORS + 1, &self));
            }
        }
        Ok(())
    }
}

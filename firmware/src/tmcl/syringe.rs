//! Syringe pump geometry and mounting: microsteps to fluid volume.

/// A syringe pump as the rig has it: the volume per microstep from the
/// mechanics, and how the pump is mounted — which way its motor turns to
/// fill, and the volume at actual position 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyringeGeometry {
    /// Fluid volume displaced per microstep, µL.
    pub ul_per_microstep: f32,
    /// -1 when the actuator's volume grows as the position falls (a pump
    /// mounted the other way round, or a motor wired in reverse); any
    /// other value counts as +1.
    pub sign: i8,
    /// Volume at actual position 0 (where the pump was referenced), µL.
    pub offset_ul: f32,
}

impl SyringeGeometry {
    /// From a calibrated volume per microstep, filling with the position
    /// and empty at 0.
    pub const fn new(ul_per_microstep: f32) -> Self {
        Self {
            ul_per_microstep,
            sign: 1,
            offset_ul: 0.0,
        }
    }

    /// From the mechanics: a plunger of bore `bore_mm` driven by a lead
    /// screw advancing `lead_mm_per_rev` per turn of a motor with
    /// `steps_per_rev` full steps, each split into `microsteps`.
    ///
    /// µL/microstep = π (bore/2)² · lead / (steps · microsteps), since
    /// 1 mm³ = 1 µL.
    pub fn from_mechanics(
        bore_mm: f32,
        lead_mm_per_rev: f32,
        steps_per_rev: u16,
        microsteps: u16,
    ) -> Self {
        let radius = bore_mm / 2.0;
        let ul_per_rev = core::f32::consts::PI * radius * radius * lead_mm_per_rev;
        let microsteps_per_rev = f32::from(steps_per_rev) * f32::from(microsteps);
        Self::new(ul_per_rev / microsteps_per_rev)
    }

    /// The same pump mounted with `sign` (see [`sign`](Self::sign)) and
    /// `offset_ul` at position 0.
    #[must_use]
    pub const fn mounted(self, sign: i8, offset_ul: f32) -> Self {
        Self {
            sign,
            offset_ul,
            ..self
        }
    }

    /// +1.0 or -1.0, from [`sign`](Self::sign).
    fn direction(&self) -> f32 {
        if self.sign < 0 { -1.0 } else { 1.0 }
    }

    /// Fluid volume at `microsteps` of actual position, µL.
    pub fn volume_ul(&self, microsteps: i32) -> f32 {
        self.offset_ul + self.direction() * microsteps as f32 * self.ul_per_microstep
    }

    /// The actual position at which the pump holds `volume_ul`, microsteps
    /// (unrounded): the inverse of [`volume_ul`](Self::volume_ul), in f64
    /// for a simulated module that tracks the true volume.
    pub fn microsteps_for_ul(&self, volume_ul: f64) -> f64 {
        let ul_per_microstep = f64::from(self.direction() * self.ul_per_microstep);
        (volume_ul - f64::from(self.offset_ul)) / ul_per_microstep
    }

    /// The flow at `microsteps_per_s`, µL/s: e.g. the fastest the pump can
    /// fill or empty at the module's maximum velocity.
    pub fn flow_ul_per_s(&self, microsteps_per_s: u32) -> f32 {
        microsteps_per_s as f32 * self.ul_per_microstep.abs()
    }
}

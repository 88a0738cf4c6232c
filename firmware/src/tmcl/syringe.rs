//! Syringe pump geometry: microsteps to fluid volume.

/// Syringe pump geometry: microsteps to fluid volume.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyringeGeometry {
    /// Fluid volume displaced per microstep, µL.
    pub ul_per_microstep: f32,
}

impl SyringeGeometry {
    /// From a calibrated volume per microstep.
    pub const fn new(ul_per_microstep: f32) -> Self {
        Self { ul_per_microstep }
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

    /// Fluid volume at `microsteps` of actual position, µL. The sign follows
    /// the position's; which direction fills is the configuration's.
    pub fn volume_ul(&self, microsteps: i32) -> f32 {
        microsteps as f32 * self.ul_per_microstep
    }
}

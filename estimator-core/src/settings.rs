//! What the operator may change: the contact threshold, the alarm's
//! geometry and its confidence. One value, with its defaults and its check here and nowhere
//! else, so that the device, the offline replay and the host's flags agree.

use serde::{Deserialize, Serialize};

use crate::Real;

/// The settings of the estimate and the alarm that are not properties of
/// the robot. The device runs with one, `estimate` replays with one, and
/// `otosense settings` sends one (as `Settings<f32>` on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Real")]
pub struct Settings<T: Real> {
    /// Contact threshold for every actuator (mN); `None` uses each
    /// actuator's calibrated noise floor. `Some(0)` is the paper's rule.
    pub contact_threshold_mn: Option<T>,
    /// Needle tip's distance beyond the robot's centre (mm).
    pub lever_mm: T,
    /// Tip deflection above this is unsafe (mm).
    pub admissible_radius_mm: T,
    /// The alarm falls only with the tip this far inside the radius (mm).
    pub clear_margin_mm: T,
    /// The alarm's confidence as a one-sided normal quantile: the alarm
    /// rises when the tip's estimate plus this many of its standard
    /// deviations (along the tip's direction) crosses the radius. 1.645 is
    /// 95 %, 3.09 is 99.9 %; 0 puts the alarm nearly on the point estimate.
    /// Settings written before it existed read as the default.
    #[serde(default = "default_alarm_z")]
    pub alarm_z: T,
    /// Whether the estimate uses the rows' history ([`crate::filter`]);
    /// off, each row's estimate is its own (INTERFACES.md §6.2). Settings
    /// written before it existed read as on.
    #[serde(default = "default_filter")]
    pub filter: bool,
}

fn default_filter() -> bool {
    true
}

fn default_alarm_z<T: Real>() -> T {
    T::of(DEFAULT_ALARM_Z)
}

/// The default lever: the robot in the middle of a 25 mm ear canal.
pub const DEFAULT_LEVER_MM: f64 = 12.5;
/// The default admissible radius on the eardrum.
pub const DEFAULT_ADMISSIBLE_RADIUS_MM: f64 = 1.45;
/// The default clear margin: a few times the tip's noise, so that noise at
/// the boundary does not make the alarm chatter.
pub const DEFAULT_CLEAR_MARGIN_MM: f64 = 0.05;
/// The default alarm confidence: the 95 % bound of the files and the
/// screen. No unsafe row went without the alarm from z = 0.5 up on the
/// sample and the robots of `tests/src/robots.rs`; false alarms grow with
/// z, beyond 2 % of safe rows on 3×-noise robots from z ≈ 2
/// (`docs/interfaces.md`, "Device settings and the alarm").
pub const DEFAULT_ALARM_Z: f64 = crate::bound::TIP_BOUND_Z;
/// The largest alarm confidence accepted: beyond, the normal tails the
/// bound assumes say nothing any more.
pub const MAX_ALARM_Z: f64 = 10.0;

impl<T: Real> Default for Settings<T> {
    fn default() -> Self {
        Self {
            contact_threshold_mn: None,
            lever_mm: T::of(DEFAULT_LEVER_MM),
            admissible_radius_mm: T::of(DEFAULT_ADMISSIBLE_RADIUS_MM),
            clear_margin_mm: T::of(DEFAULT_CLEAR_MARGIN_MM),
            alarm_z: default_alarm_z(),
            filter: default_filter(),
        }
    }
}

/// Why settings were refused; its text is what the device answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SettingsError {
    /// The contact threshold is not finite or negative.
    Threshold,
    /// The lever is not finite or negative.
    Lever,
    /// The admissible radius is not finite and positive.
    Radius,
    /// The clear margin is not finite, negative, or not below the radius
    /// (the alarm could then never fall).
    ClearMargin,
    /// The alarm confidence is not finite or outside `0..=MAX_ALARM_Z`.
    AlarmZ,
}

impl core::fmt::Display for SettingsError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::Threshold => "contact threshold must be a finite number ≥ 0 mN",
            Self::Lever => "lever must be a finite number ≥ 0 mm",
            Self::Radius => "admissible radius must be a finite number > 0 mm",
            Self::ClearMargin => "alarm clear margin must be ≥ 0 and below the radius",
            Self::AlarmZ => "alarm z must be a finite number from 0 to 10",
        })
    }
}

impl<T: Real> Settings<T> {
    /// Checks that every setting is usable (NaN fails every check).
    pub fn validate(&self) -> Result<(), SettingsError> {
        let finite_nonneg = |x: T| x.is_finite() && x >= T::zero();
        if let Some(t) = self.contact_threshold_mn
            && !finite_nonneg(t)
        {
            return Err(SettingsError::Threshold);
        }
        if !finite_nonneg(self.lever_mm) {
            return Err(SettingsError::Lever);
        }
        if !(self.admissible_radius_mm.is_finite() && self.admissible_radius_mm > T::zero()) {
            return Err(SettingsError::Radius);
        }
        let margin = self.clear_margin_mm;
        if !(finite_nonneg(margin) && margin < self.admissible_radius_mm) {
            return Err(SettingsError::ClearMargin);
        }
        let z = self.alarm_z;
        if !(finite_nonneg(z) && z <= T::of(MAX_ALARM_Z)) {
            return Err(SettingsError::AlarmZ);
        }
        Ok(())
    }

    /// The same settings in another precision.
    pub fn cast<U: Real>(&self) -> Settings<U> {
        Settings {
            contact_threshold_mn: self.contact_threshold_mn.map(|t| U::of(t.to_f64())),
            lever_mm: U::of(self.lever_mm.to_f64()),
            admissible_radius_mm: U::of(self.admissible_radius_mm.to_f64()),
            clear_margin_mm: U::of(self.clear_margin_mm.to_f64()),
            alarm_z: U::of(self.alarm_z.to_f64()),
            filter: self.filter,
        }
    }
}

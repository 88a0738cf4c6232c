//! Flags that several subcommands share, parsed once: the device's
//! settings (`estimate`, `plot`, `evaluate`, `sim`, `settings`, `flash`)
//! and the port of a device (`monitor`, `settings`, `calibration upload`).

use estimator_core::{
    Settings,
    settings::{
        DEFAULT_ADMISSIBLE_RADIUS_MM, DEFAULT_ALARM_Z, DEFAULT_CLEAR_MARGIN_MM, DEFAULT_LEVER_MM,
    },
};

/// The device's settings, with the device's defaults.
#[derive(Debug, Clone, Copy, clap::Args)]
pub struct SettingsArgs {
    /// Contact threshold for every actuator, mN; default: each actuator's
    /// calibrated noise floor (0 is the paper's rule).
    #[arg(long, value_name = "MN", allow_negative_numbers = true)]
    pub contact_threshold_mn: Option<f32>,
    /// Needle tip's distance beyond the robot's centre, mm.
    #[arg(long, value_name = "MM", default_value_t = DEFAULT_LEVER_MM as f32, allow_negative_numbers = true)]
    pub lever_mm: f32,
    /// Tip deflection above which the alarm is raised, mm.
    #[arg(long, value_name = "MM", default_value_t = DEFAULT_ADMISSIBLE_RADIUS_MM as f32, allow_negative_numbers = true)]
    pub admissible_radius_mm: f32,
    /// The alarm falls only with the tip this far inside the radius, mm.
    #[arg(long, value_name = "MM", default_value_t = DEFAULT_CLEAR_MARGIN_MM as f32, allow_negative_numbers = true)]
    pub clear_margin_mm: f32,
    /// The alarm's confidence: it rises when the tip plus this many of its
    /// standard deviations crosses the radius (1.645: 95 %, 3.09: 99.9 %).
    #[arg(long, value_name = "Z", default_value_t = DEFAULT_ALARM_Z as f32, allow_negative_numbers = true)]
    pub alarm_z: f32,
    /// Whether the estimate uses the rows' history (a filter over the
    /// per-row estimates); off gives each row's own estimate.
    #[arg(long, value_name = "ON|OFF", default_value = "on")]
    pub filter: Switch,
}

/// A setting that is on or off.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Switch {
    /// On.
    On,
    /// Off.
    Off,
}

impl SettingsArgs {
    /// The settings, checked exactly as the device checks them; the error
    /// is the device's reason.
    pub fn settings(&self) -> Result<Settings<f32>, String> {
        let settings = Settings {
            contact_threshold_mn: self.contact_threshold_mn,
            lever_mm: self.lever_mm,
            admissible_radius_mm: self.admissible_radius_mm,
            clear_margin_mm: self.clear_margin_mm,
            alarm_z: self.alarm_z,
            filter: self.filter == Switch::On,
        };
        settings
            .validate()
            .map(|()| settings)
            .map_err(|e| format!("the device would refuse these settings: {e}"))
    }
}

/// Which device to talk to.
#[derive(Debug, Clone, clap::Args)]
pub struct PortArgs {
    /// Serial port or pseudo-terminal; default: the Teensy, found by USB id 16C0:0483.
    #[arg(long, value_name = "PATH")]
    pub port: Option<String>,
    /// Baud rate (the Teensy's USB serial ignores it).
    #[arg(long, value_name = "B", default_value_t = 115_200)]
    pub baud: u32,
}

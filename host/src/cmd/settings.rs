//! `otosense settings`: change the device's contact threshold and alarm at
//! run time, and wait for its acknowledgement or its reason for refusing.
//! They are checked here first exactly as the device checks them
//! ([`estimator_core::Settings::validate`]), so that a typo is caught before
//! anything is sent.

use std::{io::Write, time::Instant};

use protocol::{DeviceMessage, HostMessage, Settings};

use crate::{
    error::{Error, Result},
    link::exchange::Exchange,
    screen::display::printable,
};

/// Runs `settings`: sends `settings` and waits for the verdict.
pub fn run(settings: &Settings, port: Option<&str>, baud: u32) -> Result<()> {
    let started = Instant::now();
    let mut device = Exchange::open(port, baud)?;
    device.send(&HostMessage::SetSettings(*settings))?;
    let verdict = device.answer(|m| {
        matches!(
            m,
            DeviceMessage::SettingsAck | DeviceMessage::SettingsRefused { .. }
        )
    })?;
    match verdict {
        Some(DeviceMessage::SettingsAck) => {
            let threshold = settings
                .contact_threshold_mn
                .map_or("each actuator's noise floor".to_string(), |t| {
                    format!("{t} mN")
                });
            let _ = writeln!(
                std::io::stdout(),
                "settings in use on {}: contact threshold {threshold}, lever {} mm, \
                 admissible radius {} mm, alarm clear margin {} mm, alarm z {} ({:.2} s)",
                device.path(),
                settings.lever_mm,
                settings.admissible_radius_mm,
                settings.clear_margin_mm,
                settings.alarm_z,
                started.elapsed().as_secs_f64()
            );
            Ok(())
        }
        Some(DeviceMessage::SettingsRefused { detail }) => Err(Error::Device(format!(
            "{}: the device refused the settings: {}",
            device.path(),
            printable(&detail)
        ))),
        _ => Err(device.silent("the settings")),
    }
}

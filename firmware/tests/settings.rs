//! The host's settings as the device takes them: whole or not at all, with
//! the device's own condition bound and clear cycles kept.

use estimator_core::{Settings, SettingsError};
use firmware::{
    alarm::AlarmConfig,
    device::{SettingsRefusal, accept_settings},
};

fn host(threshold: Option<f32>, lever: f32, radius: f32, margin: f32) -> protocol::Settings {
    protocol::Settings {
        contact_threshold_mn: threshold,
        lever_mm: lever,
        admissible_radius_mm: radius,
        alarm_clear_margin_mm: margin,
    }
}

fn device() -> (Settings<f32>, AlarmConfig) {
    let settings = Settings {
        max_condition: 500.0,
        ..Settings::default()
    };
    let alarm = AlarmConfig {
        clear_margin_mm: 0.05,
        clear_cycles: 7,
    };
    (settings, alarm)
}

#[test]
fn accepted_settings_keep_what_the_host_does_not_set() {
    let (settings, alarm) = device();
    let (new, new_alarm) =
        accept_settings(&host(Some(12.0), 20.0, 2.0, 0.3), &settings, &alarm).unwrap();
    assert_eq!(
        new,
        Settings {
            contact_threshold_mn: Some(12.0),
            lever_mm: 20.0,
            admissible_radius_mm: 2.0,
            max_condition: 500.0,
        }
    );
    assert_eq!(
        new_alarm,
        AlarmConfig {
            clear_margin_mm: 0.3,
            clear_cycles: 7
        }
    );
    // No threshold: the calibrated noise floors.
    let (new, _) = accept_settings(&host(None, 0.0, 1.45, 0.0), &settings, &alarm).unwrap();
    assert_eq!(new.contact_threshold_mn, None);
}

#[test]
fn each_bad_setting_is_refused_with_its_reason() {
    let (settings, alarm) = device();
    let refused = |s: protocol::Settings| accept_settings(&s, &settings, &alarm).unwrap_err();
    let invalid = SettingsRefusal::Invalid;
    assert_eq!(
        refused(host(Some(-1.0), 12.5, 1.45, 0.05)),
        invalid(SettingsError::Threshold)
    );
    assert_eq!(
        refused(host(Some(f32::NAN), 12.5, 1.45, 0.05)),
        invalid(SettingsError::Threshold)
    );
    assert_eq!(
        refused(host(None, f32::INFINITY, 1.45, 0.05)),
        invalid(SettingsError::Lever)
    );
    assert_eq!(
        refused(host(None, 12.5, 0.0, 0.0)),
        invalid(SettingsError::Radius)
    );
    for margin in [-0.01, f32::NAN, 1.45, 2.0] {
        assert_eq!(
            refused(host(None, 12.5, 1.45, margin)),
            SettingsRefusal::ClearMargin,
            "margin {margin}"
        );
    }
}

#[test]
fn every_reason_fits_the_wire_whole() {
    let reasons = [
        SettingsRefusal::Invalid(SettingsError::Threshold),
        SettingsRefusal::Invalid(SettingsError::Lever),
        SettingsRefusal::Invalid(SettingsError::Radius),
        SettingsRefusal::Invalid(SettingsError::Condition),
        SettingsRefusal::ClearMargin,
    ];
    for reason in reasons {
        let text = reason.to_string();
        assert!(text.len() <= protocol::REFUSE_DETAIL_MAX, "{text}");
    }
}

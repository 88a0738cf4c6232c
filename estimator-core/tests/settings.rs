//! The settings check: every bad value refused with its own reason, NaN
//! included, and the defaults accepted.

use estimator_core::{Settings, SettingsError};

fn settings(threshold: Option<f32>, lever: f32, radius: f32, margin: f32) -> Settings<f32> {
    Settings {
        contact_threshold_mn: threshold,
        lever_mm: lever,
        admissible_radius_mm: radius,
        clear_margin_mm: margin,
        alarm_z: 3.0,
        filter: true,
    }
}

#[test]
fn the_defaults_and_the_papers_threshold_are_accepted() {
    assert_eq!(Settings::<f32>::default().validate(), Ok(()));
    assert_eq!(settings(Some(0.0), 0.0, 1.45, 0.0).validate(), Ok(()));
    assert_eq!(settings(None, 20.0, 2.0, 0.3).validate(), Ok(()));
}

#[test]
fn each_bad_setting_is_refused_with_its_reason() {
    let refused = |s: Settings<f32>| s.validate().unwrap_err();
    for t in [-1.0, f32::NAN, f32::INFINITY] {
        assert_eq!(
            refused(settings(Some(t), 12.5, 1.45, 0.05)),
            SettingsError::Threshold
        );
    }
    for lever in [-0.1, f32::NAN, f32::INFINITY] {
        assert_eq!(
            refused(settings(None, lever, 1.45, 0.05)),
            SettingsError::Lever
        );
    }
    for radius in [0.0, -1.0, f32::NAN, f32::INFINITY] {
        assert_eq!(
            refused(settings(None, 12.5, radius, 0.0)),
            SettingsError::Radius
        );
    }
    // A margin at or beyond the radius would keep the alarm up for ever.
    for margin in [-0.01, f32::NAN, 1.45, 2.0] {
        assert_eq!(
            refused(settings(None, 12.5, 1.45, margin)),
            SettingsError::ClearMargin,
            "margin {margin}"
        );
    }
    for z in [-0.5, f32::NAN, f32::INFINITY, 10.5] {
        let s = Settings {
            alarm_z: z,
            ..Settings::default()
        };
        assert_eq!(refused(s), SettingsError::AlarmZ, "z {z}");
    }
}

#[test]
fn every_reason_fits_the_devices_refusal() {
    use estimator_core::SettingsError::*;
    for e in [Threshold, Lever, Radius, ClearMargin, AlarmZ] {
        // `SettingsRefused` carries at most 64 bytes of detail.
        assert!(e.to_string().len() <= 64, "{e}");
    }
}

#[test]
fn the_alarm_confidence_spans_the_point_estimate_to_ten_sigma() {
    for z in [0.0, 1.645, 10.0] {
        let s = Settings::<f32> {
            alarm_z: z,
            ..Settings::default()
        };
        assert_eq!(s.validate(), Ok(()), "z {z}");
    }
}

#[test]
fn cast_keeps_every_value() {
    let s = settings(Some(12.0), 20.0, 2.0, 0.3).cast::<f64>();
    assert_eq!(s.contact_threshold_mn, Some(12.0));
    assert_eq!((s.lever_mm, s.admissible_radius_mm), (20.0, 2.0));
    assert!((s.clear_margin_mm - 0.3).abs() < 1e-7);
    assert_eq!(s.alarm_z, 3.0);
}

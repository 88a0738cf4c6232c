//! Microsteps to µL.

use firmware::tmcl::SyringeGeometry;

#[test]
fn syringe_geometry_from_mechanics() {
    // Bore 10 mm, lead 1 mm/rev: π·5²·1 = 78.5398 mm³ = µL per rev, over
    // 200 full steps × 16 microsteps = 3200 microsteps.
    let geometry = SyringeGeometry::from_mechanics(10.0, 1.0, 200, 16);
    let expected = core::f32::consts::PI * 25.0 / 3200.0;
    assert!((geometry.ul_per_microstep - expected).abs() < 1e-9);
    assert!((geometry.ul_per_microstep - 0.024_543_69).abs() < 1e-7);
    assert!((geometry.volume_ul(3200) - 78.539_82).abs() < 1e-3);
    assert!((geometry.volume_ul(-6400) + 157.079_63).abs() < 1e-3);
    assert_eq!(geometry.volume_ul(0), 0.0);
    // Calibrated directly.
    let calibrated = SyringeGeometry::new(0.01);
    assert!((calibrated.volume_ul(76_000) - 760.0).abs() < 1e-2);
}

#[test]
fn a_pump_mounted_in_reverse_with_an_offset() {
    let geometry = SyringeGeometry::from_mechanics(10.0, 1.0, 200, 16);
    assert_eq!((geometry.sign, geometry.offset_ul), (1, 0.0));
    // Referenced with 100 µL in the actuator, filling as the position falls.
    let mounted = geometry.mounted(-1, 100.0);
    assert_eq!(mounted.ul_per_microstep, geometry.ul_per_microstep);
    assert_eq!(mounted.volume_ul(0), 100.0);
    assert!((mounted.volume_ul(-3200) - 178.539_82).abs() < 1e-3);
    assert!((mounted.volume_ul(3200) - 21.460_18).abs() < 1e-3);
    // Any sign but a negative one fills with the position.
    assert_eq!(
        geometry.mounted(0, 5.0).volume_ul(3200),
        5.0 + geometry.volume_ul(3200)
    );
    assert_eq!(
        geometry.mounted(-7, 0.0).volume_ul(3200),
        -geometry.volume_ul(3200)
    );
}

#[test]
fn microsteps_for_a_volume_invert_the_volume() {
    let plain = SyringeGeometry::new(0.01);
    assert!((plain.microsteps_for_ul(760.0) - 76_000.0).abs() < 1e-2);
    let mounted = SyringeGeometry::new(0.01).mounted(-1, 100.0);
    assert!((mounted.microsteps_for_ul(100.0)).abs() < 1e-9);
    assert!((mounted.microsteps_for_ul(150.0) + 5_000.0).abs() < 1e-3);
    for microsteps in [-76_000, -1, 0, 1, 51_200] {
        let back = mounted.microsteps_for_ul(f64::from(mounted.volume_ul(microsteps)));
        assert!((back - f64::from(microsteps)).abs() < 0.5, "{microsteps}");
    }
}

#[test]
fn flow_at_the_maximum_velocity() {
    // The rig's syringe: 1.63e-4 µL per microstep.
    let rig = SyringeGeometry::from_mechanics(4.61, 0.5, 200, 256);
    assert!((rig.flow_ul_per_s(51_200) - 8.345).abs() < 1e-3);
    // The TMCM-6214's ceiling moves 1.3 mL/s through it.
    assert!((rig.flow_ul_per_s(7_999_774) - 1_303.9).abs() < 0.5);
    // The same whichever way the pump is mounted.
    let reversed = rig.mounted(-1, 0.0);
    assert_eq!(reversed.flow_ul_per_s(51_200), rig.flow_ul_per_s(51_200));
    assert_eq!(rig.flow_ul_per_s(0), 0.0);
}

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

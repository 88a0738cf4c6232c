//! Curves: Hermite evaluation, clamping, PCHIP and validation.

mod common;

use estimator_core::{Curve, curve::CurveError};
use proptest::prelude::*;

#[test]
fn two_knots_reproduce_a_cubic_exactly() {
    let c = [1.5, -0.2, 0.03, -0.001];
    let curve = common::cubic(-3.0, 7.0, c);
    for i in 0..=100 {
        let x = -3.0 + 0.1 * f64::from(i);
        let y = c[0] + x * (c[1] + x * (c[2] + x * c[3]));
        assert!((curve.eval(x) - y).abs() < 1e-12, "x = {x}");
    }
}

#[test]
fn held_constant_beyond_the_ends_and_nan_in_nan_out() {
    let curve = common::cubic(0.0, 10.0, [1.0, 1.0, 0.0, 0.0]);
    assert_eq!(curve.eval(-5.0), 1.0);
    assert_eq!(curve.eval(50.0), 11.0);
    assert_eq!(curve.eval(f64::NEG_INFINITY), 1.0);
    assert_eq!(curve.eval(f64::INFINITY), 11.0);
    assert!(curve.eval(f64::NAN).is_nan());
    let empty = Curve::<f64> {
        knots: Default::default(),
        values: Default::default(),
        slopes: Default::default(),
    };
    assert!(empty.eval(1.0).is_nan());
    assert_eq!(Curve::constant(3.0, 4.0).eval(-1e9), 4.0);
}

#[test]
fn validation_names_the_fault() {
    let mut c = common::cubic(0.0, 1.0, [0.0; 4]);
    assert_eq!(c.validate(), Ok(()));
    c.knots[1] = 0.0;
    assert_eq!(c.validate(), Err(CurveError::Unordered));
    c.knots[1] = f64::NAN;
    assert_eq!(c.validate(), Err(CurveError::NonFinite));
    c.slopes.pop();
    assert_eq!(c.validate(), Err(CurveError::Shape));
}

#[test]
fn pchip_matches_scipy() {
    // scipy.interpolate.PchipInterpolator([0, 1, 2, 4], [0, 1, 1.5, 1.6])(…)
    let x = [0.0, 1.0, 2.0, 4.0];
    let y = [0.0, 1.0, 1.5, 1.6];
    let p = Curve::pchip(&x, &y).unwrap();
    let expected: [(f64, f64); 3] = [
        (0.5, 0.5729166666666667),
        (1.5, 1.3208333333333333),
        (3.0, 1.575),
    ];
    for (xi, yi) in expected {
        assert!(
            (p.eval(xi) - yi).abs() < 1e-6,
            "{xi}: {} vs {yi}",
            p.eval(xi)
        );
    }
}

proptest! {
    #[test]
    fn pchip_is_exact_at_points_and_keeps_monotone_data_monotone(
        steps in proptest::collection::vec((0.1f64..5.0, 0.0f64..3.0), 1..10),
    ) {
        let mut x = vec![0.0];
        let mut y = vec![1.0];
        for (dx, dy) in &steps {
            x.push(x.last().unwrap() + dx);
            y.push(y.last().unwrap() + dy);
        }
        let p = Curve::pchip(&x, &y).unwrap();
        for (xi, yi) in x.iter().zip(&y) {
            prop_assert!((p.eval(*xi) - yi).abs() < 1e-9);
        }
        let (lo, hi) = (x[0], *x.last().unwrap());
        let mut prev = p.eval(lo);
        for i in 1..=400 {
            let v = p.eval(lo + (hi - lo) * f64::from(i) / 400.0);
            prop_assert!(v >= prev - 1e-9, "not monotone");
            prev = v;
        }
    }
}

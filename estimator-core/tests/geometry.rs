//! The actuation matrix against the paper (eqs. 1–3, 6, 8–9).

mod common;

use estimator_core::{Geometry, Ldlt4};
use nalgebra::{Matrix4, Vector4};
use proptest::prelude::*;

#[test]
fn paper_geometry_reproduces_eq_3() {
    let r = 3.5;
    let s = 3f64.sqrt() / 2.0;
    let eq3 = [
        [0.0, 1.0, -r, 0.0],
        [-s, -0.5, 0.5 * r, -s * r],
        [s, -0.5, 0.5 * r, s * r],
        [0.0, -1.0, -r, 0.0],
        [s, 0.5, 0.5 * r, -s * r],
        [-s, 0.5, 0.5 * r, s * r],
    ];
    let g = Geometry::<f64>::paper();
    assert_eq!(g.len(), 6);
    for (i, row) in eq3.iter().enumerate() {
        let h = g.row(i).unwrap();
        for c in 0..4 {
            assert!(
                (h[c] - row[c]).abs() < 1e-12,
                "row {i} col {c}: {} vs {}",
                h[c],
                row[c]
            );
        }
    }
}

#[test]
fn equal_forces_make_no_wrench() {
    // H·1 = 0: a balanced preload is invisible in the wrench.
    let w = Geometry::<f64>::paper().wrench(&[450.0; 6]);
    assert!(w.norm() < 1e-9, "{w}");
}

#[test]
fn min_norm_forces_carry_the_wrench_and_ignore_preload() {
    let g = Geometry::<f64>::paper();
    let f = [450.0, 470.0, 430.0, 455.0, 440.0, 460.0];
    let w = g.wrench(&f);
    let split = g.min_norm_forces(&w).unwrap();
    assert!((g.wrench(&split) - w).norm() < 1e-9);
    // The split is orthogonal to the preload direction: it sums to zero.
    assert!(split.iter().sum::<f64>().abs() < 1e-9);
}

#[test]
fn a_planar_robot_cannot_resist_torque() {
    // All actuators in one ring: no lever for tx, ty.
    let g = Geometry::<f64>::new(&[0.0, 120.0, 240.0], &[0.0; 3]).unwrap();
    assert!(
        g.min_norm_forces(&Vector4::new(1.0, 0.0, 0.0, 0.0))
            .is_none()
    );
}

fn geometry_strategy() -> impl Strategy<Value = (Vec<f64>, Vec<f64>)> {
    (4usize..=8).prop_flat_map(|n| {
        (
            proptest::collection::vec(0.0f64..360.0, n),
            proptest::collection::vec(-6.0f64..6.0, n),
        )
    })
}

proptest! {
    #[test]
    fn stiffness_is_symmetric_positive_definite(
        k in proptest::collection::vec(0.01f64..2.0, 6),
    ) {
        let g = Geometry::<f64>::paper();
        let m = g.stiffness(&k);
        prop_assert!((m - m.transpose()).norm() < 1e-12);
        let eig = m.symmetric_eigenvalues();
        prop_assert!(eig.iter().all(|&l| l > 0.0), "{eig}");
        prop_assert!(Ldlt4::factor(&m).is_some());
    }

    #[test]
    fn round_trip_u_q_f_w_u(
        (phi, z) in geometry_strategy(),
        k in proptest::collection::vec(0.05f64..2.0, 8),
        u in proptest::array::uniform4(-1.0f64..1.0),
    ) {
        let g = Geometry::<f64>::new(&phi, &z).unwrap();
        let n = g.len();
        let kk = g.stiffness(&k[..n]);
        let Some(ldlt) = Ldlt4::factor(&kk) else { return Ok(()) };
        // Skip geometries that are numerically degenerate (near rank 3).
        prop_assume!(ldlt.condition_bound(&kk) < 1e6);
        let u = Vector4::from(u);
        let q = g.actuator_displacements(&u);
        let f: Vec<f64> = q.iter().zip(&k).map(|(q, k)| q * k).collect();
        let w = g.wrench(&f);
        prop_assert!((w - kk * u).norm() < 1e-9 * (1.0 + w.norm()));
        let back = ldlt.solve(&w);
        prop_assert!((back - u).norm() < 1e-6, "{back} vs {u}");
    }

    #[test]
    fn ldlt_matches_the_inverse_and_bounds_the_condition(
        a in proptest::array::uniform16(-1.0f64..1.0),
        shift in 0.01f64..3.0,
    ) {
        let b = Matrix4::from_row_slice(&a);
        let m = b * b.transpose() + Matrix4::identity() * shift;
        let ldlt = Ldlt4::factor(&m).unwrap();
        let inv = m.try_inverse().unwrap();
        let x = Vector4::new(1.0, -2.0, 0.5, 3.0);
        prop_assert!((ldlt.solve(&x) - inv * x).norm() < 1e-8 * (1.0 + (inv * x).norm()));
        let d = ldlt.inverse_diagonal();
        for i in 0..4 {
            prop_assert!((d[i] - inv[(i, i)]).abs() < 1e-8 * inv[(i, i)].abs().max(1.0));
        }
        // The bound is at least the scaled matrix's true condition number.
        let s = Matrix4::from_diagonal(&m.diagonal().map(|x| 1.0 / x.sqrt()));
        let eig = (s * m * s).symmetric_eigenvalues();
        let cond = eig.max() / eig.min();
        let bound = ldlt.condition_bound(&m);
        prop_assert!(bound >= cond * (1.0 - 1e-9) && bound <= 16.0 * cond * (1.0 + 1e-9), "{bound} vs {cond}");
    }
}

#[test]
fn ldlt_refuses_singular_and_nan() {
    let mut m = Matrix4::<f64>::identity();
    m[(3, 3)] = 0.0;
    assert!(Ldlt4::factor(&m).is_none());
    m[(3, 3)] = f64::NAN;
    assert!(Ldlt4::factor(&m).is_none());
    let neg = -Matrix4::<f64>::identity();
    assert!(Ldlt4::factor(&neg).is_none());
}

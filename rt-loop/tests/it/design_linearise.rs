//! Eq. 10 and 11 against the numerical Jacobian of the nonlinear model (eq. 1-2),
//! and the controllability of the augmented pair (eq. 15, 17).

use nalgebra::{DMatrix, DVector};
use rt_loop::design::linearise::{augment, controllability, linearise, Equilibrium};
use rt_loop::effects::Effects;
use rt_loop::params::FrictionLaw;
use rt_loop::plant::{Plant, State, TH, THD, X, XD};
use rt_loop::RigParams;

/// The paper's rig with the linearised friction `b xd`, `k thd` (section IV.A).
fn linear_friction() -> RigParams {
    RigParams {
        cart_friction: FrictionLaw::Linear,
        pendulum_friction: FrictionLaw::Linear,
        ..Default::default()
    }
}

/// Central-difference Jacobian of `Plant::derivative` in `[x, xd, theta, thd]` and `u`.
fn numerical_jacobian(p: &RigParams, theta_eq: f64) -> (DMatrix<f64>, DVector<f64>) {
    let plant = Plant::new(p.clone(), Effects::default(), 0.0, theta_eq);
    let idx = [X, XD, TH, THD];
    let s0: State = plant.state;
    let h = 1e-6;
    let mut a = DMatrix::zeros(4, 4);
    for (j, &sj) in idx.iter().enumerate() {
        let (mut sp, mut sm) = (s0, s0);
        sp[sj] += h;
        sm[sj] -= h;
        // Keep the motor side moving with the cart (no cable compliance).
        if sj == X {
            sp[4] = sp[X];
            sm[4] = sm[X];
        }
        if sj == XD {
            sp[5] = sp[XD];
            sm[5] = sm[XD];
        }
        let (dp, dm) = (plant.derivative(&sp, 0.0), plant.derivative(&sm, 0.0));
        for (i, &si) in idx.iter().enumerate() {
            a[(i, j)] = (dp[si] - dm[si]) / (2.0 * h);
        }
    }
    let (dp, dm) = (plant.derivative(&s0, h), plant.derivative(&s0, -h));
    let b = DVector::from_iterator(4, idx.iter().map(|&si| (dp[si] - dm[si]) / (2.0 * h)));
    (a, b)
}

fn assert_close(name: &str, analytic: &DMatrix<f64>, numeric: &DMatrix<f64>) {
    for i in 0..analytic.nrows() {
        for j in 0..analytic.ncols() {
            let (x, y) = (analytic[(i, j)], numeric[(i, j)]);
            assert!(
                (x - y).abs() <= 1e-6 * (1.0 + y.abs()),
                "{name}[{i}][{j}]: eq. {x} vs Jacobian {y}"
            );
        }
    }
}

#[test]
fn eq10_is_the_jacobian_hanging_down() {
    let p = linear_friction();
    let m = linearise(&p, Equilibrium::HangingDown);
    let (a, b) = numerical_jacobian(&p, 0.0);
    assert_close("A", &m.a, &a);
    assert_close(
        "B",
        &DMatrix::from_column_slice(4, 1, m.b.as_slice()),
        &DMatrix::from_column_slice(4, 1, b.as_slice()),
    );
    // Hanging down is stable: every eigenvalue in the closed left half-plane.
    assert!(m.a.complex_eigenvalues().iter().all(|l| l.re <= 1e-12));
}

#[test]
fn eq11_is_the_jacobian_upright() {
    let p = linear_friction();
    let m = linearise(&p, Equilibrium::Upright);
    let (a, b) = numerical_jacobian(&p, std::f64::consts::PI);
    assert_close("A", &m.a, &a);
    assert_close(
        "B",
        &DMatrix::from_column_slice(4, 1, m.b.as_slice()),
        &DMatrix::from_column_slice(4, 1, b.as_slice()),
    );
    // Upright is unstable: one eigenvalue near +sqrt(M S g / q) ~ 6.9 rad/s.
    let top =
        m.a.complex_eigenvalues()
            .iter()
            .map(|l| l.re)
            .fold(f64::MIN, f64::max);
    assert!(top > 5.0 && top < 8.0, "unstable eigenvalue {top}");
}

#[test]
fn augmented_pairs_have_rank_five() {
    for eq in [Equilibrium::HangingDown, Equilibrium::Upright] {
        let aug = augment(&linearise(&RigParams::default(), eq));
        assert_eq!(aug.a[(4, 0)], -1.0);
        assert_eq!(aug.h[4], 1.0);
        let c = controllability(&aug.a, &aug.b);
        assert_eq!(c.rank, 5, "{eq:?}: {:?}", c.singular_values);
    }
}

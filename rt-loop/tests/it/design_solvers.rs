//! The pole-placement and Riccati solvers on plants other than the rig: a published
//! benchmark, problems with known closed-form answers, ill-conditioned cases and
//! the inputs they must refuse.

use nalgebra::{Complex, DMatrix, DVector};
use rt_loop::design::dominant::{dominant_pair, dominant_pair_band};
use rt_loop::design::linearise::{augment, linearise, Equilibrium};
use rt_loop::design::lqr::{care, dlqr_zoh};
use rt_loop::design::place::place;
use rt_loop::RigParams;

fn m(rows: usize, cols: usize, v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_row_slice(rows, cols, v)
}

fn c(re: f64, im: f64) -> Complex<f64> {
    Complex::new(re, im)
}

/// The CTMS inverted pendulum (Control Tutorials for Matlab and Simulink,
/// "Inverted Pendulum: State-Space Methods for Controller Design"): M = 0.5 kg,
/// m = 0.2 kg, b = 0.1 N s/m, I = 0.006 kg m^2, l = 0.3 m, g = 9.8 m/s^2.
fn ctms() -> (DMatrix<f64>, DMatrix<f64>) {
    let (mm, mp, b, i, g, l) = (0.5, 0.2, 0.1, 0.006, 9.8, 0.3);
    let p = i * (mm + mp) + mm * mp * l * l;
    #[rustfmt::skip]
    let a = m(4, 4, &[
        0.0, 1.0, 0.0, 0.0,
        0.0, -(i + mp * l * l) * b / p, mp * mp * g * l * l / p, 0.0,
        0.0, 0.0, 0.0, 1.0,
        0.0, -(mp * l * b) / p, mp * g * l * (mm + mp) / p, 0.0,
    ]);
    let bb = m(4, 1, &[0.0, (i + mp * l * l) / p, 0.0, mp * l / p]);
    (a, bb)
}

fn assert_rel(got: &[f64], want: &[f64], tol: f64, what: &str) {
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            ((g - w) / w).abs() < tol,
            "{what}[{i}]: {g} vs {w} (got {got:?})"
        );
    }
}

#[test]
fn care_reproduces_the_ctms_benchmark() {
    let (a, b) = ctms();
    let r = m(1, 1, &[1.0]);
    // Q = C^T C: the published K = [-1.0000, -1.6567, 18.6854, 3.4594].
    let sol = care(
        &a,
        &b,
        &DMatrix::from_diagonal(&DVector::from_row_slice(&[1.0, 0.0, 1.0, 0.0])),
        &r,
    )
    .unwrap();
    assert_rel(
        sol.k.as_slice(),
        &[-1.0, -1.6567, 18.6854, 3.4594],
        5e-5,
        "K",
    );
    assert!(sol.residual < 1e-10, "residual {}", sol.residual);
    // Q11 = 5000, Q33 = 100: K = [-70.7107, -37.8345, 105.5298, 20.9238].
    let q = DMatrix::from_diagonal(&DVector::from_row_slice(&[5000.0, 0.0, 100.0, 0.0]));
    let sol = care(&a, &b, &q, &r).unwrap();
    assert_rel(
        sol.k.as_slice(),
        &[-70.7107, -37.8345, 105.5298, 20.9238],
        5e-6,
        "K",
    );
    assert!(sol.residual < 1e-10, "residual {}", sol.residual);
    assert!(sol.eigenvalues.iter().all(|l| l.re < 0.0));
}

#[test]
fn care_matches_the_closed_form_double_integrator_over_sixteen_decades() {
    // A = [[0, 1], [0, 0]], B = [0; 1], Q = diag(1, 0), R = r:
    // K = [r^-1/2, sqrt(2) r^-1/4]. Cheap and expensive control are both
    // ill-conditioned (|P| spans r^(1/4)..r^(3/4) decades).
    let a = m(2, 2, &[0.0, 1.0, 0.0, 0.0]);
    let b = m(2, 1, &[0.0, 1.0]);
    let q = m(2, 2, &[1.0, 0.0, 0.0, 0.0]);
    for e in -8..=8 {
        let r = 10f64.powi(e);
        let sol = care(&a, &b, &q, &m(1, 1, &[r])).unwrap();
        let want = [r.powf(-0.5), 2f64.sqrt() * r.powf(-0.25)];
        assert_rel(sol.k.as_slice(), &want, 1e-9, &format!("K (r = {r:e})"));
        assert!(sol.residual < 1e-10, "r = {r:e}: residual {}", sol.residual);
    }
}

#[test]
fn care_is_unit_independent_on_a_badly_scaled_rig_model() {
    // The upright rig in micrometres for x and w (states scaled by 1e6): an A with
    // entries from 1e-6 to 1e6. K must be the same law, K' = K T^-1.
    let p = RigParams::default();
    let aug = augment(&linearise(&p, Equilibrium::Upright));
    let t = DMatrix::from_diagonal(&DVector::from_row_slice(&[1e6, 1e6, 1.0, 1.0, 1e6]));
    let ti = t.clone().try_inverse().unwrap();
    let q = DMatrix::from_diagonal(&DVector::from_row_slice(&[200.0, 0.0, 500.0, 0.0, 1300.0]));
    let r = m(1, 1, &[0.35]);
    let b = DMatrix::from_column_slice(5, 1, aug.b.as_slice());
    let base = care(&aug.a, &b, &q, &r).unwrap();
    let scaled = care(
        &(&t * &aug.a * &ti),
        &(&t * &b),
        &(ti.transpose() * &q * &ti),
        &r,
    )
    .unwrap();
    let back = &scaled.k * &t;
    assert_rel(back.as_slice(), base.k.as_slice(), 1e-8, "K in metres");
    assert!(scaled.residual < 1e-10, "residual {}", scaled.residual);
}

#[test]
fn care_on_a_stiff_chain_with_full_q() {
    // Eight states: fast and slow modes six decades apart, a full (rank-deficient)
    // Q = c c^T + small diagonal.
    let n = 8;
    let mut a = DMatrix::<f64>::zeros(n, n);
    for i in 0..n {
        a[(i, i)] = -(10f64.powf(i as f64 * 6.0 / (n - 1) as f64)) + if i == 0 { 1.5 } else { 0.0 };
        if i + 1 < n {
            a[(i, i + 1)] = 1.0;
        }
    }
    let b = DMatrix::from_fn(n, 1, |i, _| if i == n - 1 { 1.0 } else { 0.1 });
    let cvec = DMatrix::from_fn(n, 1, |i, _| 1.0 / (1.0 + i as f64));
    let q = &cvec * cvec.transpose() + DMatrix::<f64>::identity(n, n) * 1e-6;
    let sol = care(&a, &b, &q, &m(1, 1, &[1e-3])).unwrap();
    assert!(sol.residual < 1e-10, "residual {}", sol.residual);
    assert!(sol.eigenvalues.iter().all(|l| l.re < 0.0));
    // P is symmetric positive semi-definite.
    let pe = sol.p.clone().symmetric_eigenvalues();
    assert!(pe.iter().all(|&v| v > -1e-12 * pe.amax()), "{pe}");
}

#[test]
fn care_refuses_bad_weights_and_unstabilisable_pairs() {
    let (a, b) = ctms();
    let r = m(1, 1, &[1.0]);
    let q = DMatrix::<f64>::identity(4, 4);
    let mut nonsym = q.clone();
    nonsym[(0, 1)] = 0.5;
    let e = care(&a, &b, &nonsym, &r).unwrap_err();
    assert!(e.field == "q" && e.reason.contains("symmetric"), "{e}");
    let mut indef = q.clone();
    indef[(2, 2)] = -1.0;
    let e = care(&a, &b, &indef, &r).unwrap_err();
    assert!(e.field == "q" && e.reason.contains("indefinite"), "{e}");
    for bad in [0.0, -1.0, f64::NAN] {
        let e = care(&a, &b, &q, &m(1, 1, &[bad])).unwrap_err();
        assert_eq!(e.field, "r", "{e}");
    }
    // An unstable mode the input does not reach.
    let a2 = m(2, 2, &[1.0, 0.0, 0.0, -1.0]);
    let b2 = m(2, 1, &[0.0, 1.0]);
    let e = care(&a2, &b2, &DMatrix::identity(2, 2), &r).unwrap_err();
    assert!(e.reason.contains("not stabilisable"), "{e}");
    // A marginal mode Q does not see: the Hamiltonian touches the imaginary axis.
    let a3 = m(2, 2, &[0.0, 0.0, 0.0, -1.0]);
    let b3 = m(2, 1, &[1.0, 1.0]);
    let e = care(&a3, &b3, &m(2, 2, &[0.0, 0.0, 0.0, 1.0]), &r).unwrap_err();
    assert!(e.reason.contains("imaginary axis"), "{e}");
}

#[test]
fn discrete_lqr_at_2_khz_approaches_the_continuous_design() {
    let p = RigParams::default();
    let aug = augment(&linearise(&p, Equilibrium::Upright));
    let b = DMatrix::from_column_slice(5, 1, aug.b.as_slice());
    let q = DMatrix::from_diagonal(&DVector::from_row_slice(&[200.0, 0.0, 500.0, 0.0, 1300.0]));
    let r = m(1, 1, &[0.35]);
    let cont = care(&aug.a, &b, &q, &r).unwrap();
    let disc = dlqr_zoh(&aug.a, &b, &q, &r, p.dt()).unwrap();
    eprintln!(
        "discrete K {:?} residual {:e}",
        disc.k.as_slice(),
        disc.residual
    );
    assert!(disc.residual < 1e-10, "residual {}", disc.residual);
    assert_rel(disc.k.as_slice(), cont.k.as_slice(), 0.01, "discrete K");
    // z = exp(s dt): the discrete closed loop maps back onto the continuous one.
    for z in &disc.eigenvalues {
        assert!(z.norm() < 1.0);
        let s = z.ln() / p.dt();
        let nearest = cont
            .eigenvalues
            .iter()
            .map(|e| (e - s).norm() / e.norm())
            .fold(f64::MAX, f64::min);
        assert!(
            nearest < 0.01,
            "discrete eigenvalue {s} far from {:?}",
            cont.eigenvalues
        );
    }
    // At a slow rate the designs part: the discretisation is not a no-op.
    let slow = dlqr_zoh(&aug.a, &b, &q, &r, 0.05).unwrap();
    assert!((slow.k[(0, 2)] - cont.k[(0, 2)]).abs() / cont.k[(0, 2)].abs() > 0.02);
}

/// det(s I - M) by LU.
fn char_poly_at(mat: &DMatrix<f64>, s: Complex<f64>) -> Complex<f64> {
    let n = mat.nrows();
    let cm = DMatrix::from_fn(n, n, |i, j| {
        (if i == j { s } else { c(0.0, 0.0) }) - c(mat[(i, j)], 0.0)
    });
    cm.determinant()
}

#[test]
fn placement_handles_repeated_and_complex_poles() {
    let p = RigParams::default();
    let aug = augment(&linearise(&p, Equilibrium::HangingDown));
    let sets = [
        vec![c(-3.0, 0.0); 5],
        vec![
            c(-2.0, 1.0),
            c(-2.0, -1.0),
            c(-2.0, 1.0),
            c(-2.0, -1.0),
            c(-5.0, 0.0),
        ],
        vec![
            c(-1.0, 0.0),
            c(-2.0, 0.0),
            c(-3.0, 0.0),
            c(-4.0, 0.0),
            c(-5.0, 0.0),
        ],
        vec![
            c(-20.0, 15.0),
            c(-20.0, -15.0),
            c(-0.5, 0.0),
            c(-1.0, 3.0),
            c(-1.0, -3.0),
        ],
    ];
    for poles in sets {
        let pl = place(&aug.a, &aug.b, &poles).unwrap();
        let acl = &aug.a - &aug.b * pl.k.transpose();
        // The characteristic polynomial is the requested one (also with repeated
        // poles, whose computed eigenvalues are only sqrt(eps)-accurate).
        for s in [c(0.0, 0.0), c(1.0, 0.0), c(-7.0, 2.0), c(3.0, -4.0)] {
            let want: Complex<f64> = poles.iter().map(|p| s - p).product();
            let got = char_poly_at(&acl, s);
            assert!(
                (got - want).norm() < 1e-9 * want.norm().max(1.0),
                "{poles:?} at {s}: {got} vs {want}"
            );
        }
        assert!(
            pl.backward_error < 1e-10,
            "{poles:?}: backward error {}",
            pl.backward_error
        );
    }
}

#[test]
fn placing_the_lqr_poles_gives_back_the_lqr_gain() {
    // A single-input gain is fixed by its poles: two independent algorithms agree.
    let (a, b) = ctms();
    let q = DMatrix::from_diagonal(&DVector::from_row_slice(&[5000.0, 0.0, 100.0, 0.0]));
    let lq = care(&a, &b, &q, &m(1, 1, &[1.0])).unwrap();
    let pl = place(
        &a,
        &DVector::from_column_slice(b.as_slice()),
        &lq.eigenvalues,
    )
    .unwrap();
    assert_rel(pl.k.as_slice(), lq.k.as_slice(), 1e-9, "placed K");
}

#[test]
fn placement_refuses_what_it_cannot_do() {
    let (a, b) = ctms();
    let b = DVector::from_column_slice(b.as_slice());
    let ok = [c(-1.0, 0.0), c(-2.0, 0.0), c(-3.0, 1.0), c(-3.0, -1.0)];
    let e = place(&a, &b, &ok[..3]).unwrap_err();
    assert!(e.field == "poles" && e.reason.contains("give 4"), "{e}");
    let e = place(
        &a,
        &b,
        &[c(-1.0, 0.0), c(-2.0, 0.0), c(-3.0, 1.0), c(-3.0, -1.5)],
    )
    .unwrap_err();
    assert!(
        e.field == "poles[2]" && e.reason.contains("conjugate"),
        "{e}"
    );
    let e = place(
        &a,
        &b,
        &[c(-1.0, 0.0), c(-2.0, 1.0), c(-2.0, 1.0), c(-3.0, 0.0)],
    )
    .unwrap_err();
    assert!(e.reason.contains("conjugate"), "{e}");
    let e = place(
        &a,
        &b,
        &[c(-1.0, 0.0), c(f64::NAN, 0.0), c(-3.0, 1.0), c(-3.0, -1.0)],
    )
    .unwrap_err();
    assert_eq!(e.field, "poles[1]", "{e}");
    let e = place(
        &a,
        &b,
        &[
            c(-1.0, 0.0),
            c(f64::INFINITY, 0.0),
            c(-3.0, 1.0),
            c(-3.0, -1.0),
        ],
    )
    .unwrap_err();
    assert_eq!(e.field, "poles[1]", "{e}");
    // A mode the input cannot reach.
    let a2 = m(3, 3, &[-1.0, 0.0, 0.0, 0.0, -2.0, 0.0, 0.0, 0.0, -3.0]);
    let b2 = DVector::from_row_slice(&[1.0, 0.0, 1.0]);
    let e = place(&a2, &b2, &[c(-4.0, 0.0), c(-5.0, 0.0), c(-6.0, 0.0)]).unwrap_err();
    assert!(
        e.reason.contains("not controllable") && e.reason.contains("rank 2"),
        "{e}"
    );
}

#[test]
fn dominant_pair_of_the_paper() {
    // ts = 2 s, 2 % overshoot: zeta = 0.78, omega_n = 4 / (zeta ts) = 2.565 rad/s,
    // the pair -2.0 +- 1.6i placed in the gantry design.
    let d = dominant_pair(2.0, 0.02).unwrap();
    assert!((d.zeta - 0.78).abs() < 0.005, "zeta {}", d.zeta);
    assert!((d.omega_n - 2.565).abs() < 0.001, "omega_n {}", d.omega_n);
    assert!(
        (d.poles[0].re + 2.0).abs() < 0.05 && (d.poles[0].im - 1.6).abs() < 0.05,
        "{:?}",
        d.poles
    );
    assert_eq!(d.poles[1], d.poles[0].conj());
    // Exact 5 % envelope: omega_n = -ln(0.05) / (zeta ts).
    let d5 = dominant_pair_band(2.0, 0.02, 0.05).unwrap();
    assert!((d5.omega_n - 3.0f64.mul_add(0.0, -(0.05f64).ln()) / (d5.zeta * 2.0)).abs() < 1e-12);
    assert_eq!(dominant_pair(2.0, 1.5).unwrap_err().field, "overshoot");
    assert_eq!(
        dominant_pair(-1.0, 0.02).unwrap_err().field,
        "settling_time"
    );
}

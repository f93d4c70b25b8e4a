//! The paper's designs (seed section V.B-C) reproduced from the rig's parameters.

use nalgebra::Complex;
use rt_loop::design::{closed_loop_eigenvalues, design, DesignSpec};
use rt_loop::{Configuration, RigParams};

fn c(re: f64, im: f64) -> Complex<f64> {
    Complex::new(re, im)
}

/// The rig as the paper's designs were computed: the rod's inertia from the formula
/// of section III.A, `Ip = mp l^2 / 3` (1.1795e-3 kg m^2), which Table I rounds to
/// 1.2e-3. With the rounded value the gantry gain's k4 moves by 1.4 % (see
/// `table_one_parameters_give_the_independent_computation`).
fn paper_rig() -> RigParams {
    let p = RigParams::default();
    RigParams {
        ip: p.mp * p.l * p.l / 3.0,
        ..p
    }
}

fn gantry_poles() -> Vec<Complex<f64>> {
    vec![
        c(-6.0, 0.0),
        c(-13.0, 0.0),
        c(-14.0, 0.0),
        c(-2.0, 1.6),
        c(-2.0, -1.6),
    ]
}

fn inverted_lqr() -> DesignSpec {
    DesignSpec::lqr_from_entries(&[200.0, 0.0, 500.0, 0.0, 1300.0], 0.35).unwrap()
}

fn assert_gain_within(k: &[f64; 5], paper: &[f64; 5], rel: f64) {
    for (i, (a, b)) in k.iter().zip(paper).enumerate() {
        assert!(
            ((a - b) / b).abs() < rel,
            "K[{i}] = {a:.4} vs paper {b}: off by {:.3} %\nK = {k:?}",
            100.0 * ((a - b) / b).abs()
        );
    }
}

#[test]
fn gantry_pole_placement_reproduces_the_paper() {
    let poles = gantry_poles();
    let d = design(
        &paper_rig(),
        Configuration::Gantry,
        &DesignSpec::Poles(poles.clone()),
    )
    .unwrap();
    eprintln!(
        "gantry K = {:?}, eig = {:?}, residual {:?}",
        d.k, d.eigenvalues, d.residual
    );
    assert_eq!(d.rank, 5);
    assert_gain_within(&d.k, &[134.67, 45.15, -55.60, 4.09, -146.18], 0.005);
    // The closed loop has the requested eigenvalues.
    for p in &poles {
        let nearest = d
            .eigenvalues
            .iter()
            .map(|e| (e - p).norm())
            .fold(f64::MAX, f64::min);
        assert!(nearest < 1e-8, "pole {p} missing: {:?}", d.eigenvalues);
    }
    assert!(d.residual.unwrap() < 1e-12);
}

#[test]
fn inverted_lqr_reproduces_the_paper() {
    let d = design(&paper_rig(), Configuration::Inverted, &inverted_lqr()).unwrap();
    eprintln!(
        "inverted K = {:?}, eig = {:?}, residual {:?}",
        d.k, d.eigenvalues, d.residual
    );
    assert_eq!(d.rank, 5);
    assert_gain_within(&d.k, &[-67.25, -38.33, 95.73, 13.07, 60.94], 0.005);
    assert!(d.residual.unwrap() < 1e-10);
    // {-11.7 +- 8.3i, -1.8 +- 1.9i, -2.1} to two significant digits.
    let paper = [
        c(-11.7, 8.3),
        c(-11.7, -8.3),
        c(-1.8, 1.9),
        c(-1.8, -1.9),
        c(-2.1, 0.0),
    ];
    let two_digits = |x: f64, y: f64| {
        if y == 0.0 {
            return x.abs() < 0.05;
        }
        let mag = 10f64.powf(y.abs().log10().floor() - 1.0);
        (x / mag).round() == (y / mag).round()
    };
    for p in paper {
        let hit = d
            .eigenvalues
            .iter()
            .any(|e| two_digits(e.re, p.re) && two_digits(e.im, p.im));
        assert!(
            hit,
            "eigenvalue {p} not matched to 2 digits in {:?}",
            d.eigenvalues
        );
    }
}

#[test]
fn table_one_parameters_give_the_independent_computation() {
    // paper-reference.md: from Table I as printed (Ip = 1.2e-3),
    // K = [135.10, 45.34, -55.78, 4.149, -146.35] and [-67.28, -38.36, 95.88, 13.12, 60.94].
    let p = RigParams::default();
    let d = design(
        &p,
        Configuration::Gantry,
        &DesignSpec::Poles(gantry_poles()),
    )
    .unwrap();
    assert_gain_within(&d.k, &[135.10, 45.34, -55.78, 4.149, -146.35], 5e-4);
    let d = design(&p, Configuration::Inverted, &inverted_lqr()).unwrap();
    assert_gain_within(&d.k, &[-67.28, -38.36, 95.88, 13.12, 60.94], 5e-4);
    assert_eq!(d.rank, 5);
}

#[test]
fn swing_up_designs_the_upright_catch() {
    let up = design(&paper_rig(), Configuration::Inverted, &inverted_lqr()).unwrap();
    let sw = design(&paper_rig(), Configuration::SwingUp, &inverted_lqr()).unwrap();
    assert_eq!(up.k, sw.k);
    assert_eq!(sw.configuration, Configuration::SwingUp);
}

#[test]
fn json_has_the_contract_fields() {
    let d = design(
        &paper_rig(),
        Configuration::Gantry,
        &DesignSpec::Poles(gantry_poles()),
    )
    .unwrap();
    let v = serde_json::to_value(&d).unwrap();
    assert_eq!(v["K"].as_array().unwrap().len(), 5);
    assert_eq!(v["rank"], 5);
    let e = &v["eigenvalues"][0];
    assert!(e["re"].is_number() && e["im"].is_number(), "{e}");
    assert_eq!(v["A"].as_array().unwrap().len(), 5);
    assert_eq!(v["configuration"], "gantry");
}

#[test]
fn typed_in_gains_give_the_papers_closed_loop() {
    // The paper's printed LQR gain on the paper's rig: {-11.7 +- 8.3i, -1.8 +- 1.9i, -2.1}.
    let e = closed_loop_eigenvalues(
        &paper_rig(),
        Configuration::Inverted,
        &[-67.25, -38.33, 95.73, 13.07, 60.94],
    )
    .unwrap();
    let want = [
        c(-11.7, 8.3),
        c(-11.7, -8.3),
        c(-2.1, 0.0),
        c(-1.8, 1.9),
        c(-1.8, -1.9),
    ];
    for w in want {
        assert!(e.iter().any(|z| (z - w).norm() < 0.1), "{w} not in {e:?}");
    }
    let bad = closed_loop_eigenvalues(&paper_rig(), Configuration::Gantry, &[f64::NAN; 5]);
    assert_eq!(bad.unwrap_err().field, "K[0]");
}

//! The designs in closed loop on the simulated rig with the paper's friction
//! (seed section V, Fig. 9-10), and the swing-up from hanging at rest.

use nalgebra::Complex;
use rt_loop::controller::wrap_pi;
use rt_loop::design::swingup::SwingUpParams;
use rt_loop::design::{design, DesignSpec};
use rt_loop::params::FrictionLaw;
use rt_loop::recording::{ControllerSpec, Recording};
use rt_loop::reference::Reference;
use rt_loop::sim::{simulate, Drive, Experiment};
use rt_loop::{Configuration, RigParams};
use std::f64::consts::PI;

const RATE: f64 = 2000.0;

fn gantry_k(p: &RigParams) -> [f64; 5] {
    let c = Complex::new;
    let poles = vec![
        c(-6.0, 0.0),
        c(-13.0, 0.0),
        c(-14.0, 0.0),
        c(-2.0, 1.6),
        c(-2.0, -1.6),
    ];
    design(p, Configuration::Gantry, &DesignSpec::Poles(poles))
        .unwrap()
        .k
}

fn inverted_k(p: &RigParams) -> [f64; 5] {
    let spec = DesignSpec::lqr_from_entries(&[200.0, 0.0, 500.0, 0.0, 1300.0], 0.35).unwrap();
    design(p, Configuration::Inverted, &spec).unwrap().k
}

fn abs_max(v: impl Iterator<Item = f64>) -> f64 {
    v.fold(0.0, |m, x| m.max(x.abs()))
}

fn peak_to_peak(v: &[f64]) -> f64 {
    v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
}

/// Time (s) after the start of `x[a..b]` from which `|x - target|` stays in `band`.
fn settling_time(x: &[f64], target: f64, band: f64) -> f64 {
    x.iter()
        .rposition(|v| (v - target).abs() > band)
        .map_or(0.0, |i| (i + 1) as f64 / RATE)
}

#[test]
fn gantry_tracks_a_5_cm_square_wave_in_about_2_s() {
    let p = RigParams::default();
    let (amp, period) = (0.05, 8.0);
    let exp = Experiment::state_feedback(
        p.clone(),
        Configuration::Gantry,
        gantry_k(&p),
        Reference::Square {
            amplitude: amp,
            period,
        },
        16.0,
    );
    let res = simulate(&exp);
    assert!(res.stopped.is_none());
    let rec = res.recording;
    let half = (period / 2.0 * RATE) as usize;
    // Every step after the first is 10 cm: settle to 5 % of it (5 mm).
    for seg in 1..4 {
        let target = if seg % 2 == 0 { amp } else { -amp };
        let x = &rec.x[seg * half..(seg + 1) * half];
        let ts = settling_time(x, target, 0.05 * 2.0 * amp);
        let err = (x[x.len() - 1] - target).abs();
        eprintln!(
            "gantry step {seg}: 5 % settling {ts:.2} s, final error {:.2} mm",
            err * 1e3
        );
        assert!((1.5..=2.5).contains(&ts), "settling time {ts} s");
        // Friction leaves a few mm, never more than the band.
        assert!(err < 0.005, "steady-state error {err} m");
    }
    let th = abs_max(rec.theta.iter().copied());
    eprintln!("gantry: max |theta| {th:.4} rad");
    assert!(th < 0.05, "pendulum swung to {th} rad");
}

fn inverted_run(p: RigParams, amp: f64, period: f64, duration: f64) -> Recording {
    let exp = Experiment::state_feedback(
        p.clone(),
        Configuration::Inverted,
        inverted_k(&p),
        Reference::Square {
            amplitude: amp,
            period,
        },
        duration,
    );
    let res = simulate(&exp);
    assert!(res.stopped.is_none(), "{:?}", res.stopped);
    res.recording
}

#[test]
fn inverted_lqr_balances_tracks_and_shows_the_friction_limit_cycle() {
    let (amp, period) = (0.03, 10.0);
    let rec = inverted_run(RigParams::default(), amp, period, 30.0);
    let phi = abs_max(rec.theta.iter().map(|t| wrap_pi(t - PI)));
    eprintln!("inverted: max |phi| {phi:.4} rad");
    assert!(phi < 0.1, "pendulum leaned {phi} rad");
    // Tracking: over each half period the cart's mean sits near the reference.
    let half = (period / 2.0 * RATE) as usize;
    let r = rec.r.as_ref().unwrap();
    let mut late_p2p = Vec::new();
    for seg in 1..6 {
        let (a, b) = (seg * half, (seg + 1) * half);
        let e: Vec<f64> = (a..b).map(|i| rec.x[i] - r[i]).collect();
        let mean = e.iter().sum::<f64>() / e.len() as f64;
        // The last 3 s of the half period: transient gone, oscillation left.
        let p2p = peak_to_peak(&e[e.len() - 3 * RATE as usize..]);
        eprintln!(
            "inverted half period {seg}: mean error {:.1} mm, late peak-to-peak {:.1} mm",
            mean * 1e3,
            p2p * 1e3
        );
        assert!(mean.abs() < 0.02, "mean tracking error {mean} m");
        late_p2p.push(p2p);
    }
    // Sustained: the oscillation does not die out (the paper reports about
    // +-5 cm on the rig).
    assert!(late_p2p.iter().all(|&v| v > 0.02), "{late_p2p:?}");
    // And it is the friction's doing: with linear friction the same loop settles.
    let lin = RigParams {
        cart_friction: FrictionLaw::Linear,
        pendulum_friction: FrictionLaw::Linear,
        ..Default::default()
    };
    let rec = inverted_run(lin, amp, period, 10.0);
    let r = rec.r.as_ref().unwrap();
    let e: Vec<f64> = (8 * RATE as usize..10 * RATE as usize)
        .map(|i| rec.x[i] - r[i])
        .collect();
    let p2p = peak_to_peak(&e);
    eprintln!(
        "inverted, linear friction: late peak-to-peak {:.2} mm",
        p2p * 1e3
    );
    assert!(
        p2p < 0.002,
        "linear-friction loop still oscillates: {p2p} m"
    );
}

/// A swing-up run from hanging at rest at the track's centre.
fn swing_up(p: RigParams, duration: f64) -> Recording {
    let k = inverted_k(&p);
    let mut exp =
        Experiment::state_feedback(p, Configuration::SwingUp, k, Reference::Zero, duration);
    exp.drive = Drive::Closed {
        controller: ControllerSpec::SwingUp {
            k,
            params: SwingUpParams::default(),
        },
        reference: Reference::Zero,
    };
    assert_eq!(exp.theta0, 0.0, "the swing-up starts hanging down");
    let res = simulate(&exp);
    assert!(res.stopped.is_none(), "{:?}", res.stopped);
    assert_eq!(res.stop_hits, 0, "the cart hit an end stop");
    res.recording
}

/// (time from which |phi| < 0.1 rad to the end, max |x|, max |u|).
fn swing_up_figures(rec: &Recording) -> (f64, f64, f64) {
    let balanced = rec
        .theta
        .iter()
        .rposition(|t| wrap_pi(t - PI).abs() > 0.1)
        .map_or(0.0, |i| (i + 1) as f64 / RATE);
    (
        balanced,
        abs_max(rec.x.iter().copied()),
        abs_max(rec.u.iter().copied()),
    )
}

#[test]
fn swing_up_from_rest_hanging_down_to_balanced_within_10_s() {
    let rec = swing_up(RigParams::default(), 15.0);
    let (tb, x, u) = swing_up_figures(&rec);
    eprintln!(
        "swing-up: balanced from {tb:.2} s, max |x| {:.1} mm, max |u| {u:.2} N",
        x * 1e3
    );
    assert!(tb < 10.0, "not balanced for good until {tb} s");
    assert!(x <= 0.13, "cart left +-13 cm: {x} m");
    // Never at the amplifier's limit (the recorded force is already clipped to 15 N).
    assert!(u < 14.99, "force reached the limit: {u} N");
    // Balanced as the inverted LQR balances: within 0.1 rad, the friction limit
    // cycle of the cart going on (0.08 rad in the inverted test too).
    let tail = &rec.theta[rec.len() - 5 * RATE as usize..];
    let phi = abs_max(tail.iter().map(|t| wrap_pi(t - PI)));
    eprintln!("swing-up: last 5 s max |phi| {phi:.3} rad");
    assert!(phi < 0.1, "rod wanders {phi} rad at the end");
}

#[test]
fn swing_up_tolerates_friction_and_mass_errors() {
    // The controller's model is the nominal rig; the plant's friction is 20 % off,
    // the rod's mass 5 % off, or the start tilted and off centre.
    for (fs, ms, x0, th0) in [
        (0.8, 1.0, 0.0, 0.0),
        (1.2, 1.0, 0.0, 0.0),
        (1.0, 0.95, 0.0, 0.0),
        (1.0, 1.05, 0.0, 0.0),
        (1.2, 1.05, 0.03, 0.1),
        (0.8, 0.95, -0.03, -0.02),
    ] {
        let mut p = RigParams::default();
        for set in [&mut p.cart_friction_pos, &mut p.cart_friction_neg] {
            set.coulomb *= fs;
            set.breakaway *= fs;
        }
        p.mp *= ms;
        // Controller designed on the nominal rig, run on the perturbed one.
        let k = inverted_k(&RigParams::default());
        let mut exp =
            Experiment::state_feedback(p, Configuration::SwingUp, k, Reference::Zero, 15.0);
        exp.drive = Drive::Closed {
            controller: ControllerSpec::SwingUp {
                k,
                params: SwingUpParams::default(),
            },
            reference: Reference::Zero,
        };
        let rec = simulate(&exp).recording;
        let (tb, x, u) = swing_up_figures(&rec);
        eprintln!("swing-up, friction x{fs}, rod mass x{ms}, from ({x0}, {th0}): balanced {tb:.2} s, |x| {:.1} mm, |u| {u:.2} N", x * 1e3);
        assert!(
            tb < 10.0 && x <= 0.13 && u < 14.99,
            "friction x{fs}, mass x{ms}: {tb} s, {x} m, {u} N"
        );
    }
}

//! The metrics on the paper's two experiments, simulated with rt_loop::sim, and on
//! the reference rig's recordings (tests/data).

use grading::metrics::{compute, MetricContext, MetricSettings, QMatrix};
use rt_loop::configuration::Configuration;
use rt_loop::recording::Recording;
use rt_loop::reference::Reference;
use rt_loop::sim::{simulate, Experiment};
use rt_loop::RigParams;
use std::path::PathBuf;

const GANTRY_K: [f64; 5] = [134.67, 45.15, -55.60, 4.09, -146.18];
const INVERTED_K: [f64; 5] = [-67.25, -38.33, 95.73, 13.07, 60.94];

fn ctx(settings: MetricSettings) -> MetricContext {
    MetricContext {
        settings,
        force_limit_n: Some(15.0),
        ..Default::default()
    }
}

fn run(cfg: Configuration, k: [f64; 5], amplitude: f64, period: f64, secs: f64) -> Recording {
    let exp = Experiment::state_feedback(
        RigParams::default(),
        cfg,
        k,
        Reference::Square { amplitude, period },
        secs,
    );
    let res = simulate(&exp);
    assert!(res.stopped.is_none());
    res.recording
}

#[test]
fn gantry_settles_in_about_two_seconds_to_a_five_percent_band() {
    let rec = run(Configuration::Gantry, GANTRY_K, 0.05, 8.0, 16.0);
    let s5 = MetricSettings {
        settling_band: 0.05,
        ..Default::default()
    };
    let m = compute(&rec, &ctx(s5)).unwrap();
    // Steps at 0 (rest to +5 cm), 4, 8 and 12 s; the one at 16 s is the last sample.
    let times: Vec<f64> = m.steps.iter().map(|s| s.t).collect();
    assert_eq!(times, vec![0.0, 4.0, 8.0, 12.0]);
    // The square wave's 10 cm reversals: the paper's "settles in about 2 s".
    for s in &m.steps[1..] {
        let ts = s.settling_time_s.unwrap();
        eprintln!(
            "step at {} s: settling {ts:.3} s, rise {:?}",
            s.t, s.rise_time_s
        );
        assert!((1.7..2.4).contains(&ts), "step at {}: {ts} s", s.t);
        assert!(s.overshoot_pct < 5.0);
    }
    // The first, half-size step from rest: friction's absolute lag is a larger
    // fraction of a 5 cm step, so it takes longer; the worst is reported.
    let first = m.steps[0].settling_time_s.unwrap();
    eprintln!("first step: settling {first:.3} s");
    // 3.00 s on the declared model; a tenth either side.
    assert!((2.7..3.3).contains(&first), "{first}");
    assert_eq!(
        m.settling_time_s,
        Some(
            first.max(
                m.steps[1..]
                    .iter()
                    .map(|s| s.settling_time_s.unwrap())
                    .fold(0.0, f64::max)
            )
        )
    );
    // "with the pendulum within 0.05 rad".
    let dev = m.pendulum_max_dev_rad.unwrap();
    assert!(dev < 0.05, "pendulum {dev} rad");
    assert_eq!(m.pendulum_reference, "down");
    assert!(!m.supervisor_stopped);
    assert!(m.run.saturation_fraction < 0.01);
}

#[test]
fn inverted_balances_within_the_paper_band() {
    let rec = run(Configuration::Inverted, INVERTED_K, 0.03, 10.0, 20.0);
    let settings = MetricSettings {
        lqr_q: Some(QMatrix::Diagonal(vec![200.0, 0.0, 500.0, 0.0, 1300.0])),
        lqr_r: Some(0.35),
        ..Default::default()
    };
    let m = compute(&rec, &ctx(settings)).unwrap();
    eprintln!(
        "inverted: max dev {:?}, rms {:?}, J {:?}, force rms {}",
        m.pendulum_max_dev_rad, m.pendulum_rms_dev_rad, m.lqr_cost, m.force_rms_n
    );
    assert_eq!(m.pendulum_reference, "up");
    // The paper reports 0.04 rad; the simulated rig's friction stick-slip (a cart
    // oscillation of +-7 cm here) swings the rod up to about 0.08 rad. The metric
    // reports what the recording holds.
    // README: max abs(phi) 0.080 rad (design_sim.rs runs the same loop).
    let dev = m.pendulum_max_dev_rad.unwrap();
    assert!((0.07..0.09).contains(&dev), "{dev}");
    // The cost of eq. 24 over the 20 s with the paper's Q and R: 90.0 (most of it
    // the cart's limit cycle in x and the integral).
    let j = m.lqr_cost.unwrap();
    assert!((j - 90.0).abs() < 9.0, "J {j}");
    // The cart oscillates from friction (about +-5 cm in the paper): it never settles
    // to 2 % of a 6 cm step, and the metrics say so rather than invent a number.
    assert_eq!(m.settling_time_s, None);
}

/// The LQR cost's state is the controller's own: with `Q = K^T K` and `R = 0`,
/// `e^T Q e = (K e)^2 = u^2` whenever the command is not saturated, so J equals
/// `int u^2 dt`. This checks the integral `w` and its equilibrium `w*` against the
/// controller that produced the recording.
#[test]
fn lqr_state_is_the_controllers_augmented_state() {
    for (cfg, k, a, p) in [
        (Configuration::Gantry, GANTRY_K, 0.05, 8.0),
        (Configuration::Inverted, INVERTED_K, 0.03, 10.0),
    ] {
        let rec = run(cfg, k, a, p, 10.0);
        let q: Vec<Vec<f64>> = (0..5)
            .map(|i| (0..5).map(|j| k[i] * k[j]).collect())
            .collect();
        let settings = MetricSettings {
            lqr_q: Some(QMatrix::Full(q)),
            lqr_r: Some(1e-12),
            ..Default::default()
        };
        let m = compute(&rec, &ctx(settings)).unwrap();
        let j = m.lqr_cost.unwrap();
        // int u^2 dt by the trapezoid rule, as the cost is integrated.
        let u2: f64 = rec
            .t
            .windows(2)
            .zip(rec.u.windows(2))
            .map(|(t, u)| 0.5 * (u[0] * u[0] + u[1] * u[1]) * (t[1] - t[0]))
            .sum();
        assert!((j - u2).abs() / u2 < 0.01, "{cfg:?}: J {j} vs int u^2 {u2}");
    }
}

#[test]
fn reference_rig_recordings_are_graded() {
    let data = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/data");
    let rec = Recording::read(&data.join("gantry_square_p6.csv")).unwrap();
    let report = server::lab::grading::grade_recording(&rec, None, &RigParams::default()).unwrap();
    let m = &report.metrics;
    assert_eq!(m.steps.len(), 4, "0, 3, 6, 9 s");
    assert!(m.pendulum_max_dev_rad.unwrap() < 0.05);
    assert!(report.score.is_none());
    let rec = Recording::read(&data.join("inverted_square_p4.csv")).unwrap();
    let m = server::lab::grading::grade_recording(&rec, None, &RigParams::default())
        .unwrap()
        .metrics;
    assert_eq!(m.pendulum_reference, "up");
    assert!(m.pendulum_max_dev_rad.unwrap() < 0.1);
}

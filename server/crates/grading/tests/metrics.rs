//! Each metric on signals whose answer is known in closed form.

use grading::metrics::{compute, LqrWeights, MetricContext, MetricSettings, QMatrix};
use rt_loop::recording::{Recording, Sidecar};
use rt_loop::sim::Disturbance;
use std::f64::consts::PI;

const DT: f64 = 0.0005;

fn sidecar(cfg: &str, extra: serde_json::Value) -> Sidecar {
    let mut v = serde_json::json!({"experiment": "closed_loop", "configuration": cfg});
    if let (Some(o), serde_json::Value::Object(e)) = (v.as_object_mut(), extra) {
        o.extend(e);
    }
    serde_json::from_value(v).unwrap()
}

/// A recording of `secs` seconds from closures of t: x, theta, u, r.
fn record(
    cfg: &str,
    secs: f64,
    x: impl Fn(f64) -> f64,
    theta: impl Fn(f64) -> f64,
    u: impl Fn(f64) -> f64,
    r: impl Fn(f64) -> f64,
) -> Recording {
    let n = (secs / DT).round() as usize + 1;
    let mut rec = Recording::with_capacity(sidecar(cfg, serde_json::json!({})), n, false);
    for i in 0..n {
        let t = i as f64 * DT;
        rec.t.push(t);
        rec.x.push(x(t));
        rec.theta.push(theta(t));
        rec.u.push(u(t));
        rec.r.as_mut().unwrap().push(r(t));
    }
    rec
}

fn ctx(settings: MetricSettings) -> MetricContext {
    MetricContext {
        settings,
        force_limit_n: Some(15.0),
        ..Default::default()
    }
}

/// Unit step response of `wn^2 / (s^2 + 2 zeta wn s + wn^2)`, the step at `t0`.
fn second_order(zeta: f64, wn: f64, t0: f64) -> impl Fn(f64) -> f64 {
    move |t| {
        if t < t0 {
            return 0.0;
        }
        let s = t - t0;
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        1.0 - (-zeta * wn * s).exp()
            * ((wd * s).cos() + zeta / (1.0 - zeta * zeta).sqrt() * (wd * s).sin())
    }
}

#[test]
fn second_order_step_overshoot_and_settling() {
    for (zeta, wn) in [(0.3, 5.0), (0.5, 4.0), (0.7, 3.0)] {
        let t0 = 0.5;
        let rec = record(
            "gantry",
            12.0,
            second_order(zeta, wn, t0),
            |_| 0.0,
            |_| 0.0,
            |t| if t >= t0 { 1.0 } else { 0.0 },
        );
        let m = compute(&rec, &ctx(MetricSettings::default())).unwrap();
        assert_eq!(m.steps.len(), 1, "one step, at t0");
        assert!((m.steps[0].t - t0).abs() < 1e-9);
        let os = 100.0 * (-PI * zeta / (1.0 - zeta * zeta).sqrt()).exp();
        let got = m.overshoot_pct.unwrap();
        assert!(
            (got - os).abs() < 0.01,
            "zeta {zeta}: overshoot {got} % vs {os} %"
        );
        // 2 % settling: near 4 / (zeta wn), and never later than where the decay
        // envelope exp(-zeta wn t) / sqrt(1 - zeta^2) enters the band.
        let ts = m.settling_time_s.unwrap();
        let approx = 4.0 / (zeta * wn);
        let envelope = (50.0 / (1.0 - zeta * zeta).sqrt()).ln() / (zeta * wn);
        assert!(
            (ts - approx).abs() / approx < 0.2,
            "zeta {zeta}: settling {ts} s vs 4/(zeta wn) = {approx} s"
        );
        assert!(
            ts <= envelope + DT,
            "settling {ts} beyond the envelope's {envelope}"
        );
        assert!(m.steady_state_error_m.unwrap() < 1e-3);
    }
}

#[test]
fn first_order_rise_and_settling_are_exact() {
    let tau = 0.4;
    let rec = record(
        "gantry",
        5.0,
        |t| 0.05 * (1.0 - (-t / tau).exp()),
        |_| 0.0,
        |_| 0.0,
        |_| 0.05,
    );
    let m = compute(&rec, &ctx(MetricSettings::default())).unwrap();
    assert_eq!(
        m.steps.len(),
        1,
        "the start is a step from x(0) = 0 to r(0)"
    );
    let rise = m.rise_time_s.unwrap();
    assert!((rise - tau * 9f64.ln()).abs() < 1e-4, "rise {rise}");
    let ts = m.settling_time_s.unwrap();
    assert!((ts - tau * 50f64.ln()).abs() < DT + 1e-9, "settling {ts}");
    assert_eq!(m.overshoot_pct, Some(0.0));
    // A 5 % band: tau ln 20.
    let s5 = MetricSettings {
        settling_band: 0.05,
        ..Default::default()
    };
    let ts5 = compute(&rec, &ctx(s5)).unwrap().settling_time_s.unwrap();
    assert!(
        (ts5 - tau * 20f64.ln()).abs() < DT + 1e-9,
        "5 % settling {ts5}"
    );
}

#[test]
fn constant_offset_is_the_steady_state_error() {
    // Steps to 5 cm at 0.5 s and to -5 cm at 4.5 s; the cart follows exactly but
    // stops 3 mm short of each target.
    let r = |t: f64| -> f64 {
        if t < 0.5 {
            0.0
        } else if t < 4.5 {
            0.05
        } else {
            -0.05
        }
    };
    let x = move |t: f64| r(t) - 0.003 * r(t).signum() * f64::from(u8::from(r(t) != 0.0));
    let rec = record("gantry", 8.0, x, |_| 0.0, |_| 0.0, r);
    let m = compute(&rec, &ctx(MetricSettings::default())).unwrap();
    assert_eq!(m.steps.len(), 2);
    for s in &m.steps {
        assert!((s.steady_state_error_m - 0.003).abs() < 1e-12, "{s:?}");
    }
    // 3 mm is outside the 2 % band of the 5 cm step (1 mm): never settles; inside 10 %.
    assert_eq!(m.settling_time_s, None);
    let wide = MetricSettings {
        settling_band: 0.1,
        ..Default::default()
    };
    let m = compute(&rec, &ctx(wide)).unwrap();
    assert_eq!(m.settling_time_s, Some(0.0), "{:?}", m.steps);
    // A constant reference: its one step is the start, from where the cart is to
    // the reference, over the whole run; the error over the final 20 % of the run.
    let flat = record("gantry", 2.0, |_| 0.01, |_| 0.0, |_| 0.0, |_| 0.012);
    let m = compute(&flat, &ctx(MetricSettings::default())).unwrap();
    assert_eq!(m.steps.len(), 1, "{:?}", m.steps);
    let s = &m.steps[0];
    assert_eq!(
        (s.t, s.from_m, s.to_m, s.window_end_s),
        (0.0, 0.01, 0.012, 2.0),
        "{s:?}"
    );
    // 2 mm off a 2 mm step: never within its band.
    assert_eq!(s.settling_time_s, None, "{s:?}");
    assert!((m.steady_state_error_m.unwrap() - 0.002).abs() < 1e-12);
}

#[test]
fn saturated_ramp_force_metrics() {
    // u = 30 t clamped at 15 N over 1 s: saturated for the second half;
    // RMS^2 = (int_0^0.5 (30t)^2 dt + 0.5 * 225) / 1 = 150.
    let rec = record(
        "gantry",
        1.0,
        |_| 0.0,
        |_| 0.0,
        |t| (30.0 * t).min(15.0),
        |_| 0.0,
    );
    let m = compute(&rec, &ctx(MetricSettings::default())).unwrap();
    assert!(
        (m.run.saturation_fraction - 0.5).abs() < 2.0 / rec.len() as f64,
        "{}",
        m.run.saturation_fraction
    );
    assert_eq!(m.run.force_peak_n, 15.0);
    assert!(
        (m.force_rms_n - 150f64.sqrt()).abs() / 150f64.sqrt() < 1e-3,
        "{}",
        m.force_rms_n
    );
}

#[test]
fn pendulum_deviation_from_down_and_from_up() {
    let w = 2.0 * PI;
    let up = record(
        "inverted",
        4.0,
        |_| 0.0,
        |t| PI + 0.1 * (w * t).sin(),
        |_| 0.0,
        |_| 0.0,
    );
    let m = compute(&up, &ctx(MetricSettings::default())).unwrap();
    assert_eq!(m.pendulum_reference, "up");
    assert!((m.pendulum_max_dev_rad.unwrap() - 0.1).abs() < 1e-6);
    assert!((m.pendulum_rms_dev_rad.unwrap() - 0.1 / 2f64.sqrt()).abs() < 1e-4);
    // Hanging down, the angle wraps: theta = 2 pi - 0.05 is 0.05 from down.
    let down = record(
        "gantry",
        1.0,
        |_| 0.0,
        |_| 2.0 * PI - 0.05,
        |_| 0.0,
        |_| 0.0,
    );
    let m = compute(&down, &ctx(MetricSettings::default())).unwrap();
    assert!((m.pendulum_max_dev_rad.unwrap() - 0.05).abs() < 1e-9);
}

#[test]
fn lqr_cost_of_known_trajectories() {
    // x = x0 e^{-a t}, xd its derivative, everything else zero, r = 0:
    // J = q1 x0^2 / (2a) + q2 a x0^2 / 2 (+ the integral w = -x0 (1 - e^{-at}) / a).
    let (x0, a) = (0.02, 3.0);
    let mut rec = record(
        "gantry",
        8.0,
        |t| x0 * (-a * t).exp(),
        |_| 0.0,
        |_| 0.0,
        |_| 0.0,
    );
    rec.xd = Some(rec.t.iter().map(|t| -a * x0 * (-a * t).exp()).collect());
    rec.thd = Some(vec![0.0; rec.len()]);
    let settings = MetricSettings {
        lqr_q: Some(QMatrix::Diagonal(vec![200.0, 10.0, 0.0, 0.0, 0.0])),
        lqr_r: Some(0.35),
        ..Default::default()
    };
    let j = compute(&rec, &ctx(settings)).unwrap().lqr_cost.unwrap();
    let want = 200.0 * x0 * x0 / (2.0 * a) + 10.0 * a * x0 * x0 / 2.0;
    assert!((j - want).abs() / want < 1e-3, "J {j} vs {want}");

    // A constant force, nothing else: J = R u^2 T. A constant offset c with r = 0:
    // w = -c t, so the q5 term is q5 c^2 T^3 / 3.
    let (c, tt) = (0.01, 2.0);
    let mut rec = record("gantry", tt, |_| c, |_| 0.0, |_| 2.0, |_| 0.0);
    rec.xd = Some(vec![0.0; rec.len()]);
    rec.thd = Some(vec![0.0; rec.len()]);
    let w = LqrWeights::diagonal([0.0, 0.0, 0.0, 0.0, 1300.0], 0.35);
    assert_eq!(w.integrand(&[0.0, 0.0, 0.0, 0.0, 1.0], 2.0), 1300.0 + 1.4);
    let settings = MetricSettings {
        lqr_q: Some(QMatrix::Diagonal(vec![0.0, 0.0, 0.0, 0.0, 1300.0])),
        lqr_r: Some(0.35),
        ..Default::default()
    };
    let j = compute(&rec, &ctx(settings)).unwrap().lqr_cost.unwrap();
    let want = 0.35 * 4.0 * tt + 1300.0 * c * c * tt.powi(3) / 3.0;
    assert!((j - want).abs() / want < 1e-3, "J {j} vs {want}");
}

#[test]
fn recovery_time_after_a_tap() {
    // At rest upright; tapped at 2 s, the deviation decays as 0.2 e^{-(t-2)/tau}:
    // back within 0.02 rad after tau ln 10.
    let tau = 0.3;
    let dev = move |t: f64| {
        if t < 2.0 {
            0.0
        } else {
            0.2 * (-(t - 2.0) / tau).exp()
        }
    };
    let rec = record(
        "inverted",
        6.0,
        |_| 0.0,
        move |t| PI + dev(t),
        |_| 0.0,
        |_| 0.0,
    );
    let c = MetricContext {
        settings: MetricSettings {
            recovery_band_rad: 0.02,
            ..Default::default()
        },
        disturbance: Some(Disturbance::RodTap {
            at: 2.0,
            duration_s: 0.05,
            torque_nm: 0.3,
        }),
        ..Default::default()
    };
    let r = compute(&rec, &c).unwrap().recovery_time_s.unwrap();
    assert!((r - tau * 10f64.ln()).abs() < 2.0 * DT, "recovery {r}");
    // Without a disturbance there is nothing to recover from.
    assert_eq!(
        compute(&rec, &ctx(MetricSettings::default()))
            .unwrap()
            .recovery_time_s,
        None
    );
}

#[test]
fn swing_up_time_to_upright_and_balance() {
    // The rod rises linearly from down to up in 3 s and stays: upright
    // (|phi| <= 0.1) at t = 3 (pi - 0.1) / pi.
    let rise = |t: f64| (PI * t / 3.0).min(PI);
    let rec = record("swing_up", 8.0, |_| 0.0, rise, |_| 0.0, |_| 0.0);
    let m = compute(&rec, &ctx(MetricSettings::default())).unwrap();
    let want = 3.0 * (PI - 0.1) / PI;
    assert!((m.time_to_upright_s.unwrap() - want).abs() < DT + 1e-9);
    assert_eq!(m.stayed_balanced, Some(true));
    // Falls again at 6 s.
    let fall = move |t: f64| if t < 6.0 { rise(t) } else { PI - (t - 6.0) };
    let rec = record("swing_up", 8.0, |_| 0.0, fall, |_| 0.0, |_| 0.0);
    assert_eq!(
        compute(&rec, &ctx(MetricSettings::default()))
            .unwrap()
            .stayed_balanced,
        Some(false)
    );
    // Never up.
    let rec = record(
        "swing_up",
        8.0,
        |_| 0.0,
        |t| 0.5 * t.sin(),
        |_| 0.0,
        |_| 0.0,
    );
    let m = compute(&rec, &ctx(MetricSettings::default())).unwrap();
    assert_eq!(
        (m.time_to_upright_s, m.stayed_balanced),
        (None, Some(false))
    );
}

#[test]
fn supervisor_stop_is_read_from_the_sidecar() {
    let mut rec = record("inverted", 1.0, |_| 0.0, |_| PI, |_| 0.0, |_| 0.0);
    let m = compute(&rec, &ctx(MetricSettings::default())).unwrap();
    assert!(!m.supervisor_stopped);
    rec.meta = sidecar(
        "inverted",
        serde_json::json!({"stop": {"reason": "soft_limit", "t": 0.8}}),
    );
    let m = compute(&rec, &ctx(MetricSettings::default())).unwrap();
    assert!(m.supervisor_stopped);
    assert_eq!(m.stop_reason.as_deref(), Some("soft_limit"));
    assert_eq!(m.stop_time_s, Some(0.8));
    // As the real-time loop writes it; a run that completed was not stopped.
    rec.meta = sidecar(
        "inverted",
        serde_json::json!({"stop": {"reason": "pendulum_fell", "at_s": 0.5}}),
    );
    let m = compute(&rec, &ctx(MetricSettings::default())).unwrap();
    assert_eq!(
        (m.stop_reason.as_deref(), m.stop_time_s),
        (Some("pendulum_fell"), Some(0.5))
    );
    rec.meta = sidecar(
        "inverted",
        serde_json::json!({"stop": {"reason": "completed", "at_s": 1.0}}),
    );
    assert!(
        !compute(&rec, &ctx(MetricSettings::default()))
            .unwrap()
            .supervisor_stopped
    );
}

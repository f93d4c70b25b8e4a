//! "Recordings from other rigs are diagnosed the same way: any sample rate,
//! a cart-only axis with its own mass and friction declared in `model`, no angle
//! sensor." A cart-only axis at 1 kHz with its own effective mass, linear friction
//! and encoder, declared in the sidecar's `model`, no angle column worth the name
//! (all zeros), an effect concealed in it by the project's simulator: the diagnosis
//! names the effect, fits it, and reports only the cart's position.

use crate::cart_axis::{cart_run, run, AXIS};
use diagnosis::report::Verdict;
use rt_loop::effects::NamedEffect;
use rt_loop::recording::Recording;

/// A closed-loop sine run of the axis at 1 kHz with `effect` concealed, as a
/// recording file pair would hold it: the declared model in the sidecar, theta 0.
fn recording(effect: Option<NamedEffect>) -> Recording {
    cart_run(1000.0, 2e-5, 8.0, effect, AXIS)
}

#[test]
fn the_recording_says_1_khz_and_the_declared_axis() {
    let rec = recording(None);
    assert_eq!(rec.meta.sample_rate_hz, 1000.0);
    let out = run(&rec);
    assert_eq!(
        out.report.verdict,
        Verdict::NoSignificantMismatch,
        "{}",
        out.report.summary()
    );
    // No angle sensor: only x is compared.
    let signals: Vec<&str> = out.floors.iter().map(|(s, _)| s.name()).collect();
    assert_eq!(signals, ["x"]);
    assert!(!out.report.fit.before.contains_key("theta"));
}

#[test]
fn a_force_gain_error_on_the_other_axis_is_named_and_fitted() {
    let rec = recording(Some(NamedEffect::new("force_gain_error", &[("gain", 0.8)])));
    let out = run(&rec);
    let first = out.report.diagnosis.first().expect("a finding");
    assert_eq!(first.effect, "force_gain_error", "{}", out.report.summary());
    let gain = first.parameters["gain"];
    assert!((gain - 0.8).abs() < 0.25 * 0.2, "gain {gain}");
    let (b, a) = (out.report.fit.before["x"], out.report.fit.after["x"]);
    assert!(a < 0.5 * b, "held-out x {b} -> {a}");
}

#[test]
fn an_actuator_delay_on_the_other_axis_is_named_and_fitted() {
    let rec = recording(Some(NamedEffect::new(
        "actuator_delay",
        &[("delay_s", 0.01)],
    )));
    let out = run(&rec);
    let first = out.report.diagnosis.first().expect("a finding");
    assert_eq!(first.effect, "actuator_delay", "{}", out.report.summary());
    let d = first.parameters["delay_s"];
    assert!((d - 0.01).abs() < 0.25 * 0.01, "delay {d}");
}

#[test]
fn an_axis_declared_off_within_its_tolerances_is_clean() {
    // The truth is the 1.6 kg, 9 N s/m axis; the sidecar declares its mass 1.6 %
    // light and its friction 4 % low, within their tolerances (2 % and 8 %).
    let declared =
        r#"{"mc": 1.5748, "cart_friction": "linear", "b": 8.654, "x_resolution_m": 2e-5}"#;
    let out = run(&cart_run(1000.0, 2e-5, 8.0, None, declared));
    assert_eq!(
        out.report.verdict,
        Verdict::NoSignificantMismatch,
        "{}",
        out.report.summary()
    );
}

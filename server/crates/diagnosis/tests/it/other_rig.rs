//! "Recordings from other rigs are diagnosed the same way: any sample rate,
//! a cart-only axis with its own mass and friction declared in `model`, no angle
//! sensor." A cart-only axis at 1 kHz with its own effective mass, linear friction
//! and encoder, declared in the sidecar's `model`, no angle column worth the name
//! (all zeros), an effect concealed in it by the project's simulator: the diagnosis
//! names the effect, fits it, and reports only the cart's position.

use diagnosis::report::Verdict;
use diagnosis::{diagnose, Options};
use rt_loop::effects::{Effects, NamedEffect};
use rt_loop::params::FrictionLaw;
use rt_loop::recording::Recording;
use rt_loop::reference::Reference;
use rt_loop::sim::{simulate, Experiment};
use rt_loop::{Configuration, RigParams};

/// The other lab's axis: heavier, more viscous, a finer encoder, 1 kHz.
fn other_axis() -> RigParams {
    RigParams {
        mc: Some(1.6),
        cart_friction: FrictionLaw::Linear,
        b: 9.0,
        x_resolution_m: 2e-5,
        sample_rate_hz: 1000.0,
        ..RigParams::default()
    }
}

const MODEL: &str = r#"{"mc": 1.6, "cart_friction": "linear", "b": 9.0, "x_resolution_m": 2e-5}"#;

/// A closed-loop sine run of the axis with `effect` concealed, as a recording file
/// pair would hold it: the declared model in the sidecar, the rate 1 kHz, theta 0.
fn recording(effect: Option<NamedEffect>) -> Recording {
    let mut exp = Experiment::state_feedback(
        other_axis(),
        Configuration::CartOnly,
        [400.0, 40.0, 0.0, 0.0, -1200.0],
        Reference::Sine {
            amplitude: 0.04,
            period: 2.0,
        },
        8.0,
    );
    if let Some(e) = effect {
        exp.effects = Effects::from_named(&[e]).expect("effect");
    }
    let mut rec = simulate(&exp).recording;
    rec.meta.model = serde_json::from_str(MODEL).ok();
    rec.meta.extra.remove("simulated_effects");
    rec.xd = None;
    rec.thd = None;
    rec.theta.iter_mut().for_each(|v| *v = 0.0);
    Recording::from_reader(
        &rec.sidecar_json(),
        rec.csv_string().as_bytes(),
        "other-rig",
    )
    .expect("round trip through the format")
}

fn run(rec: &Recording) -> diagnosis::Outcome {
    // The diagnosing lab's own rig is the paper's; the sidecar's `model` and rate
    // describe the other axis.
    diagnose(rec, &RigParams::default(), &Options::default(), &|_, _| {}).expect("diagnosis")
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

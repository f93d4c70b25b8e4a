//! The cart-only axis both the input and the other-rig tests record: 1.6 kg,
//! linear friction 9 N s/m, under a sine-tracking state feedback, the rod's column
//! all zeros, written through the format and read back.

use diagnosis::{diagnose, Options, Outcome};
use rt_loop::effects::{Effects, NamedEffect};
use rt_loop::params::FrictionLaw;
use rt_loop::recording::Recording;
use rt_loop::reference::Reference;
use rt_loop::sim::{simulate, Experiment};
use rt_loop::{Configuration, RigParams};

/// The axis as its sidecar's `model` declares it, with its 20 um encoder.
pub const AXIS: &str =
    r#"{"mc": 1.6, "cart_friction": "linear", "b": 9.0, "x_resolution_m": 2e-5}"#;

/// A cart-only closed-loop sine run at `rate_hz` on an axis with `x_res` (m) encoder,
/// `effect` concealed, written through the format with the sidecar declaring
/// `model`; the rod's column all zeros.
pub fn cart_run(
    rate_hz: f64,
    x_res: f64,
    seconds: f64,
    effect: Option<NamedEffect>,
    model: &str,
) -> Recording {
    let params = RigParams {
        mc: Some(1.6),
        cart_friction: FrictionLaw::Linear,
        b: 9.0,
        x_resolution_m: x_res,
        sample_rate_hz: rate_hz,
        ..RigParams::default()
    };
    let mut exp = Experiment::state_feedback(
        params,
        Configuration::CartOnly,
        [400.0, 40.0, 0.0, 0.0, -1200.0],
        Reference::Sine {
            amplitude: 0.04,
            period: 2.0,
        },
        seconds,
    );
    if let Some(e) = effect {
        exp.effects = Effects::from_named(&[e]).expect("effect");
    }
    let mut rec = simulate(&exp).recording;
    rec.meta.model = serde_json::from_str(model).ok();
    rec.meta.extra.remove("simulated_effects");
    rec.xd = None;
    rec.thd = None;
    rec.theta.iter_mut().for_each(|v| *v = 0.0);
    Recording::from_reader(
        &rec.sidecar_json(),
        rec.csv_string().as_bytes(),
        "cart-axis",
    )
    .expect("round trip through the format")
}

/// The diagnosis by the paper's rig; the sidecar's `model` and rate describe the axis.
pub fn run(rec: &Recording) -> Outcome {
    diagnose(rec, &RigParams::default(), &Options::default(), &|_, _| {}).expect("diagnosis")
}

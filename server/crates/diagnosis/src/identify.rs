//! Identification of a rig's nominal parameters from the paper's identification
//! experiments, with the diagnosis's machinery (replay + bounded Levenberg-Marquardt):
//!
//! - sinusoidal forces with the rod removed (seed fig. 5): the effective cart mass
//!   `mc` (eq. 7) and the Coulomb and viscous terms of the cart friction of eq. 3
//!   (Table II), and the linearised `b`;
//! - the pendulum's free decay (seed fig. 6): the rod's inertia `Ip` (the period) and
//!   its friction of eq. 3 (Table III), and the linearised `k`.
//!
//! The records are replayed by multiple shooting with the recorded force, so a
//! drifting open-loop cart does not bias the fit.

use super::candidates::{Param, Scale};
use super::data::{Data, DataError};
use super::fit::{fit, Budget};
use super::noise;
use super::replay::{predict, Method, Model, Opts};
use rt_loop::effects::Effects;
use rt_loop::params::FrictionLaw;
use rt_loop::recording::Recording;
use rt_loop::reference::Input;
use rt_loop::sim::{simulate, Drive, Experiment};
use rt_loop::{Configuration, RigParams};

/// One identified quantity, for the summary.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    pub name: &'static str,
    pub value: f64,
    pub unit: &'static str,
}

/// The outcome of one identification experiment.
#[derive(Debug, Clone)]
pub struct Identified {
    pub params: RigParams,
    pub estimates: Vec<Estimate>,
    /// RMS prediction error (m or rad) before and after.
    pub rms_before: f64,
    pub rms_after: f64,
}

fn p(name: &'static str, lo: f64, hi: f64, init: f64, scale: Scale) -> Param {
    Param {
        name,
        lo,
        hi,
        init,
        neutral: init,
        typical: 1.0,
        scale,
        scan: 0,
        meaning: "",
    }
}

/// Fit `set(params, values)` to the recording `data` by shooting with the recorded
/// command, signal `x` or `theta`.
fn fit_params(
    data: &Data,
    params: &[Param],
    set: &(dyn Fn(&mut RigParams, &[f64]) + Sync),
    angle: bool,
) -> (Vec<f64>, f64, f64) {
    let horizon = ((0.5 / data.dt) as usize).max(10);
    let method = Method::Shooting {
        horizon,
        closed: false,
    };
    let o = Opts::default();
    let n = data.len();
    let stride = (n / 3000).max(1);
    let y = if angle { &data.theta } else { &data.x };
    let scale = (noise::quantisation_step(y) / 12f64.sqrt()).max(1e-9);
    let model_for = |v: &[f64]| {
        let mut prm = data.params.clone();
        set(&mut prm, v);
        Model {
            params: prm,
            effects: Effects::default(),
        }
    };
    let resid = |v: &[f64]| -> Vec<f64> {
        let pr = predict(data, &model_for(v), method, 0..n, o);
        let q = if angle { &pr.theta } else { &pr.x };
        q.iter()
            .zip(y)
            .step_by(stride)
            .map(|(a, b)| {
                let r = (a - b) / scale;
                if r.is_finite() {
                    r.clamp(-1e6, 1e6)
                } else {
                    1e6
                }
            })
            .collect()
    };
    let rms = |v: &[f64]| {
        let r = resid(v);
        (r.iter().map(|e| e * e).sum::<f64>() / r.len().max(1) as f64).sqrt() * scale
    };
    let start: Vec<f64> = params.iter().map(|q| q.init).collect();
    let before = rms(&start);
    let f = fit(
        params,
        &start,
        Budget {
            max_iterations: 25,
            scan: false,
            ..Budget::default()
        },
        &resid,
    );
    let after = rms(&f.values);
    (f.values, before, after)
}

/// Cart mass and friction from sinusoidal forcing with the rod removed (fig. 5).
pub fn cart(rec: &Recording, base: &RigParams) -> Result<Identified, DataError> {
    let data = Data::new(rec, base)?;
    let b0 = base.cart_friction_pos;
    let n0 = base.cart_friction_neg;
    // Coulomb level and viscous coefficient, the same for both directions (the
    // paper's two sets differ by a few per cent); break-away and Stribeck from the
    // base, which sinusoidal forcing alone hardly separates from Coulomb.
    let params = [
        p(
            "mc",
            0.3 * base.mc(),
            3.0 * base.mc(),
            base.mc(),
            Scale::Linear,
        ),
        p(
            "coulomb",
            0.0,
            10.0,
            0.5 * (b0.coulomb + n0.coulomb),
            Scale::Linear,
        ),
        p(
            "viscous",
            0.0,
            30.0,
            0.5 * (b0.viscous + n0.viscous),
            Scale::Linear,
        ),
    ];
    let set = |r: &mut RigParams, v: &[f64]| {
        r.mc = Some(v[0]);
        r.cart_friction = FrictionLaw::Paper;
        r.cart_friction_pos.coulomb = v[1];
        r.cart_friction_pos.breakaway = b0.breakaway.max(v[1]);
        r.cart_friction_pos.viscous = v[2];
        r.cart_friction_neg.coulomb = v[1];
        r.cart_friction_neg.breakaway = n0.breakaway.max(v[1]);
        r.cart_friction_neg.viscous = v[2];
    };
    let (v, before, after) = fit_params(&data, &params, &set, false);
    let mut out = base.clone();
    set(&mut out, &v);
    // The linearised b of Table II is the mean of the two viscous coefficients
    // ((5.6864 + 6.1403) / 2 = 5.91): here the viscous coefficient itself.
    out.b = v[2];
    // The rod's own parameters come from the base, not from a rod-less run.
    out.mp = base.mp;
    out.ip = base.ip;
    let est = |name, value, unit| Estimate { name, value, unit };
    Ok(Identified {
        estimates: vec![
            est("mc", v[0], "kg"),
            est("cart_friction.coulomb", v[1], "N"),
            est("cart_friction.viscous", v[2], "N s/m"),
            est("b", v[2], "N s/m"),
        ],
        params: out,
        rms_before: before,
        rms_after: after,
    })
}

/// Rod inertia and pendulum friction from a free decay (fig. 6).
pub fn pendulum(rec: &Recording, base: &RigParams) -> Result<Identified, DataError> {
    let data = Data::new(rec, base)?;
    if !data.has_angle {
        return Err(DataError::Field {
            field: "theta".into(),
            reason: "a pendulum free decay needs the rod's angle".into(),
        });
    }
    let f0 = base.pendulum_friction_params;
    let params = [
        p("Ip", 0.2 * base.ip, 5.0 * base.ip, base.ip, Scale::Linear),
        p("coulomb", 0.0, 0.01, f0.coulomb, Scale::Linear),
        p("breakaway", 0.0, 0.02, f0.breakaway, Scale::Linear),
        p("viscous", 0.0, 0.01, f0.viscous, Scale::Linear),
    ];
    let set = |r: &mut RigParams, v: &[f64]| {
        r.ip = v[0];
        r.pendulum_friction = FrictionLaw::Paper;
        r.pendulum_friction_params.coulomb = v[1];
        r.pendulum_friction_params.breakaway = v[2].max(v[1]);
        r.pendulum_friction_params.viscous = v[3];
    };
    let (v, before, after) = fit_params(&data, &params, &set, true);
    let mut out = base.clone();
    set(&mut out, &v);
    // Table III's linearised k (3.507e-4) is the viscous coefficient (3.5e-4).
    out.k = v[3];
    let est = |name, value, unit| Estimate { name, value, unit };
    Ok(Identified {
        estimates: vec![
            est("Ip", v[0], "kg m^2"),
            est("pendulum_friction_params.coulomb", v[1], "N m"),
            est("pendulum_friction_params.breakaway", v[2].max(v[1]), "N m"),
            est("pendulum_friction_params.viscous", v[3], "N m s/rad"),
            est("k", v[3], "N m s/rad"),
        ],
        params: out,
        rms_before: before,
        rms_after: after,
    })
}

/// The two identification experiments run on a (virtual) rig: sinusoidal forces
/// with the rod removed for `duration_s`, and a free decay from `theta0` rad.
pub fn experiments(rig: &RigParams, duration_s: f64, theta0: f64) -> (Recording, Recording) {
    let mut cart = Experiment::state_feedback(
        rig.clone(),
        Configuration::CartOnly,
        [0.0; 5],
        rt_loop::reference::Reference::Zero,
        duration_s,
    );
    cart.drive = Drive::OpenLoop(Input::Sines {
        components: vec![[3.0, 1.0, 0.0], [1.5, 2.3, 1.0], [0.8, 0.4, 2.0]],
    });
    let mut decay = Experiment::state_feedback(
        rig.clone(),
        Configuration::Gantry,
        [0.0; 5],
        rt_loop::reference::Reference::Zero,
        duration_s,
    );
    decay.drive = Drive::OpenLoop(Input::Zero);
    decay.theta0 = theta0;
    let strip = |mut r: Recording| {
        r.meta.extra.remove("simulated_effects");
        r
    };
    (
        strip(simulate(&cart).recording),
        strip(simulate(&decay).recording),
    )
}

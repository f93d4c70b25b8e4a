//! Replaying an experiment on a model, three ways:
//!
//! - the closed loop re-simulated with the declared controller and reference, from
//!   the recorded initial state: what the rig would have done had the model been
//!   right (stable closed loops: gantry, cart only);
//! - the recorded input through the model (free decay, open-loop forcing);
//! - short-horizon prediction from the measured states (multiple shooting): each
//!   segment starts from the recording's state (positions, centred velocity
//!   estimates, the controller's integral and estimator history, the actuator's
//!   command history) and runs the declared loop for one horizon. Where the closed
//!   loop is unstable or chaotic (the inverted pendulum's friction limit cycle) a
//!   long replay drifts apart whatever the model, a short one does not.
//!
//! The predicted signals are the true (unquantised) positions at the encoders, so the
//! comparison with the quantised recording carries the quantisation error once.

use super::data::{Data, Signal};
use rayon::prelude::*;
use rt_loop::actuator::Actuator;
use rt_loop::controller::{Controller, StateFeedback};
use rt_loop::effects::Effects;
use rt_loop::plant::{Plant, TH, THD, X, XD, XM, XMD};
use rt_loop::recording::ControllerSpec;
use rt_loop::sensors::Measurement;
use rt_loop::sim::build_controller;
use rt_loop::{Configuration, RigParams};
use std::ops::Range;

/// A model to replay: rig parameters plus effects.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    pub params: RigParams,
    pub effects: Effects,
}

/// How the experiment is replayed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// The declared closed loop from the initial state, over the whole run.
    ClosedLoop,
    /// Segments of `horizon` samples, each from the measured state; `closed` runs
    /// the declared controller, otherwise the recorded command drives the model.
    Shooting { horizon: usize, closed: bool },
}

impl Method {
    pub fn describe(self, dt: f64) -> String {
        match self {
            Method::ClosedLoop => {
                "closed loop re-simulated with the declared controller and reference".into()
            }
            Method::Shooting { horizon, closed } => format!(
                "multiple shooting: {:.2} s predictions from the measured states{}",
                horizon as f64 * dt,
                if closed {
                    ", declared controller in the loop"
                } else {
                    ", recorded command"
                }
            ),
        }
    }

    /// Whether predictions restart from the measured state every horizon.
    pub fn segment_starts(self, n: usize) -> Vec<usize> {
        match self {
            Method::Shooting { horizon, .. } => (0..n).step_by(horizon.max(1)).collect(),
            _ => vec![0],
        }
    }
}

/// Knobs of one replay that are not the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Opts {
    /// RK4 substeps per control period.
    pub substeps: u32,
    /// Shift of the encoders' quantisation grid, in counts (the noise-floor probe).
    pub quant_shift: f64,
    /// Starting velocities of shooting segments moved by this many standard errors
    /// of their estimate, the sign alternating from segment to segment (the other
    /// noise-floor probe).
    pub state_perturbation: f64,
    /// Starting positions of shooting segments moved by this many standard
    /// deviations of their quantisation, the sign as for the velocities.
    pub position_perturbation: f64,
    /// A whole run's initial position and angle moved by this many standard
    /// deviations of their quantisation (the first sample is only known to a count).
    pub initial_shift: f64,
    /// Added to every segment's start state (x m, xd m/s, theta rad, thd rad/s):
    /// the probe of a start state's sensitivity.
    pub start_delta: [f64; 4],
}

impl Default for Opts {
    fn default() -> Self {
        Self {
            substeps: 4,
            quant_shift: 0.0,
            state_perturbation: 0.0,
            position_perturbation: 0.0,
            initial_shift: 0.0,
            start_delta: [0.0; 4],
        }
    }
}

/// Predicted signals over a range of samples.
#[derive(Debug, Clone, Default)]
pub struct Prediction {
    /// First sample index.
    pub start: usize,
    pub x: Vec<f64>,
    pub theta: Vec<f64>,
    /// Predicted command (N) (closed loop) or the recorded one.
    pub u: Vec<f64>,
    /// Whether the model stayed finite.
    pub finite: bool,
}

impl Prediction {
    pub fn signal(&self, s: Signal) -> &[f64] {
        match s {
            Signal::X => &self.x,
            Signal::Theta => &self.theta,
        }
    }
}

/// Replay `model` over `range` of the recording.
pub fn predict(
    data: &Data,
    model: &Model,
    method: Method,
    range: Range<usize>,
    o: Opts,
) -> Prediction {
    predict_segments(data, model, method, range, o, &|_| true)
}

/// As [`predict`], with multiple shooting replaying only the segments (numbered
/// from the recording's start) that `keep` accepts; the others' samples are NaN.
pub fn predict_segments(
    data: &Data,
    model: &Model,
    method: Method,
    range: Range<usize>,
    o: Opts,
    keep: &(dyn Fn(usize) -> bool + Sync),
) -> Prediction {
    let range = range.start.min(data.len())..range.end.min(data.len());
    let mut out = Prediction {
        start: range.start,
        x: Vec::with_capacity(range.len()),
        theta: Vec::with_capacity(range.len()),
        u: Vec::with_capacity(range.len()),
        finite: true,
    };
    match method {
        Method::ClosedLoop => run(data, model, 0, range.clone(), true, o, &mut out),
        Method::Shooting { horizon, closed } => {
            let h = horizon.max(1);
            let starts: Vec<usize> = ((range.start / h) * h..range.end).step_by(h).collect();
            // The segments are independent replays: in parallel, so that a fit
            // whose evaluations follow one another still keeps every core busy.
            let one = |&s: &usize| {
                keep(s / h).then(|| {
                    let seg = range.start.max(s)..range.end.min(s + h);
                    let mut part = Prediction {
                        start: seg.start,
                        finite: true,
                        ..Prediction::default()
                    };
                    run(data, model, s, seg, closed, o, &mut part);
                    part
                })
            };
            let parts: Vec<Option<Prediction>> = starts.par_iter().map(one).collect();
            for (&s, part) in starts.iter().zip(parts) {
                let len = range.end.min(s + h) - range.start.max(s);
                match part {
                    Some(p) => {
                        out.finite &= p.finite;
                        out.x.extend(p.x);
                        out.theta.extend(p.theta);
                        out.u.extend(p.u);
                    }
                    // Not replayed: held as not-a-number, which no residual uses.
                    None => {
                        for v in [&mut out.x, &mut out.theta, &mut out.u] {
                            v.resize(v.len() + len, f64::NAN);
                        }
                    }
                }
            }
        }
    }
    out
}

#[inline]
fn quantise(v: f64, res: f64, shift: f64) -> f64 {
    if res > 0.0 {
        ((v / res + shift).round() - shift) * res
    } else {
        v
    }
}

/// One continuous run from sample `from` (the recording's state there), appending
/// the samples of `keep` to `out`.
fn run(
    data: &Data,
    model: &Model,
    from: usize,
    keep: Range<usize>,
    closed: bool,
    o: Opts,
    out: &mut Prediction,
) {
    let p = &model.params;
    let e = &model.effects;
    let dt = data.dt;
    let has_rod = data.configuration != Configuration::CartOnly;
    let offset = if has_rod { e.angle_offset_rad } else { 0.0 };
    let x_res = p.x_resolution_m;
    let th_res = rt_loop::sensors::Encoders::new(p).theta_resolution();
    let mut plant = Plant::new(
        p.clone(),
        e.clone(),
        data.x[from],
        data.theta[from] - offset,
    );
    plant.substeps = o.substeps;
    plant.t = from as f64 * dt;
    if from > 0 {
        let (x, xd) = data.local_state(&data.x, from);
        // A sign that changes from segment to segment without pattern.
        let sign = if (from as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 63 == 0 {
            1.0
        } else {
            -1.0
        };
        let dp = o.state_perturbation * sign;
        let xd = xd + dp * data.velocity_sigma[0];
        // The positions too are only known to their quantisation (the stricter
        // probe of the verdict's floor).
        let dq = o.position_perturbation * sign;
        let x = x + dq * data.position_sigma[0];
        let hist = ((e.actuator_delay_s + 8.0 * e.actuator_lag_s) / dt).ceil() as usize + 2;
        let a = from.saturating_sub(hist);
        plant.prime_command_history(&data.u[a..from], dt);
        // With an elastic cable the encoder reads the motor side; the cart trails it
        // by the stretch that carries the force, quasi-statically the force the
        // actuator applied over the last period (the command through the model's
        // delay, lag, gain, dead zone and offset) over the stiffness (the motor
        // side's own inertia is small).
        let stretch = e
            .cable
            .map(|c| plant.applied_force(data.u[from - 1]) / c.stiffness_n_per_m.max(1e-9))
            .unwrap_or(0.0);
        let s = &mut plant.state;
        s[X] = x - stretch;
        s[XM] = x;
        s[XD] = xd;
        s[XMD] = xd;
        if has_rod {
            let (th, thd) = data.local_state(&data.theta, from);
            s[TH] = th - offset - dq * data.position_sigma[1];
            s[THD] = thd - dp * data.velocity_sigma[1];
        }
    }
    let d = o.start_delta;
    if d.iter().any(|v| *v != 0.0) {
        let s = &mut plant.state;
        s[X] += d[0];
        s[XM] += d[0];
        s[XD] += d[1];
        s[XMD] += d[1];
        if has_rod {
            s[TH] += d[2];
            s[THD] += d[3];
        }
    }
    let act = Actuator::new(p);
    let mut ctrl: Option<Box<dyn Controller>> = match (&data.controller, closed) {
        (Some(spec), true) => Some(controller_at(data, spec, p, from)),
        _ => None,
    };
    for k in from..keep.end {
        let x_true = plant.x_measured_side();
        let th_true = if has_rod {
            plant.state[TH] + offset
        } else {
            0.0
        };
        let u = match ctrl.as_mut() {
            Some(c) => {
                let m = Measurement {
                    x: quantise(x_true, x_res, o.quant_shift),
                    theta: quantise(th_true, th_res, o.quant_shift),
                    limit_switch: false,
                };
                act.apply(c.update(k as f64 * dt, &m, data.r[k]).force_n)
            }
            None => data.u[k],
        };
        if k >= keep.start {
            if !(x_true.is_finite() && th_true.is_finite()) {
                out.finite = false;
            }
            out.x.push(x_true);
            out.theta
                .push(if has_rod { th_true } else { data.theta[k] });
            out.u.push(u);
        }
        if k + 1 < keep.end {
            plant.step(u, dt);
        }
    }
}

/// The declared controller as it stood at sample `from`: its velocity estimators
/// filled with the recorded positions of the window before, its integral at the
/// recorded error integral.
fn controller_at(
    data: &Data,
    spec: &ControllerSpec,
    p: &RigParams,
    from: usize,
) -> Box<dyn Controller> {
    let mut c = build_controller(spec, data.configuration, p);
    if from == 0 {
        return c;
    }
    if let ControllerSpec::StateFeedback { k } = spec {
        let mut sf = StateFeedback::new(*k, data.configuration.theta_equilibrium(), data.dt);
        let taps = ((0.015 / data.dt).round() as usize + 1).min(from);
        let a = from - taps;
        for j in a..from {
            let m = Measurement {
                x: data.x[j],
                theta: data.theta[j],
                limit_switch: false,
            };
            // The first priming sample sets the integral (law adds (r - x) dt), the
            // others add nothing.
            let r = if j == a {
                data.x[j] + data.w[from] / data.dt
            } else {
                data.x[j]
            };
            sf.update(j as f64 * data.dt, &m, r);
        }
        c = Box::new(sf);
    }
    c
}

//! The generator's truth: the rig as it is, not as the diagnosis replays it. The
//! replay model is the declared parameters, RK4 at a few substeps, ideal encoders,
//! a sample every `dt` on the dot and the declared controller's velocity estimate;
//! the truth differs from it by nuisance a real rig has and no effect explains:
//!
//! - parameters off within the tolerances of their identification
//!   ([`crate::data::TOLERANCES`], the declared model's own, in `data`);
//! - a finer integrator ([`Nuisance::substeps`] RK4 substeps per period);
//! - sensor noise: white noise before the encoders' rounding, so that a reading
//!   near a count's edge flickers;
//! - sampling jitter: sample `k` taken at `k dt + e_k` while the recording says
//!   `k dt` (the loop's own clock);
//! - the velocity estimate of eq. 21 discretised differently: the integral
//!   `(1/T^3) int_0^T (6T - 12 tau) y(t - tau) dtau` by the trapezoidal rule rather
//!   than as the least-squares slope of the samples (the two differ in their end
//!   weights).
//!
//! Beside the nuisance, physics outside the effect vocabulary ([`Extra`]), and a
//! controller the recording does not declare ([`Pid`]), for another axis.

use rand::rngs::StdRng;
use rand::Rng;
use rt_loop::actuator::Actuator;
use rt_loop::controller::StateFeedback;
use rt_loop::estimator::SlopeEstimator;
use rt_loop::plant::{Plant, TH, X};
use rt_loop::recording::{ControllerSpec, Recording};
use rt_loop::reference::Reference;
use rt_loop::sensors::{Encoders, Measurement};
use rt_loop::sim::{Drive, Experiment};
use rt_loop::{Configuration, RigParams};
use serde::Serialize;

/// How the truth differs from the replay model beside its effects.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nuisance {
    /// Parameters drawn within [`crate::data::TOLERANCES`].
    pub parameters: bool,
    /// RK4 substeps per control period.
    pub substeps: u32,
    /// Deviation of the white noise added before the encoders' rounding, in counts.
    pub noise_counts: f64,
    /// Deviation of the sampling instants, as a fraction of the period (clamped to
    /// +-0.4 periods).
    pub jitter: f64,
    /// The velocity estimate of eq. 21 by the trapezoidal rule.
    pub trapezoidal_velocity: bool,
}

impl Nuisance {
    /// The replay model exactly.
    pub const NONE: Nuisance = Nuisance {
        parameters: false,
        substeps: rt_loop::plant::DEFAULT_SUBSTEPS,
        noise_counts: 0.0,
        jitter: 0.0,
        trapezoidal_velocity: false,
    };

    /// What a real rig adds: 16 substeps, 0.15 counts of noise, 3 % jitter (15 us at
    /// 2 kHz, a loaded real-time loop's), parameters within tolerance, the other
    /// discretisation of the velocity estimate.
    pub const TYPICAL: Nuisance = Nuisance {
        parameters: true,
        substeps: 16,
        noise_counts: 0.15,
        jitter: 0.03,
        trapezoidal_velocity: true,
    };

    pub fn is_none(&self) -> bool {
        *self == Self::NONE
    }

    /// This nuisance with only the parts `keep` accepts, the others as the replay
    /// model has them: which part hides an effect. The parts left out draw no
    /// random numbers, so the kept ones' draws differ from the whole nuisance's.
    pub fn only(self, keep: impl Fn(Part) -> bool) -> Nuisance {
        let none = Self::NONE;
        Nuisance {
            parameters: self.parameters && keep(Part::Parameters),
            substeps: if keep(Part::Integrator) {
                self.substeps
            } else {
                none.substeps
            },
            noise_counts: if keep(Part::Noise) {
                self.noise_counts
            } else {
                none.noise_counts
            },
            jitter: if keep(Part::Jitter) {
                self.jitter
            } else {
                none.jitter
            },
            trapezoidal_velocity: self.trapezoidal_velocity && keep(Part::Velocity),
        }
    }
}

/// The parts of a [`Nuisance`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// Parameters within their tolerances.
    Parameters,
    /// The finer integrator.
    Integrator,
    /// Sensor noise before the encoders' rounding.
    Noise,
    /// Sampling jitter.
    Jitter,
    /// The velocity estimate's other discretisation.
    Velocity,
}

impl Part {
    pub const ALL: [Part; 5] = [
        Part::Parameters,
        Part::Integrator,
        Part::Noise,
        Part::Jitter,
        Part::Velocity,
    ];
}

/// Physics outside the effect vocabulary.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "physics", rename_all = "snake_case")]
pub enum Extra {
    /// A motor's cogging force, `F = -A sin(2 pi x / pitch + phase)`: the detent
    /// torque of a permanent-magnet motor seen through the drive pulley, periodic in
    /// the cart's position.
    Cogging {
        amplitude_n: f64,
        pitch_m: f64,
        phase_rad: f64,
    },
    /// A return spring toward `center_m`, `F = -k (x - center_m)`: a cable chain or
    /// a hose dragged along with the cart.
    ReturnSpring {
        stiffness_n_per_m: f64,
        center_m: f64,
    },
}

impl Extra {
    /// Force (N) on the cart at position `x` (m).
    pub fn force(&self, x: f64) -> f64 {
        match *self {
            Extra::Cogging {
                amplitude_n,
                pitch_m,
                phase_rad,
            } => -amplitude_n * (2.0 * std::f64::consts::PI * x / pitch_m + phase_rad).sin(),
            Extra::ReturnSpring {
                stiffness_n_per_m,
                center_m,
            } => -stiffness_n_per_m * (x - center_m),
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            Extra::Cogging { .. } => "cogging",
            Extra::ReturnSpring { .. } => "return_spring",
        }
    }
}

/// A PID position loop the recording does not declare (another lab's axis):
/// `u = kp e + ki int e - kd v`, `e = r - x`, `v` the measured position's backward
/// difference through a first-order low pass of time constant `tau_d_s`
/// (derivative on the measurement, as industrial drives do).
#[derive(Debug, Clone, PartialEq)]
pub struct Pid {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    pub tau_d_s: f64,
    pub reference: Reference,
}

/// Standard normal deviate (Box-Muller).
pub fn gauss(rng: &mut StdRng) -> f64 {
    let u1: f64 = rng.gen_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.gen_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// The declared parameters moved within [`crate::data::TOLERANCES`], uniformly.
pub fn perturb(p: &RigParams, rng: &mut StdRng) -> RigParams {
    crate::data::moved_within_tolerance(p, |tol| rng.gen_range(-tol..tol))
}

/// The eq. 21 velocity estimate by the trapezoidal rule over `T = 15 ms`.
#[derive(Debug, Clone)]
struct Trapezoidal {
    weights: Vec<f64>,
    history: Vec<f64>,
    head: usize,
    primed: bool,
}

impl Trapezoidal {
    fn new(dt: f64) -> Self {
        let taps = ((0.015 / dt).round() as usize).max(1) + 1;
        let big_t = (taps - 1) as f64 * dt;
        let weights = (0..taps)
            .map(|j| {
                let tau = j as f64 * dt;
                let end = if j == 0 || j == taps - 1 { 0.5 } else { 1.0 };
                end * dt * (6.0 * big_t - 12.0 * tau) / big_t.powi(3)
            })
            .collect();
        Self {
            weights,
            history: vec![0.0; taps],
            head: 0,
            primed: false,
        }
    }

    fn update(&mut self, y: f64) -> f64 {
        let n = self.history.len();
        if !self.primed {
            self.history.iter_mut().for_each(|h| *h = y);
            self.primed = true;
        }
        self.head = (self.head + n - 1) % n;
        self.history[self.head] = y;
        (0..n)
            .map(|j| self.weights[j] * self.history[(self.head + j) % n])
            .sum()
    }
}

/// A velocity estimator, the declared one or the other discretisation.
enum Velocity {
    Declared(Box<SlopeEstimator>),
    Trapezoidal(Trapezoidal),
}

impl Velocity {
    fn new(trapezoidal: bool, dt: f64) -> Self {
        if trapezoidal {
            Velocity::Trapezoidal(Trapezoidal::new(dt))
        } else {
            Velocity::Declared(Box::new(SlopeEstimator::paper(dt)))
        }
    }

    fn update(&mut self, y: f64) -> f64 {
        match self {
            Velocity::Declared(e) => e.update(y),
            Velocity::Trapezoidal(e) => e.update(y),
        }
    }
}

/// The declared state feedback with the truth's velocity estimates.
struct Feedback {
    law: StateFeedback,
    reference: Reference,
    xd: Velocity,
    thd: Velocity,
}

/// What commands the force.
enum Command {
    Feedback(Box<Feedback>),
    Open(rt_loop::reference::Input),
    Pid {
        pid: Pid,
        integral: f64,
        v: f64,
        last: Option<f64>,
    },
}

/// Run `exp` on the truth: `truth` parameters (the experiment's declared ones, or
/// moved within tolerance), `exp.effects`, the nuisance and the extra physics;
/// `pid` replaces the experiment's drive. The recording carries `exp`'s sidecar.
pub fn run(
    exp: &Experiment,
    truth: &RigParams,
    nuisance: &Nuisance,
    extras: &[Extra],
    pid: Option<Pid>,
    rng: &mut StdRng,
) -> Recording {
    let p = &exp.params;
    let dt = p.dt();
    let n = exp.samples();
    let act = Actuator::new(truth);
    let enc = Encoders::new(p);
    let has_rod = exp.configuration != Configuration::CartOnly;
    let offset = if has_rod {
        exp.effects.angle_offset_rad
    } else {
        0.0
    };
    let mut plant = Plant::new(truth.clone(), exp.effects.clone(), exp.x0, exp.theta0);
    plant.substeps = nuisance.substeps.max(1);
    let mut cmd = match (pid, &exp.drive) {
        (Some(pid), _) => Command::Pid {
            pid,
            integral: 0.0,
            v: 0.0,
            last: None,
        },
        (
            None,
            Drive::Closed {
                controller: ControllerSpec::StateFeedback { k },
                reference,
            },
        ) => Command::Feedback(Box::new(Feedback {
            law: StateFeedback::new(*k, exp.configuration.theta_equilibrium(), dt),
            reference: reference.clone(),
            xd: Velocity::new(nuisance.trapezoidal_velocity, dt),
            thd: Velocity::new(nuisance.trapezoidal_velocity, dt),
        })),
        // The generator runs no swing-up; a prescribed force otherwise.
        (None, Drive::Closed { .. }) => Command::Open(rt_loop::reference::Input::Zero),
        (None, Drive::OpenLoop(i)) => Command::Open(i.clone()),
    };
    let mut rec = Recording::with_capacity(exp.sidecar(), n, false);
    let (xq, thq) = (enc.x_resolution(), enc.theta_resolution());
    let jitter = |rng: &mut StdRng| {
        if nuisance.jitter > 0.0 {
            (nuisance.jitter * gauss(rng)).clamp(-0.4, 0.4) * dt
        } else {
            0.0
        }
    };
    let mut at = jitter(rng);
    if at > 0.0 {
        plant.step(0.0, at);
    } else {
        at = 0.0;
    }
    for k in 0..n {
        let t = k as f64 * dt;
        let noise = |rng: &mut StdRng, q: f64| {
            if nuisance.noise_counts > 0.0 && q > 0.0 {
                nuisance.noise_counts * q * gauss(rng)
            } else {
                0.0
            }
        };
        let x_true = plant.x_measured_side() + noise(rng, xq);
        let th_true = if has_rod {
            plant.state[TH] + offset + noise(rng, thq)
        } else {
            0.0
        };
        let m: Measurement = enc.measure(x_true, th_true);
        let (u, r) = match &mut cmd {
            Command::Feedback(f) => {
                let r = f.reference.at(t);
                let (vx, vth) = (f.xd.update(m.x), f.thd.update(m.theta));
                (f.law.law(&m, vx, vth, r), r)
            }
            Command::Open(input) => (input.at(t), 0.0),
            Command::Pid {
                pid,
                integral,
                v,
                last,
            } => {
                let r = pid.reference.at(t);
                let raw = last.map(|l| (m.x - l) / dt).unwrap_or(0.0);
                *last = Some(m.x);
                *v += dt / (pid.tau_d_s + dt) * (raw - *v);
                let e = r - m.x;
                let u = pid.kp * e + pid.ki * *integral - pid.kd * *v;
                *integral += e * dt;
                (u, r)
            }
        };
        let u = act.apply(u);
        rec.t.push(t);
        rec.x.push(m.x);
        rec.theta.push(m.theta);
        rec.u.push(u);
        if let Some(v) = rec.r.as_mut() {
            v.push(r);
        }
        if k + 1 < n {
            plant.disturbance_force_n = extras.iter().map(|e| e.force(plant.state[X])).sum();
            let next = (k + 1) as f64 * dt + jitter(rng);
            plant.step(u, (next - at).max(0.1 * dt));
            at = next;
        }
    }
    rec
}

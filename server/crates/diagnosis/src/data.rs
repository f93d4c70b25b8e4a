//! A recording prepared for diagnosis: the declared model, the experiment, the
//! sampled signals on a uniform grid, and what the rig's controller knew at each
//! sample (velocity estimates, error integral), so that a replay can start anywhere.

use rt_loop::recording::{ControllerSpec, ExperimentKind, Recording};
use rt_loop::reference::Reference;
use rt_loop::sim::{Drive, Experiment};
use rt_loop::{Configuration, RigParams};

/// Why a recording cannot be diagnosed.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    #[error("recording: {0}")]
    Recording(#[from] rt_loop::recording::RecordingError),
    #[error("recording: {field}: {reason}")]
    Field { field: String, reason: String },
}

/// The recording and its declared experiment, ready for replays.
#[derive(Debug, Clone)]
pub struct Data {
    /// The declared model: the base rig plus the sidecar's `model` overrides.
    pub params: RigParams,
    pub configuration: Configuration,
    pub experiment: ExperimentKind,
    /// The declared controller (closed loop only).
    pub controller: Option<ControllerSpec>,
    /// The declared reference (closed loop), or the recorded `r` column.
    pub reference: Reference,
    /// Sample period (s).
    pub dt: f64,
    /// Time since the first sample (s).
    pub t: Vec<f64>,
    /// Measured cart position (m).
    pub x: Vec<f64>,
    /// Measured angle (rad).
    pub theta: Vec<f64>,
    /// Commanded force (N).
    pub u: Vec<f64>,
    /// Reference at each sample (m).
    pub r: Vec<f64>,
    /// Centred least-squares velocity estimates (m/s, rad/s), +-10 ms.
    pub xd: Vec<f64>,
    pub thd: Vec<f64>,
    /// Error integral `w = int (r - x) dt` before each sample (m s), as the
    /// controller of eq. 12 held it.
    pub w: Vec<f64>,
    /// Whether the angle is a signal at all (rod mounted and the sensor moving).
    pub has_angle: bool,
    /// Half window (samples) of the local fit that estimates a state.
    pub state_half: usize,
    /// Standard error of the local fit's velocity (m/s, rad/s) for white noise of
    /// the encoders' quantisation.
    pub velocity_sigma: [f64; 2],
    /// Standard deviation of a position reading's quantisation (m, rad).
    pub position_sigma: [f64; 2],
}

/// Half width (s) of the local cubic fit that estimates the state at a sample.
pub const STATE_WINDOW_S: f64 = 0.04;

impl Data {
    /// Prepare a recording against the rig `base` (the sidecar's overrides applied).
    pub fn new(rec: &Recording, base: &RigParams) -> Result<Self, DataError> {
        let n = rec.len();
        if n < 200 {
            return Err(DataError::Field {
                field: "rows".into(),
                reason: format!("{n} samples are too few to diagnose (need at least 200)"),
            });
        }
        let exp = Experiment::from_recording(rec, base)?;
        let dt = exp.params.dt();
        let t0 = rec.t[0];
        let t: Vec<f64> = rec.t.iter().map(|v| v - t0).collect();
        // The format says one row per control sample; a wildly different spacing means
        // a wrong sample rate in the sidecar.
        let mean_dt = t[n - 1] / (n - 1) as f64;
        if (mean_dt - dt).abs() > 0.05 * dt {
            return Err(DataError::Field {
                field: "sample_rate_hz".into(),
                reason: format!("the rows are {mean_dt:.6} s apart but the sidecar says {dt:.6} s"),
            });
        }
        let (controller, reference) = match &exp.drive {
            Drive::Closed {
                controller,
                reference,
            } => {
                let reference = match (reference, &rec.r) {
                    (Reference::Zero, Some(r)) if rec.meta.reference.is_none() => {
                        Reference::Samples {
                            dt,
                            values: r.clone(),
                        }
                    }
                    (r, _) => r.clone(),
                };
                (Some(controller.clone()), reference)
            }
            Drive::OpenLoop(_) => (None, Reference::Zero),
        };
        let r: Vec<f64> = (0..n).map(|k| reference.at(k as f64 * dt)).collect();
        let mut w = Vec::with_capacity(n);
        let mut acc = 0.0;
        for (rk, xk) in r.iter().zip(&rec.x) {
            w.push(acc);
            acc += (rk - xk) * dt;
        }
        let half = ((0.01 / dt).round() as usize).max(2);
        let xd = centred_slope(&rec.x, dt, half);
        let thd = centred_slope(&rec.theta, dt, half);
        let state_half = ((STATE_WINDOW_S / dt).round() as usize).max(3);
        let has_rod = exp.configuration != Configuration::CartOnly && exp.params.mp > 0.0;
        let spread = rec.theta.iter().fold(f64::MIN, |a, &b| a.max(b))
            - rec.theta.iter().fold(f64::MAX, |a, &b| a.min(b));
        Ok(Self {
            params: exp.params,
            configuration: exp.configuration,
            experiment: rec.meta.experiment,
            controller,
            reference,
            dt,
            t,
            x: rec.x.clone(),
            theta: rec.theta.clone(),
            u: rec.u.clone(),
            r,
            xd,
            thd,
            w,
            has_angle: has_rod && spread > 0.0,
            state_half,
            velocity_sigma: [0.0; 2],
            position_sigma: [0.0; 2],
        }
        .with_velocity_sigma())
    }

    fn with_velocity_sigma(mut self) -> Self {
        let k = cubic_slope_sigma(self.state_half, self.dt) / 12f64.sqrt();
        let q = [
            self.encoder_step(Signal::X),
            self.encoder_step(Signal::Theta),
        ];
        self.velocity_sigma = [k * q[0], k * q[1]];
        self.position_sigma = [q[0] / 12f64.sqrt(), q[1] / 12f64.sqrt()];
        self
    }

    /// The encoder step of a signal: found in the data (the smallest gap between
    /// recorded values), or, when the signal never moved by a count (a cart held by
    /// its stiction through a free decay), the step its rig declares; a reading that
    /// stays on one count still carries that count's uncertainty.
    pub fn encoder_step(&self, s: Signal) -> f64 {
        let found = super::noise::quantisation_step(self.signal(s));
        if found > 0.0 {
            return found;
        }
        match s {
            Signal::X => self.params.x_resolution_m,
            Signal::Theta if self.params.theta_counts_per_rev > 0 => {
                2.0 * std::f64::consts::PI / self.params.theta_counts_per_rev as f64
            }
            Signal::Theta => 0.0,
        }
    }

    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Duration (s).
    pub fn duration(&self) -> f64 {
        self.t.last().copied().unwrap_or(0.0)
    }

    /// The signals compared: `x`, and `theta` when the rod is there.
    pub fn signals(&self) -> Vec<Signal> {
        if self.has_angle {
            vec![Signal::X, Signal::Theta]
        } else {
            vec![Signal::X]
        }
    }

    /// Position and velocity of `y` at sample `k` from a least-squares cubic over
    /// +-`state_half` samples (one-sided near the ends): a quantised encoder's
    /// state, with the quantisation averaged out, for a prediction to start from.
    pub fn local_state(&self, y: &[f64], k: usize) -> (f64, f64) {
        local_cubic(y, k, self.state_half, self.dt)
    }

    /// The recorded values of a signal.
    pub fn signal(&self, s: Signal) -> &[f64] {
        match s {
            Signal::X => &self.x,
            Signal::Theta => &self.theta,
        }
    }
}

/// A compared signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Signal {
    X,
    Theta,
}

impl Signal {
    pub fn name(self) -> &'static str {
        match self {
            Signal::X => "x",
            Signal::Theta => "theta",
        }
    }

    pub fn unit(self) -> &'static str {
        match self {
            Signal::X => "m",
            Signal::Theta => "rad",
        }
    }
}

/// Least-squares slope over `[k - half, k + half]` (one-sided at the ends): a
/// centred derivative with no lag, unbiased for quadratics, and `half` samples
/// average the quantisation noise down.
pub fn centred_slope(y: &[f64], dt: f64, half: usize) -> Vec<f64> {
    let n = y.len();
    (0..n)
        .map(|k| {
            let a = k.saturating_sub(half);
            let b = (k + half).min(n - 1);
            let m = (b - a + 1) as f64;
            let tbar = (a + b) as f64 / 2.0;
            let ybar: f64 = y[a..=b].iter().sum::<f64>() / m;
            let (mut num, mut den) = (0.0, 0.0);
            for (j, &v) in y.iter().enumerate().take(b + 1).skip(a) {
                let d = j as f64 - tbar;
                num += d * (v - ybar);
                den += d * d;
            }
            if den > 0.0 {
                num / (den * dt)
            } else {
                0.0
            }
        })
        .collect()
}

/// Value and slope at `k` of the least-squares cubic through `y[k-half..=k+half]`.
pub fn local_cubic(y: &[f64], k: usize, half: usize, dt: f64) -> (f64, f64) {
    let n = y.len();
    let a = k.saturating_sub(half);
    let b = (k + half).min(n - 1);
    if b - a < 4 {
        return (y[k], 0.0);
    }
    // Normal equations in tau = (j - k) / half, well conditioned on [-1, 1].
    let mut ata = nalgebra::Matrix4::<f64>::zeros();
    let mut aty = nalgebra::Vector4::<f64>::zeros();
    for (j, &v) in y.iter().enumerate().take(b + 1).skip(a) {
        let tau = (j as f64 - k as f64) / half as f64;
        let row = nalgebra::Vector4::new(1.0, tau, tau * tau, tau * tau * tau);
        ata += row * row.transpose();
        aty += row * (v - y[k]);
    }
    match ata.lu().solve(&aty) {
        Some(c) => (y[k] + c[0], c[1] / (half as f64 * dt)),
        None => (y[k], 0.0),
    }
}

/// Standard error of the local cubic's slope per unit of white noise on the samples.
pub fn cubic_slope_sigma(half: usize, dt: f64) -> f64 {
    let mut ata = nalgebra::Matrix4::<f64>::zeros();
    for j in -(half as i64)..=(half as i64) {
        let tau = j as f64 / half as f64;
        let row = nalgebra::Vector4::new(1.0, tau, tau * tau, tau * tau * tau);
        ata += row * row.transpose();
    }
    match ata.try_inverse() {
        Some(inv) => inv[(1, 1)].sqrt() / (half as f64 * dt),
        None => 0.0,
    }
}

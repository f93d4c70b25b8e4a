//! The recording's own noise floor, per signal: what a perfect model would still
//! miss. Three parts, combined in quadrature:
//!
//! - quantisation: the encoder step, found in the data (the smallest gap between
//!   distinct recorded values), as a uniform error `q / sqrt(12)`;
//! - measurement noise beyond quantisation: the robust spread of second differences
//!   (a white noise of deviation `s` gives second differences of deviation
//!   `s sqrt(6)`), which is zero for a clean encoder;
//! - the replay's own sensitivity: the same nominal model replayed with the
//!   encoders' grid shifted by half a count and the initial state by one standard
//!   deviation of its quantisation (whole runs), or with the starting velocities of
//!   short predictions moved by one standard error of their estimate (multiple
//!   shooting). How far the two replays drift apart is how far any model's replay
//!   may sit from the rig by chance.

use super::data::{Data, Signal};
use super::replay::{predict, Method, Model, Opts, Prediction};

/// Noise floor of one signal, in its unit (m or rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Floor {
    /// Encoder step found in the data.
    pub step: f64,
    /// Measurement noise (quantisation and white noise), RMS.
    pub measurement: f64,
    /// Replay sensitivity, RMS.
    pub replay: f64,
    /// Whether the replay sensitivity is part of the floor: it is for short
    /// predictions from estimated states, whose starting error it measures; a
    /// closed loop replayed on the recording's own
    /// encoder grid is compared sample for sample, and there the sensitivity only
    /// decides the replay method.
    pub replay_counts: bool,
}

impl Floor {
    /// The combined floor (RMS).
    pub fn total(&self) -> f64 {
        let r = if self.replay_counts { self.replay } else { 0.0 };
        (self.measurement.powi(2) + r.powi(2)).sqrt().max(1e-12)
    }

    /// How much the replay moves when the encoders' grid moves by half a count, in
    /// measurement floors: above [`CHAOTIC`] the closed loop is chaotic.
    pub fn sensitivity(&self) -> f64 {
        self.replay / self.measurement.max(1e-12)
    }
}

/// Sensitivity (in measurement floors) above which a whole-run replay is
/// unpredictable and multiple shooting is used.
pub const CHAOTIC: f64 = 10.0;

/// The encoder step of a signal: the 5th percentile of the gaps between distinct
/// recorded values (robust to the CSV's last-digit rounding).
pub fn quantisation_step(y: &[f64]) -> f64 {
    let mut v: Vec<f64> = y.iter().copied().filter(|v| v.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    let mut gaps: Vec<f64> = v
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|&g| g > 1e-12)
        .collect();
    if gaps.is_empty() {
        return 0.0;
    }
    gaps.sort_by(f64::total_cmp);
    gaps[gaps.len() / 20]
}

/// Robust deviation of white measurement noise from second differences (MAD).
pub fn white_noise(y: &[f64]) -> f64 {
    if y.len() < 3 {
        return 0.0;
    }
    let mut d: Vec<f64> = y
        .windows(3)
        .map(|w| (w[2] - 2.0 * w[1] + w[0]).abs())
        .collect();
    d.sort_by(f64::total_cmp);
    1.4826 * d[d.len() / 2] / 6f64.sqrt()
}

/// Root-mean-square difference between a prediction and the recording.
pub fn rms_error(data: &Data, p: &Prediction, s: Signal) -> f64 {
    let (rec, pred) = (data.signal(s), p.signal(s));
    let (ss, cnt) = data
        .recorded(p.start..p.start + pred.len(), 1)
        .fold((0.0, 0usize), |(ss, cnt), k| {
            (ss + (rec[k] - pred[k - p.start]).powi(2), cnt + 1)
        });
    if cnt == 0 {
        return 0.0;
    }
    let v = (ss / cnt as f64).sqrt();
    if v.is_finite() {
        v
    } else {
        f64::INFINITY
    }
}

/// The noise floor of each compared signal, given the replay method and nominal model.
/// These floors weigh the signals in the fits and the held-out scores.
pub fn floors(data: &Data, nominal: &Model, method: Method, opts: Opts) -> Vec<(Signal, Floor)> {
    // Whole runs: the encoders' grid moved by half a count. Short predictions: their
    // starting velocities moved by one standard error of their estimate.
    let probe = match method {
        Method::Shooting { .. } => Opts {
            state_perturbation: 1.0,
            ..opts
        },
        _ => Opts {
            quant_shift: 0.5,
            initial_shift: 1.0,
            ..opts
        },
    };
    probed(data, nominal, method, opts, probe)
}

/// The floors the verdict compares the nominal model's error with: for short
/// predictions, their starting positions as well as their velocities moved by one
/// standard error. Where the cart sticks and slips, where it starts within its
/// count decides when it breaks away, and a perfect model misses by that much; the
/// fits keep the gentler floors of [`floors`], whose weighting finds effects better.
pub fn verdict_floors(
    data: &Data,
    nominal: &Model,
    method: Method,
    opts: Opts,
) -> Vec<(Signal, Floor)> {
    match method {
        Method::Shooting { .. } => {
            let probe = Opts {
                state_perturbation: 1.0,
                position_perturbation: 1.0,
                ..opts
            };
            probed(data, nominal, method, opts, probe)
        }
        _ => floors(data, nominal, method, opts),
    }
}

/// RMS (m or rad) of the difference of two replays of signal `s` over the samples
/// they share.
pub fn rms_difference(a: &Prediction, b: &Prediction, s: Signal) -> f64 {
    let (p, q) = (a.signal(s), b.signal(s));
    let d: f64 = p.iter().zip(q).map(|(x, y)| (x - y).powi(2)).sum();
    (d / p.len().min(q.len()).max(1) as f64).sqrt()
}

fn probed(
    data: &Data,
    nominal: &Model,
    method: Method,
    opts: Opts,
    probe: Opts,
) -> Vec<(Signal, Floor)> {
    let n = data.len();
    let a = predict(data, nominal, method, 0..n, opts);
    let b = predict(data, nominal, method, 0..n, probe);
    data.signals()
        .into_iter()
        .map(|s| {
            let y = data.signal(s);
            let step = data.encoder_step(s);
            let measurement = ((step * step) / 12.0 + white_noise(y).powi(2)).sqrt();
            let replay = if a.finite && b.finite {
                rms_difference(&a, &b, s)
            } else {
                f64::INFINITY
            };
            (
                s,
                Floor {
                    step,
                    measurement,
                    replay,
                    replay_counts: matches!(method, Method::Shooting { .. }),
                },
            )
        })
        .collect()
}

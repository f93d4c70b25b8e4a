//! Performance metrics of one recording (recording-format.md), each defined here
//! precisely so that a student can recompute it from the CSV by hand.
//!
//! Conventions used by every metric:
//! - Samples are the recording's rows; `dt` is the sample period. Averages are
//!   sample means; integrals use the trapezoid rule over the sample times.
//! - The reference `r` is the recording's `r` column, or the sidecar's reference
//!   evaluated at each `t`, or zero.
//! - The pendulum deviation is `wrap(theta - theta_eq)` in (-pi, pi], with
//!   `theta_eq = 0` (hanging down) for gantry and cart-only runs and `pi` (upright)
//!   for inverted and swing-up runs.
//! - A *reference step* is an isolated jump of `r` between two samples: `|dr| >= 1 um`
//!   and at least ten times the change of `r` over each neighbouring sample period
//!   (so a sine or interpolated samples never count as steps). The run's start is a
//!   step too when `r(0)` differs from the initial cart position `x(0)` by more than
//!   1 um (a square wave starts at `+amplitude` from rest at 0). Each step's *window*
//!   runs from its sample to the sample before the next step (or the end). Its size
//!   is `delta = r_new - r_old`, with `r_old = x(0)` for the start step. A step
//!   whose window is shorter than `min_step_window_s` (0.5 s by default: a step at
//!   the very end of a run, as when the duration is a whole number of periods) is
//!   not judged: too little of its response is recorded.
//! - A run the supervisor stopped is measured up to the stop (the sample at the
//!   stop time included): what follows is the rig made safe (force zero), not the
//!   controller's doing. `duration_s` stays the recording's length.

use crate::error::{GradeError, NoValue, WeightsError};
use rt_loop::configuration::Configuration;
use rt_loop::controller::wrap_pi;
use rt_loop::estimator::SlopeEstimator;
use rt_loop::recording::{ControllerSpec, Recording};
use rt_loop::sim::Disturbance;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Smallest jump of `r` that can be a step (m).
const STEP_MIN_M: f64 = 1e-6;
/// A step's jump must be this many times the neighbouring changes of `r`.
const STEP_ISOLATION: f64 = 10.0;
/// The steady-state error is averaged over this final fraction of a window.
pub const STEADY_FRACTION: f64 = 0.2;

/// The metric vocabulary that assignments' criteria name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MetricName {
    SettlingTimeS,
    OvershootPct,
    RiseTimeS,
    SteadyStateErrorM,
    PendulumMaxDevRad,
    PendulumRmsDevRad,
    ForceRmsN,
    ForcePeakN,
    SaturationFraction,
    LqrCost,
    RecoveryTimeS,
    SupervisorStopped,
    TimeToUprightS,
    StayedBalanced,
}

impl MetricName {
    pub const ALL: [MetricName; 14] = [
        Self::SettlingTimeS,
        Self::OvershootPct,
        Self::RiseTimeS,
        Self::SteadyStateErrorM,
        Self::PendulumMaxDevRad,
        Self::PendulumRmsDevRad,
        Self::ForceRmsN,
        Self::ForcePeakN,
        Self::SaturationFraction,
        Self::LqrCost,
        Self::RecoveryTimeS,
        Self::SupervisorStopped,
        Self::TimeToUprightS,
        Self::StayedBalanced,
    ];

    /// The name as written in assignments and JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::SettlingTimeS => "settling_time_s",
            Self::OvershootPct => "overshoot_pct",
            Self::RiseTimeS => "rise_time_s",
            Self::SteadyStateErrorM => "steady_state_error_m",
            Self::PendulumMaxDevRad => "pendulum_max_dev_rad",
            Self::PendulumRmsDevRad => "pendulum_rms_dev_rad",
            Self::ForceRmsN => "force_rms_n",
            Self::ForcePeakN => "force_peak_n",
            Self::SaturationFraction => "saturation_fraction",
            Self::LqrCost => "lqr_cost",
            Self::RecoveryTimeS => "recovery_time_s",
            Self::SupervisorStopped => "supervisor_stopped",
            Self::TimeToUprightS => "time_to_upright_s",
            Self::StayedBalanced => "stayed_balanced",
        }
    }

    /// Whether the metric is a yes/no (reported as 1 or 0 to criteria).
    pub fn is_boolean(self) -> bool {
        matches!(self, Self::SupervisorStopped | Self::StayedBalanced)
    }

    /// Whether the metric is about reference steps (needs a step or square reference).
    pub fn needs_steps(self) -> bool {
        matches!(
            self,
            Self::SettlingTimeS | Self::OvershootPct | Self::RiseTimeS
        )
    }
}

impl std::fmt::Display for MetricName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The LQR weights of eq. 24: `Q` (5x5, on `[x, xd, theta or phi, thd, w]`) and `R`.
#[derive(Debug, Clone, PartialEq)]
pub struct LqrWeights {
    pub q: [[f64; 5]; 5],
    pub r: f64,
}

impl LqrWeights {
    /// Diagonal `Q`.
    pub fn diagonal(q: [f64; 5], r: f64) -> Self {
        let mut m = [[0.0; 5]; 5];
        for i in 0..5 {
            m[i][i] = q[i];
        }
        Self { q: m, r }
    }

    /// `Q` from a diagonal (5 numbers) or a full matrix (5 rows of 5); the error says why.
    pub fn from_rows(q: &QMatrix, r: f64) -> Result<Self, WeightsError> {
        match q {
            QMatrix::Diagonal(d) => {
                let d: [f64; 5] = d
                    .as_slice()
                    .try_into()
                    .map_err(|_| WeightsError::DiagonalLength(d.len()))?;
                Ok(Self::diagonal(d, r))
            }
            QMatrix::Full(rows) => {
                if rows.len() != 5 || rows.iter().any(|row| row.len() != 5) {
                    return Err(WeightsError::FullShape);
                }
                let mut m = [[0.0; 5]; 5];
                for (i, row) in rows.iter().enumerate() {
                    m[i].copy_from_slice(row);
                }
                Ok(Self { q: m, r })
            }
        }
    }

    /// `x^T Q x + R u^2`.
    pub fn integrand(&self, x: &[f64; 5], u: f64) -> f64 {
        let mut s = 0.0;
        for i in 0..5 {
            for j in 0..5 {
                s += x[i] * self.q[i][j] * x[j];
            }
        }
        s + self.r * u * u
    }
}

/// `Q` as written by a user: the diagonal, or the full matrix.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum QMatrix {
    Diagonal(Vec<f64>),
    Full(Vec<Vec<f64>>),
}

/// Why and when a run was stopped by the supervisor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StopInfo {
    /// Time of the stop (s), when known.
    pub t: Option<f64>,
    /// The supervisor's reason, e.g. `soft_limit`, `pendulum_fell`, `diverged`.
    pub reason: String,
}

impl StopInfo {
    /// The supervisor stop a sidecar records, if any. Accepted forms (the first
    /// found wins): `"stop": {"reason": R, "at_s": T}` as the real-time loop writes
    /// it (also `"stopped"` or `"supervisor_stop"`; `t` may be spelled `t_s`, `at`
    /// or `at_s`; `R` a name or `{name: detail}`), or `"stop_reason": R` with
    /// `"stop_t": T`. The reasons `completed`, `aborted` and `shutdown` (the run's
    /// end, its owner, the server) are not supervisor stops.
    pub fn from_sidecar(extra: &serde_json::Map<String, serde_json::Value>) -> Option<Self> {
        let reason_of = |v: &serde_json::Value| -> String {
            match v {
                serde_json::Value::String(s) => s.clone(),
                serde_json::Value::Object(o) => {
                    o.keys().next().cloned().unwrap_or_else(|| "unknown".into())
                }
                _ => "unknown".into(),
            }
        };
        let found = ["stop", "stopped", "supervisor_stop"]
            .iter()
            .find_map(|key| match extra.get(*key) {
                Some(serde_json::Value::Object(o)) => Some(Self {
                    reason: o.get("reason").map_or_else(|| "unknown".into(), reason_of),
                    t: ["t", "t_s", "at", "at_s"]
                        .iter()
                        .find_map(|k| o.get(*k).and_then(|v| v.as_f64())),
                }),
                _ => None,
            })
            .or_else(|| {
                extra.get("stop_reason").map(|r| Self {
                    t: extra.get("stop_t").and_then(|v| v.as_f64()),
                    reason: reason_of(r),
                })
            })?;
        (!matches!(found.reason.as_str(), "completed" | "aborted" | "shutdown")).then_some(found)
    }
}

/// The settings the metrics depend on (an assignment's `[metrics]` table).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MetricSettings {
    /// Settling band as a fraction of each step's size (default 0.02 = 2 %).
    pub settling_band: f64,
    /// Diagonal or full `Q` of the LQR cost (eq. 24); with `lqr_r`, enables `lqr_cost`.
    pub lqr_q: Option<QMatrix>,
    pub lqr_r: Option<f64>,
    /// Steps with a shorter window (s) are not judged (default 0.5 s).
    pub min_step_window_s: f64,
    /// Recovery: the pendulum deviation must stay within this (rad), default 0.05.
    pub recovery_band_rad: f64,
    /// Recovery: optionally also `|x - r|` within this (m).
    pub recovery_band_m: Option<f64>,
    /// Swing-up: "upright" is `|phi| <= upright_band_rad` (default 0.1 rad).
    pub upright_band_rad: f64,
    /// Swing-up: "stayed balanced" is `|phi| <= balance_band_rad` after upright
    /// (default 0.5 rad) to the end, with no supervisor stop.
    pub balance_band_rad: f64,
    /// A sample is saturated when `|u| >= force_limit_n - saturation_tolerance_n`
    /// (default 1 mN: below one DAC step of 14.6 mN, above the CSV's 10 uN rounding).
    pub saturation_tolerance_n: f64,
}

impl Default for MetricSettings {
    fn default() -> Self {
        Self {
            settling_band: 0.02,
            min_step_window_s: 0.5,
            lqr_q: None,
            lqr_r: None,
            recovery_band_rad: 0.05,
            recovery_band_m: None,
            upright_band_rad: 0.1,
            balance_band_rad: 0.5,
            saturation_tolerance_n: 1e-3,
        }
    }
}

impl MetricSettings {
    /// The LQR weights, when both `lqr_q` and `lqr_r` are given and well formed.
    pub fn lqr(&self) -> Result<Option<LqrWeights>, WeightsError> {
        match (&self.lqr_q, self.lqr_r) {
            (Some(q), Some(r)) => LqrWeights::from_rows(q, r).map(Some),
            (None, None) => Ok(None),
            (Some(_), None) => Err(WeightsError::QWithoutR),
            (None, Some(_)) => Err(WeightsError::RWithoutQ),
        }
    }
}

/// Everything the metrics need beside the recording.
#[derive(Debug, Clone, Default)]
pub struct MetricContext {
    pub settings: MetricSettings,
    /// The amplifier's force limit (N); the rig's `force_limit_n` (15 N by default).
    pub force_limit_n: Option<f64>,
    /// The disturbance applied; if `None`, the sidecar's `disturbances[0]`.
    pub disturbance: Option<Disturbance>,
    /// The supervisor's stop; if `None`, read from the sidecar (`StopInfo::from_sidecar`).
    pub stop: Option<StopInfo>,
}

/// The metrics of one reference step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepMetrics {
    /// Time of the step (s).
    pub t: f64,
    /// `r_old`, `r_new` (m).
    pub from_m: f64,
    pub to_m: f64,
    /// End of the step's window (s): the next step's sample, or the last sample.
    pub window_end_s: f64,
    /// Time from the step until `|x - r_new| <= band |delta|` for the rest of the
    /// window; `None` if the window's last sample is still outside the band.
    pub settling_time_s: Option<f64>,
    /// `100 max(0, max_window sgn(delta) (x - r_new)) / |delta|` (%).
    pub overshoot_pct: f64,
    /// Time between the first crossings (interpolated) of `r_old + 0.1 delta` and
    /// `r_old + 0.9 delta`; `None` if the cart never reaches 90 %.
    pub rise_time_s: Option<f64>,
    /// `|mean(r_new - x)|` over the final 20 % of the window (m).
    pub steady_state_error_m: f64,
}

/// What every run is summed up by: a job shows it as its `metrics`, a grade's
/// metrics hold it. Rows written before the names were shared say `max_abs_u_n`
/// and `saturated_fraction`; grades written before hold only the force and the
/// duration (the rest reads as 0).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunMetrics {
    #[serde(default)]
    pub samples: usize,
    /// Recording length (s).
    pub duration_s: f64,
    /// Largest |x| (m).
    #[serde(default)]
    pub max_abs_x_m: f64,
    /// Largest angle from the configuration's equilibrium (rad); for the swing-up,
    /// from upright over the last quarter of the run.
    #[serde(default)]
    pub max_abs_angle_rad: f64,
    /// RMS of r - x (m).
    #[serde(default)]
    pub rms_tracking_error_m: f64,
    /// `max |u|` (N).
    #[serde(alias = "max_abs_u_n")]
    pub force_peak_n: f64,
    /// Fraction of samples with `|u| >= force_limit - tolerance`.
    #[serde(alias = "saturated_fraction")]
    pub saturation_fraction: f64,
    /// End-stop impacts (simulated runs; 0 where unknown).
    #[serde(default)]
    pub stop_hits: u32,
}

impl RunMetrics {
    /// The summary of `rec`: a sample is saturated when `|u| >= force_limit_n -
    /// tolerance_n`.
    pub fn of(
        rec: &Recording,
        configuration: Configuration,
        force_limit_n: f64,
        tolerance_n: f64,
        stop_hits: u32,
    ) -> Self {
        let n = rec.len();
        let (from, eq) = match configuration {
            Configuration::SwingUp => (n - n / 4, PI),
            c => (0, c.theta_equilibrium()),
        };
        let angle = rec.theta[from.min(n)..]
            .iter()
            .map(|th| wrap_pi(th - eq).abs())
            .fold(0.0, f64::max);
        let err2: f64 = match &rec.r {
            Some(r) => r.iter().zip(&rec.x).map(|(r, x)| (r - x) * (r - x)).sum(),
            None => rec.x.iter().map(|x| x * x).sum(),
        };
        let sat = rec
            .u
            .iter()
            .filter(|u| u.abs() >= force_limit_n - tolerance_n)
            .count();
        let per_sample = |v: f64| if n > 0 { v / n as f64 } else { 0.0 };
        Self {
            samples: n,
            duration_s: rec.duration(),
            max_abs_x_m: rec.x.iter().fold(0.0, |a, x| a.max(x.abs())),
            max_abs_angle_rad: angle,
            rms_tracking_error_m: per_sample(err2).sqrt(),
            force_peak_n: rec.u.iter().fold(0.0, |a, u| a.max(u.abs())),
            saturation_fraction: per_sample(sat as f64),
            stop_hits,
        }
    }
}

/// The metrics of a recording. `None` means "does not apply" or "never happened";
/// `Metrics::value` says which.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub configuration: Configuration,
    /// The run's summary (the duration is the whole recording's, the rest up to a
    /// supervisor stop).
    #[serde(flatten)]
    pub run: RunMetrics,
    /// Each reference step, in time order.
    pub steps: Vec<StepMetrics>,
    /// The settling band used (fraction of the step size).
    pub settling_band: f64,
    /// Worst (largest) settling time over the steps; `None` if there is no step or
    /// any step did not settle.
    pub settling_time_s: Option<f64>,
    /// Largest overshoot over the steps (%).
    pub overshoot_pct: Option<f64>,
    /// Largest 10-90 % rise time over the steps (s); `None` if one never reached 90 %.
    pub rise_time_s: Option<f64>,
    /// Largest steady-state error over the steps (m); with no step, `|mean(r - x)|`
    /// over the final 20 % of the recording.
    pub steady_state_error_m: Option<f64>,
    /// `down` or `up`: what the pendulum deviation is measured from.
    pub pendulum_reference: String,
    /// `max |wrap(theta - theta_eq)|` (rad); for swing-up, after reaching upright.
    pub pendulum_max_dev_rad: Option<f64>,
    /// `sqrt(mean wrap(theta - theta_eq)^2)` (rad); for swing-up, after upright.
    pub pendulum_rms_dev_rad: Option<f64>,
    /// `sqrt(mean u^2)` (N).
    pub force_rms_n: f64,
    /// `J = int (e^T Q e + R u^2) dt` (eq. 24) over the recording, `e` the augmented
    /// state's deviation from the closed loop's equilibrium at the current reference:
    /// `e = [x - r, xd, theta - theta_eq, thd, w - w*]`, `w = int (r - x) dt` as the
    /// controller integrates it (forward Euler from 0), `w* = -k1 r / ki` the
    /// integral that holds the cart at rest at `r` (`u = 0`); with `r = 0` this is
    /// eq. 24's state exactly. Velocities from the recording's `xd`, `thd` columns,
    /// else the 15 ms slope estimator of eq. 21. `None` without `Q`, `R`.
    pub lqr_cost: Option<f64>,
    /// Time from the disturbance's start until the pendulum deviation (and `|x - r|`
    /// if a cart band is set) stays within the recovery band until the next
    /// reference step or the end; `None` without a disturbance, if never, or if the
    /// supervisor stopped the run after the disturbance began.
    pub recovery_time_s: Option<f64>,
    /// The disturbance the recovery was measured from.
    pub disturbance: Option<Disturbance>,
    /// Whether the supervisor stopped the run, when and why.
    pub supervisor_stopped: bool,
    pub stop_reason: Option<String>,
    pub stop_time_s: Option<f64>,
    /// Swing-up: first time with `|wrap(theta - pi)| <= upright_band_rad` (s).
    pub time_to_upright_s: Option<f64>,
    /// Swing-up: after that time, `|phi| <= balance_band_rad` to the end with no stop.
    pub stayed_balanced: Option<bool>,
}

impl Metrics {
    /// The value a criterion sees (booleans as 1 or 0), or why there is none.
    pub fn value(&self, name: MetricName) -> Result<f64, NoValue> {
        let b = |v: bool| if v { 1.0 } else { 0.0 };
        let unsettled = || {
            self.steps
                .iter()
                .find(|s| s.settling_time_s.is_none())
                .map(|s| NoValue::Unsettled {
                    t: s.t,
                    band_pct: self.settling_band * 100.0,
                    window_end_s: s.window_end_s,
                })
                .unwrap_or(NoValue::NoStep)
        };
        let v = match name {
            MetricName::SettlingTimeS => self.settling_time_s.ok_or_else(unsettled)?,
            MetricName::OvershootPct => self.overshoot_pct.ok_or(NoValue::NoStep)?,
            MetricName::RiseTimeS => self.rise_time_s.ok_or({
                if self.steps.is_empty() {
                    NoValue::NoStep
                } else {
                    NoValue::NeverRose
                }
            })?,
            MetricName::SteadyStateErrorM => self.steady_state_error_m.ok_or(NoValue::Empty)?,
            MetricName::PendulumMaxDevRad => {
                self.pendulum_max_dev_rad.ok_or(NoValue::NeverUpright)?
            }
            MetricName::PendulumRmsDevRad => {
                self.pendulum_rms_dev_rad.ok_or(NoValue::NeverUpright)?
            }
            MetricName::ForceRmsN => self.force_rms_n,
            MetricName::ForcePeakN => self.run.force_peak_n,
            MetricName::SaturationFraction => self.run.saturation_fraction,
            MetricName::LqrCost => self.lqr_cost.ok_or(NoValue::NoWeights)?,
            MetricName::RecoveryTimeS => self.recovery_time_s.ok_or({
                if self.disturbance.is_none() {
                    NoValue::NoDisturbance
                } else if self.supervisor_stopped {
                    NoValue::StoppedBeforeRecovery
                } else {
                    NoValue::NotRecovered
                }
            })?,
            MetricName::SupervisorStopped => b(self.supervisor_stopped),
            MetricName::TimeToUprightS => self.time_to_upright_s.ok_or(NoValue::NeverUpright)?,
            MetricName::StayedBalanced => b(self.stayed_balanced.ok_or(NoValue::NotSwingUp)?),
        };
        Ok(v)
    }
}

/// A detected reference step: sample index and levels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub index: usize,
    pub from: f64,
    pub to: f64,
}

/// The reference steps of `r` (see the module doc), the run starting at `x0`.
pub fn detect_steps(r: &[f64], x0: f64) -> Vec<Step> {
    let mut steps = Vec::new();
    let Some(&r0) = r.first() else {
        return steps;
    };
    if (r0 - x0).abs() > STEP_MIN_M {
        steps.push(Step {
            index: 0,
            from: x0,
            to: r0,
        });
    }
    for i in 1..r.len() {
        let d = (r[i] - r[i - 1]).abs();
        if d < STEP_MIN_M {
            continue;
        }
        let before = if i >= 2 {
            (r[i - 1] - r[i - 2]).abs()
        } else {
            0.0
        };
        let after = r.get(i + 1).map_or(0.0, |n| (n - r[i]).abs());
        if d >= STEP_ISOLATION * before.max(after) {
            steps.push(Step {
                index: i,
                from: r[i - 1],
                to: r[i],
            });
        }
    }
    steps
}

/// The reference at each sample: the `r` column, else the sidecar's, else zero.
pub fn reference_samples(rec: &Recording) -> Vec<f64> {
    if let Some(r) = &rec.r {
        return r.clone();
    }
    match &rec.meta.reference {
        Some(re) => rec.t.iter().map(|&t| re.at(t)).collect(),
        None => vec![0.0; rec.len()],
    }
}

/// The metrics of step `s` over samples `[s.index, end)`.
pub fn step_metrics(
    t: &[f64],
    x: &[f64],
    r: &[f64],
    s: Step,
    end: usize,
    band: f64,
) -> StepMetrics {
    let delta = s.to - s.from;
    let dir = delta.signum();
    let tol = band * delta.abs();
    let (i0, t0) = (s.index, t[s.index]);
    let last_out = (i0..end).rev().find(|&i| (x[i] - r[i]).abs() > tol);
    let settling_time_s = match last_out {
        None => Some(0.0),
        Some(j) if j + 1 >= end => None,
        Some(j) => Some(t[j + 1] - t0),
    };
    let peak = (i0..end).map(|i| dir * (x[i] - s.to)).fold(0.0, f64::max);
    let cross = |level: f64, from: usize| -> Option<(usize, f64)> {
        (from..end).find(|&i| dir * (x[i] - level) >= 0.0).map(|i| {
            if i == i0 || i == from {
                return (i, t[i]);
            }
            // Linear interpolation between the samples either side of the crossing.
            let (a, b) = (x[i - 1] - level, x[i] - level);
            let f = if (a - b).abs() > 0.0 {
                a / (a - b)
            } else {
                1.0
            };
            (i, t[i - 1] + f * (t[i] - t[i - 1]))
        })
    };
    let rise_time_s = cross(s.from + 0.1 * delta, i0)
        .and_then(|(i10, t10)| cross(s.from + 0.9 * delta, i10).map(|(_, t90)| t90 - t10));
    StepMetrics {
        t: t0,
        from_m: s.from,
        to_m: s.to,
        window_end_s: t[end - 1],
        settling_time_s,
        overshoot_pct: 100.0 * peak / delta.abs(),
        rise_time_s,
        steady_state_error_m: steady_error(x, r, i0, end),
    }
}

/// `|mean(r - x)|` over the final `STEADY_FRACTION` of samples `[i0, end)`.
fn steady_error(x: &[f64], r: &[f64], i0: usize, end: usize) -> f64 {
    let n = end - i0;
    let k = ((n as f64 * STEADY_FRACTION).ceil() as usize).clamp(1, n.max(1));
    let s: f64 = (end - k..end).map(|i| r[i] - x[i]).sum();
    (s / k as f64).abs()
}

/// Compute every metric of a recording.
pub fn compute(rec: &Recording, ctx: &MetricContext) -> Result<Metrics, GradeError> {
    if rec.is_empty() {
        return Err(GradeError::Empty);
    }
    let stop = ctx
        .stop
        .clone()
        .or_else(|| StopInfo::from_sidecar(&rec.meta.extra));
    match stop.as_ref().and_then(|s| s.t) {
        Some(ts) if rec.t.last().is_some_and(|&l| l > ts) => {
            let n = rec.t.partition_point(|&t| t <= ts).max(1);
            let mut m = compute_samples(&rec.head(n), ctx, stop.clone())?;
            m.run.duration_s = rec.duration();
            Ok(m)
        }
        _ => compute_samples(rec, ctx, stop),
    }
}

fn compute_samples(
    rec: &Recording,
    ctx: &MetricContext,
    stop: Option<StopInfo>,
) -> Result<Metrics, GradeError> {
    let cfg = rec.meta.configuration;
    let settings = &ctx.settings;
    let r = reference_samples(rec);
    let (t, x) = (&rec.t, &rec.x);
    let n = rec.len();
    let steps = detect_steps(&r, x[0]);
    let step_ms: Vec<StepMetrics> = steps
        .iter()
        .enumerate()
        .filter_map(|(k, s)| {
            let end = steps.get(k + 1).map_or(n, |nx| nx.index);
            let long_enough = t[end - 1] - t[s.index] >= settings.min_step_window_s;
            long_enough.then(|| step_metrics(t, x, &r, *s, end, settings.settling_band))
        })
        .collect();
    let worst = |f: &dyn Fn(&StepMetrics) -> Option<f64>| -> Option<f64> {
        if step_ms.is_empty() {
            return None;
        }
        step_ms
            .iter()
            .map(f)
            .try_fold(0.0_f64, |a, v| v.map(|v| a.max(v)))
    };
    let settling_time_s = worst(&|s| s.settling_time_s);
    let overshoot_pct = worst(&|s| Some(s.overshoot_pct));
    let rise_time_s = worst(&|s| s.rise_time_s);
    let steady_state_error_m = if step_ms.is_empty() {
        Some(steady_error(x, &r, 0, n))
    } else {
        worst(&|s| Some(s.steady_state_error_m))
    };

    let up = matches!(cfg, Configuration::Inverted | Configuration::SwingUp);
    let theta_eq = if up { PI } else { 0.0 };
    let dev: Vec<f64> = rec.theta.iter().map(|th| wrap_pi(th - theta_eq)).collect();

    let (time_to_upright_s, stayed_balanced, from) = if cfg == Configuration::SwingUp {
        swing_up(t, &dev, settings, stop.as_ref())
    } else {
        (None, None, Some(0))
    };
    let (pendulum_max_dev_rad, pendulum_rms_dev_rad) = match from {
        Some(i0) => {
            let d = &dev[i0..];
            (
                Some(d.iter().fold(0.0_f64, |a, v| a.max(v.abs()))),
                Some(rms(d)),
            )
        }
        None => (None, None),
    };

    let limit = ctx.force_limit_n.unwrap_or(15.0);
    let run = RunMetrics::of(rec, cfg, limit, settings.saturation_tolerance_n, 0);

    let lqr_cost = settings.lqr()?.map(|w| lqr_cost(rec, &r, theta_eq, &w));

    let disturbance = ctx.disturbance.clone().or_else(|| {
        rec.meta
            .extra
            .get("disturbances")
            .and_then(|v| serde_json::from_value::<Vec<Disturbance>>(v.clone()).ok())
            .and_then(|v| v.into_iter().next())
    });
    // A run stopped after the disturbance began did not recover, whatever the
    // last samples before the stop look like.
    let stopped_after = |start: f64| {
        stop.as_ref()
            .is_some_and(|s| s.t.is_none_or(|ts| ts >= start))
    };
    let recovery_time_s = disturbance.as_ref().and_then(|d| {
        if stopped_after(d.start()) {
            None
        } else {
            recovery_time(t, x, &r, &dev, &steps, d.start(), settings)
        }
    });

    Ok(Metrics {
        configuration: cfg,
        run,
        steps: step_ms,
        settling_band: settings.settling_band,
        settling_time_s,
        overshoot_pct,
        rise_time_s,
        steady_state_error_m,
        pendulum_reference: if up { "up" } else { "down" }.into(),
        pendulum_max_dev_rad,
        pendulum_rms_dev_rad,
        force_rms_n: rms(&rec.u),
        lqr_cost,
        recovery_time_s,
        disturbance,
        supervisor_stopped: stop.is_some(),
        stop_reason: stop.as_ref().map(|s| s.reason.clone()),
        stop_time_s: stop.as_ref().and_then(|s| s.t),
        time_to_upright_s,
        stayed_balanced,
    })
}

fn rms(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    (v.iter().map(|a| a * a).sum::<f64>() / v.len() as f64).sqrt()
}

/// Swing-up: (time to upright, stayed balanced, index from which the pendulum
/// deviation metrics are taken).
fn swing_up(
    t: &[f64],
    dev: &[f64],
    s: &MetricSettings,
    stop: Option<&StopInfo>,
) -> (Option<f64>, Option<bool>, Option<usize>) {
    let Some(i) = dev.iter().position(|d| d.abs() <= s.upright_band_rad) else {
        return (None, Some(false), None);
    };
    let held = dev[i..].iter().all(|d| d.abs() <= s.balance_band_rad);
    // A stop after upright (or one whose time is unknown) means it did not stay up.
    let stopped_after = stop.is_some_and(|st| st.t.is_none_or(|ts| ts >= t[i]));
    (Some(t[i] - t[0]), Some(held && !stopped_after), Some(i))
}

/// The cost of eq. 24 (see `Metrics::lqr_cost`).
fn lqr_cost(rec: &Recording, r: &[f64], theta_eq: f64, w8: &LqrWeights) -> f64 {
    let n = rec.len();
    let dt = if n > 1 {
        rec.duration() / (n - 1) as f64
    } else {
        0.0
    };
    let (xd, thd) = match (&rec.xd, &rec.thd) {
        (Some(a), Some(b)) => (a.clone(), b.clone()),
        _ => {
            let dt = if dt > 0.0 {
                dt
            } else {
                1.0 / rec.meta.sample_rate_hz
            };
            (estimate(&rec.x, dt), estimate(&rec.theta, dt))
        }
    };
    let (k1, ki) = match &rec.meta.controller {
        Some(ControllerSpec::StateFeedback { k }) | Some(ControllerSpec::SwingUp { k, .. }) => {
            (k[0], k[4])
        }
        None => (0.0, 0.0),
    };
    let mut w = 0.0;
    let mut prev: Option<(f64, f64)> = None;
    let mut j = 0.0;
    for i in 0..n {
        let w_star = if ki != 0.0 { -k1 * r[i] / ki } else { 0.0 };
        let e = [
            rec.x[i] - r[i],
            xd[i],
            wrap_pi(rec.theta[i] - theta_eq),
            thd[i],
            w - w_star,
        ];
        let f = w8.integrand(&e, rec.u[i]);
        if let Some((tp, fp)) = prev {
            j += 0.5 * (f + fp) * (rec.t[i] - tp);
        }
        prev = Some((rec.t[i], f));
        // Forward Euler, as the controller integrates (controller.rs, eq. 12).
        if i + 1 < n {
            w += (r[i] - rec.x[i]) * (rec.t[i + 1] - rec.t[i]);
        }
    }
    j
}

/// Velocities by the paper's 15 ms slope estimator (eq. 21), causal as on the rig.
fn estimate(y: &[f64], dt: f64) -> Vec<f64> {
    let mut est = SlopeEstimator::paper(dt);
    y.iter().map(|&v| est.update(v)).collect()
}

/// See `Metrics::recovery_time_s`.
fn recovery_time(
    t: &[f64],
    x: &[f64],
    r: &[f64],
    dev: &[f64],
    steps: &[Step],
    start_s: f64,
    s: &MetricSettings,
) -> Option<f64> {
    let i0 = t.iter().position(|&ti| ti >= start_s - 1e-12)?;
    let end = steps
        .iter()
        .find(|st| st.index > i0)
        .map_or(t.len(), |st| st.index);
    let out = |i: usize| {
        dev[i].abs() > s.recovery_band_rad
            || s.recovery_band_m.is_some_and(|b| (x[i] - r[i]).abs() > b)
    };
    match (i0..end).rev().find(|&i| out(i)) {
        None => Some(0.0),
        Some(j) if j + 1 >= end => None,
        Some(j) => Some(t[j + 1] - t[i0]),
    }
}

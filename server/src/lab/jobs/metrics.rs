//! What a student first wants to know about a run, computed from its recording.

use rt_loop::recording::Recording;
use rt_loop::Configuration;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct Metrics {
    pub samples: usize,
    pub duration_s: f64,
    /// Largest |x| (m).
    pub max_abs_x_m: f64,
    /// Largest angle from the configuration's equilibrium (rad); for the swing-up,
    /// from upright over the last quarter of the run.
    pub max_abs_angle_rad: f64,
    /// RMS of r - x (m).
    pub rms_tracking_error_m: f64,
    /// Largest |u| (N).
    pub max_abs_u_n: f64,
    /// Fraction of samples at the amplifier's force limit.
    pub saturated_fraction: f64,
    /// End-stop impacts (simulated runs).
    pub stop_hits: u32,
}

pub fn compute(
    rec: &Recording,
    configuration: Configuration,
    force_limit_n: f64,
    stop_hits: u32,
) -> Metrics {
    let n = rec.len();
    let eq = configuration.theta_equilibrium();
    let (from, eq) = match configuration {
        Configuration::SwingUp => (n - n / 4, std::f64::consts::PI),
        _ => (0, eq),
    };
    let angle = rec.theta[from.min(n)..]
        .iter()
        .map(|th| rt_loop::controller::wrap_pi(th - eq).abs())
        .fold(0.0, f64::max);
    let err2: f64 = match &rec.r {
        Some(r) => r.iter().zip(&rec.x).map(|(r, x)| (r - x) * (r - x)).sum(),
        None => rec.x.iter().map(|x| x * x).sum(),
    };
    let sat = rec
        .u
        .iter()
        .filter(|u| u.abs() >= force_limit_n * (1.0 - 1e-6))
        .count();
    Metrics {
        samples: n,
        duration_s: rec.duration(),
        max_abs_x_m: rec.x.iter().fold(0.0, |a, x| a.max(x.abs())),
        max_abs_angle_rad: angle,
        rms_tracking_error_m: if n > 0 { (err2 / n as f64).sqrt() } else { 0.0 },
        max_abs_u_n: rec.u.iter().fold(0.0, |a, u| a.max(u.abs())),
        saturated_fraction: if n > 0 { sat as f64 / n as f64 } else { 0.0 },
        stop_hits,
    }
}

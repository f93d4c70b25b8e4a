//! Before a controller touches hardware it is simulated on the rig's model with the
//! rig's supervisor limits; a run that leaves the soft limit, falls, diverges or is
//! unstable on the linear model is refused, with the simulated run attached.

use super::design::Designed;
use super::experiment;
use super::submission::{Submission, FALL_LIMIT_RAD};
use crate::lab::error::{ApiError, ApiResult};
use ::http::StatusCode;
use grading::limits::SOFT_LIMIT_M;
use rt_loop::sim::{simulate, StopReason};
use rt_loop::RigParams;
use serde_json::json;

/// Initial tilt of the rod in the precheck (rad): about 3 counts of the 4096-count encoder.
pub const PRECHECK_TILT_RAD: f64 = 0.005;

/// Simulate the job on `params` (the rig `rig`'s model); Err if it must be refused.
pub async fn check(
    rig: &str,
    params: &RigParams,
    sub: &Submission,
    designed: &Designed,
) -> ApiResult<()> {
    let mut exp = experiment::build(
        params,
        sub.configuration,
        designed.k,
        sub.reference.clone(),
        sub.duration_s,
    );
    // A rig never starts exactly at its equilibrium: tilt the rod a few encoder
    // counts so that an unstable loop shows itself in the run.
    exp.theta0 += PRECHECK_TILT_RAD;
    let res = tokio::task::spawn_blocking(move || simulate(&exp))
        .await
        .map_err(ApiError::internal)?;
    let unstable = designed
        .closed_loop_poles
        .as_ref()
        // Above rounding: an unused integrator (ki = 0) sits at 0 exactly.
        .and_then(|p| p.iter().find(|p| p.re > 1e-6).copied());
    let reason = match (res.stopped, unstable) {
        (Some((t, StopReason::SoftLimit)), _) => {
            format!("on {rig}'s model the cart leaves the soft limit (|x| > {SOFT_LIMIT_M} m) at t = {t:.2} s")
        }
        (Some((t, StopReason::PendulumFell)), _) => {
            format!("on {rig}'s model the pendulum falls (more than {FALL_LIMIT_RAD} rad from upright) at t = {t:.2} s")
        }
        (Some((t, StopReason::Diverged)), _) => {
            format!("on {rig}'s model the closed loop diverges at t = {t:.2} s")
        }
        (None, Some(p)) => format!(
            "the closed loop is unstable on {rig}'s linear model (eigenvalue {:.3}{:+.3}i)",
            p.re, p.im
        ),
        (None, None) => return Ok(()),
    };
    let metrics = super::metrics::compute(
        &res.recording,
        sub.configuration,
        params.force_limit_n,
        res.stop_hits,
    );
    let stopped = res
        .stopped
        .map(|(t, reason)| json!({"t": t, "reason": reason}));
    let mut extra = serde_json::Map::new();
    extra.insert(
        "simulation".into(),
        json!({"stopped": stopped, "metrics": metrics, "frames": super::frames::columns(&res.recording)}),
    );
    let mut e = ApiError::new(
        StatusCode::UNPROCESSABLE_ENTITY,
        "refused_by_precheck",
        reason,
    )
    .with_field("controller");
    e.extra = Some(extra);
    Err(e)
}

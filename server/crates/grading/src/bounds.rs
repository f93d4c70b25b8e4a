//! Physical bounds of the numbers a job, an assignment or a slot may hold
//! (docs/api.md, "Bounds"). Finite is not enough: a 1e308 N push overflows the
//! plant's state to infinity and the recording to NaN, a 1e-300 s period asks
//! for 1e296 reversals per control period, a 5e-324 s run has no sample. Each bound
//! is a property of the rig (seed paper, table I and section II) or of the 2 kHz
//! loop, with a margin; out of them the API answers 422 naming the field.

use rt_loop::reference::Reference;
use rt_loop::sim::Disturbance;

/// The control period (s): the loop runs at 2 kHz (seed paper, section V).
pub const CONTROL_PERIOD_S: f64 = 0.0005;
/// The shortest run (s): 200 control periods, the least that holds a step response
/// of the rig's fastest closed-loop poles (tens of rad/s) and the 15 ms velocity
/// estimator's window many times over.
pub const MIN_RUN_S: f64 = 0.1;
/// Largest push a force pulse may give the cart (N): the actuator saturates at
/// +-15 N (eq. 18-20); a hand's push on the 30 cm slide stays within a few times that.
pub const MAX_PULSE_FORCE_N: f64 = 50.0;
/// Largest torque a tap may give the rod (N m): a 50 N push at the rod's 0.3 m
/// length, more than enough to knock the pendulum over.
pub const MAX_TAP_TORQUE_NM: f64 = 15.0;
/// Shortest disturbance (s): one control period (the loop cannot resolve less).
pub const MIN_DISTURBANCE_S: f64 = CONTROL_PERIOD_S;
/// Shortest reference period (s): 20 control periods, a 100 Hz wave, far above the
/// cart's bandwidth yet still sampled.
pub const MIN_PERIOD_S: f64 = 20.0 * CONTROL_PERIOD_S;
/// Longest reference period (s): an hour (a slower wave is a step within a run).
pub const MAX_PERIOD_S: f64 = 3600.0;
/// Largest state-feedback gain magnitude (SI, N per m, N per rad, ...): the paper's
/// gains are below 200 (section IV); 1e5 lets the force saturate from a 0.15 mm
/// error, and keeps `K x` finite for every state the supervisor allows.
pub const MAX_GAIN: f64 = 1e5;

/// Largest angle band or limit (rad): half a turn, beyond which an angle from
/// upright or from rest means nothing more.
pub const MAX_ANGLE_RAD: f64 = std::f64::consts::PI;
/// Largest force tolerance (N): the actuator saturates at 15 N (eq. 18-20).
pub const MAX_FORCE_N: f64 = 15.0;
/// Largest weight of one grading criterion: weights are relative, and 1000 to 1
/// covers any rubric while a sum of them stays far from overflowing.
pub const MAX_WEIGHT: f64 = 1000.0;

/// A bound broken: (field below the input's root, reason).
pub type Broken = (String, String);

fn within(field: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<(), Broken> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err((
            field.to_string(),
            format!("must be within [{lo}, {hi}] {unit}"),
        ))
    }
}

/// A positive number at most `hi` (a band, a limit, a tolerance).
pub fn positive_at_most(field: &str, v: f64, hi: f64, unit: &str) -> Result<(), Broken> {
    if v.is_finite() && v > 0.0 && v <= hi {
        Ok(())
    } else {
        Err((
            field.to_string(),
            format!("must be within (0, {hi}] {unit}"),
        ))
    }
}

/// A run's duration, `max_s` being the caller's longest.
pub fn run_duration(duration_s: f64, max_s: f64) -> Result<(), Broken> {
    within("duration_s", duration_s, MIN_RUN_S, max_s, "s")
}

/// A disturbance of a run of `run_s` (its start is checked by `Disturbance::check`).
pub fn disturbance(d: &Disturbance, run_s: f64) -> Result<(), Broken> {
    let (dur, amount, field, max, unit) = match *d {
        Disturbance::ForcePulse {
            duration_s,
            force_n,
            ..
        } => (duration_s, force_n, "force_n", MAX_PULSE_FORCE_N, "N"),
        Disturbance::RodTap {
            duration_s,
            torque_nm,
            ..
        } => (duration_s, torque_nm, "torque_nm", MAX_TAP_TORQUE_NM, "N m"),
    };
    within("duration_s", dur, MIN_DISTURBANCE_S, run_s, "s")?;
    within(field, amount, -max, max, unit)
}

/// A reference's times (its amplitudes are bound by the soft limit elsewhere).
pub fn reference(r: &Reference, max_run_s: f64) -> Result<(), Broken> {
    match *r {
        Reference::Square { period, .. } | Reference::Sine { period, .. } => {
            within("period", period, MIN_PERIOD_S, MAX_PERIOD_S, "s")
        }
        Reference::Step { at, .. } => within("at", at, 0.0, max_run_s, "s"),
        Reference::Samples { dt, .. } => within("dt", dt, CONTROL_PERIOD_S, max_run_s, "s"),
        Reference::Zero => Ok(()),
    }
}

/// State-feedback gains `[k1, k2, k3, k4, ki]`.
pub fn gains(k: &[f64]) -> Result<(), Broken> {
    for (i, g) in k.iter().enumerate() {
        within(&format!("[{i}]"), *g, -MAX_GAIN, MAX_GAIN, "(SI)")?;
    }
    Ok(())
}

/// The run time (s) of a recording's first row holding NaN or an infinity, if any:
/// such a row is never stored and never diagnosed.
pub fn first_non_finite(rec: &rt_loop::recording::Recording) -> Option<f64> {
    let mut cols: Vec<&[f64]> = vec![&rec.t, &rec.x, &rec.theta, &rec.u];
    cols.extend(rec.r.as_deref());
    cols.extend(rec.xd.as_deref());
    cols.extend(rec.thd.as_deref());
    cols.extend(rec.extra.iter().map(|(_, v)| v.as_slice()));
    let row = cols
        .iter()
        .filter_map(|c| c.iter().position(|v| !v.is_finite()))
        .min()?;
    Some(
        rec.t
            .get(row)
            .copied()
            .filter(|t| t.is_finite())
            .unwrap_or(f64::NAN),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_issue_values_are_refused() {
        let push = |f: f64, d: f64| Disturbance::ForcePulse {
            at: 1.0,
            duration_s: d,
            force_n: f,
        };
        assert_eq!(
            disturbance(&push(1e308, 0.1), 10.0).unwrap_err().0,
            "force_n"
        );
        assert_eq!(
            disturbance(&push(5.0, 1e308), 10.0).unwrap_err().0,
            "duration_s"
        );
        assert!(disturbance(&push(8.0, 0.1), 10.0).is_ok());
        let sq = Reference::Square {
            amplitude: 0.05,
            period: 1e-300,
        };
        assert_eq!(reference(&sq, 60.0).unwrap_err().0, "period");
        assert_eq!(run_duration(5e-324, 60.0).unwrap_err().0, "duration_s");
        assert!(run_duration(3.0, 60.0).is_ok());
        assert_eq!(gains(&[1.0, 1e300, 0.0]).unwrap_err().0, "[1]");
    }
}

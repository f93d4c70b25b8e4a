//! A job submission (`POST /api/jobs`): its shape, and every validation rule, each
//! failure naming the field and the reason (docs/api.md, "POST /api/jobs").

use crate::lab::error::{ApiError, ApiResult};
use grading::bounds;
use grading::limits::SOFT_LIMIT_M;
use rt_loop::reference::Reference;
use rt_loop::sim::Disturbance;
use rt_loop::Configuration;
use serde::{Deserialize, Serialize};
use serde_json::Value;

pub use crate::lab::limits::{FALL_LIMIT_RAD, MAX_DURATION_S};

/// Fastest closed-loop pole accepted (rad/s), well under the 2 kHz loop's Nyquist
/// rate (6283 rad/s).
pub const MAX_POLE_RAD_S: f64 = 1000.0;
/// Range of the LQR weights accepted: beyond it the Riccati problem is numerically
/// meaningless at double precision.
pub const MAX_LQR_WEIGHT: f64 = 1e8;

/// Shortest sample spacing of a sampled reference: the control period (s).
pub const MIN_SAMPLE_DT_S: f64 = 0.0005;

/// How the student gives the controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ControllerInput {
    /// `[k1, k2, k3, k4, ki]`.
    Gains(Vec<f64>),
    /// Desired closed-loop poles `[re, im]` (rad/s).
    Poles(Vec<[f64; 2]>),
    /// LQR weights.
    Lqr(LqrInput),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LqrInput {
    /// Diagonal (5 numbers) or full 5x5 (5 rows of 5).
    #[schema(value_type = Object)]
    pub q: Value,
    pub r: f64,
}

/// Where a job runs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    Virtual,
    Rig(String),
}

impl Target {
    pub fn name(&self) -> &str {
        match self {
            Target::Virtual => "virtual",
            Target::Rig(n) => n,
        }
    }
}

/// A submission that passed every check (the controller is not designed yet).
#[derive(Debug, Clone)]
pub struct Submission {
    pub target: Target,
    pub configuration: Configuration,
    pub controller: ControllerInput,
    pub reference: Reference,
    pub duration_s: f64,
    /// Disturbances the simulator applies (virtual target only).
    pub disturbances: Vec<Disturbance>,
    /// The body as given, canonical (sorted keys), for storage and idempotency.
    pub canonical: Value,
}

const TOP_KEYS: [&str; 6] = [
    "target",
    "configuration",
    "controller",
    "reference",
    "duration_s",
    "disturbances",
];

/// Parse and check a body. `rigs` are the known rig names.
pub fn parse(body: &[u8], rigs: &[String]) -> ApiResult<Submission> {
    let v: Value = serde_json::from_slice(body)
        .map_err(|e| ApiError::bad_request(None, format!("the body is not JSON: {e}")))?;
    let obj = v
        .as_object()
        .ok_or_else(|| ApiError::bad_request(None, "the body must be a JSON object"))?;
    if let Some(k) = obj.keys().find(|k| !TOP_KEYS.contains(&k.as_str())) {
        return Err(ApiError::bad_request(
            Some(k.clone()),
            format!("unknown key `{k}`"),
        ));
    }
    let field = |name: &str| {
        obj.get(name)
            .ok_or_else(|| ApiError::validation(name, "is required"))
    };

    let target = match field("target")?.as_str() {
        Some("virtual") => Target::Virtual,
        Some(name) if rigs.iter().any(|r| r == name) => Target::Rig(name.to_string()),
        Some(name) => {
            return Err(ApiError::validation(
                "target",
                format!("unknown target `{name}` (virtual, {})", rigs.join(", ")),
            ))
        }
        None => return Err(ApiError::validation("target", "must be a string")),
    };
    let configuration: Configuration = field("configuration")?
        .as_str()
        .ok_or_else(|| ApiError::validation("configuration", "must be a string"))?
        .parse()
        .map_err(|e: rt_loop::configuration::UnknownConfiguration| {
            ApiError::validation("configuration", e.to_string())
        })?;
    let controller = parse_controller(field("controller")?, configuration)?;
    let duration_s = field("duration_s")?
        .as_f64()
        .ok_or_else(|| ApiError::validation("duration_s", "must be a number"))?;
    bounds::run_duration(duration_s, MAX_DURATION_S)
        .map_err(|(f, r)| ApiError::validation(f, r))?;
    let reference = parse_reference(field("reference")?)?;
    let disturbances = match obj.get("disturbances") {
        None | Some(Value::Null) => Vec::new(),
        Some(d) => parse_disturbances(d, duration_s, &target)?,
    };
    Ok(Submission {
        target,
        configuration,
        controller,
        reference,
        duration_s,
        disturbances,
        canonical: v,
    })
}

/// `[{"kind": "force_pulse", "at": 3, "duration_s": 0.05, "force_n": 5}, ...]` or
/// `{"kind": "rod_tap", "at", "duration_s", "torque_nm"}`: applied by the simulator,
/// so only on the virtual target (the rigs have no actuator for them).
pub fn parse_disturbances(
    v: &Value,
    duration_s: f64,
    target: &Target,
) -> ApiResult<Vec<Disturbance>> {
    let arr = v
        .as_array()
        .ok_or_else(|| ApiError::validation("disturbances", "must be an array"))?;
    if !arr.is_empty() && *target != Target::Virtual {
        return Err(ApiError::validation(
            "disturbances",
            "only the virtual target can apply disturbances (the rigs have no actuator for them)",
        ));
    }
    if arr.len() > 16 {
        return Err(ApiError::validation("disturbances", "at most 16"));
    }
    arr.iter()
        .enumerate()
        .map(|(i, d)| {
            let d: Disturbance = serde_json::from_value(d.clone()).map_err(|e| {
                ApiError::validation(
                    format!("disturbances[{i}]"),
                    format!("{e} (kinds: force_pulse with at, duration_s, force_n; rod_tap with at, duration_s, torque_nm)"),
                )
            })?;
            d.check(duration_s)
                .map_err(|(f, r)| (f.to_string(), r.to_string()))
                .and_then(|()| bounds::disturbance(&d, duration_s))
                .map_err(|(f, r)| ApiError::validation(format!("disturbances[{i}].{f}"), r))?;
            Ok(d)
        })
        .collect()
}

fn finite_numbers(field: &str, v: &Value) -> ApiResult<Vec<f64>> {
    let arr = v
        .as_array()
        .ok_or_else(|| ApiError::validation(field, "must be an array of numbers"))?;
    arr.iter()
        .enumerate()
        .map(|(i, x)| {
            x.as_f64().filter(|x| x.is_finite()).ok_or_else(|| {
                ApiError::validation(format!("{field}[{i}]"), "must be a finite number")
            })
        })
        .collect()
}

fn parse_controller(v: &Value, configuration: Configuration) -> ApiResult<ControllerInput> {
    let obj = v.as_object().filter(|o| o.len() == 1).ok_or_else(|| {
        ApiError::validation(
            "controller",
            "must be exactly one of {\"gains\"}, {\"poles\"}, {\"lqr\"}",
        )
    })?;
    let (kind, body) = obj
        .iter()
        .next()
        .ok_or_else(|| ApiError::validation("controller", "is empty"))?;
    let c = match kind.as_str() {
        "gains" => {
            let k = finite_numbers("controller.gains", body)?;
            if k.len() != 5 {
                return Err(ApiError::validation(
                    "controller.gains",
                    format!("must hold 5 gains [k1, k2, k3, k4, ki], not {}", k.len()),
                ));
            }
            bounds::gains(&k)
                .map_err(|(f, r)| ApiError::validation(format!("controller.gains{f}"), r))?;
            if configuration == Configuration::CartOnly && (k[2] != 0.0 || k[3] != 0.0) {
                return Err(ApiError::validation(
                    "controller.gains",
                    "cart_only has no rod: the angle gains k3, k4 must be 0",
                ));
            }
            ControllerInput::Gains(k)
        }
        "poles" => ControllerInput::Poles(parse_poles(body)?),
        "lqr" => ControllerInput::Lqr(parse_lqr(body)?),
        other => {
            return Err(ApiError::validation(
                "controller",
                format!("unknown controller kind `{other}` (gains, poles, lqr)"),
            ))
        }
    };
    Ok(c)
}

fn parse_poles(v: &Value) -> ApiResult<Vec<[f64; 2]>> {
    const F: &str = "controller.poles";
    let arr = v
        .as_array()
        .ok_or_else(|| ApiError::validation(F, "must be an array of [re, im] pairs"))?;
    if arr.len() != 5 {
        return Err(ApiError::validation(
            F,
            format!("must hold 5 poles, not {}", arr.len()),
        ));
    }
    let mut poles = Vec::with_capacity(5);
    for (i, p) in arr.iter().enumerate() {
        let f = format!("{F}[{i}]");
        let xs = finite_numbers(&f, p)?;
        if xs.len() != 2 {
            return Err(ApiError::validation(f, "must be a pair [re, im]"));
        }
        if xs[0].hypot(xs[1]) > MAX_POLE_RAD_S {
            return Err(ApiError::validation(
                f,
                format!("|pole| must be at most {MAX_POLE_RAD_S} rad/s: the 2 kHz loop cannot realise faster dynamics"),
            ));
        }
        poles.push([xs[0], xs[1]]);
    }
    // Closed under conjugation: every complex pole has its mirror image.
    for (i, p) in poles.iter().enumerate() {
        if p[1] != 0.0 {
            let mate = poles.iter().any(|q| {
                (q[0] - p[0]).abs() <= 1e-9 * p[0].abs().max(1.0)
                    && (q[1] + p[1]).abs() <= 1e-9 * p[1].abs().max(1.0)
            });
            if !mate {
                return Err(ApiError::validation(
                    format!("{F}[{i}]"),
                    format!("the pole {}{:+}i has no conjugate: the set must be closed under conjugation", p[0], p[1]),
                ));
            }
        }
    }
    Ok(poles)
}

fn parse_lqr(v: &Value) -> ApiResult<LqrInput> {
    let obj = v.as_object().ok_or_else(|| {
        ApiError::validation("controller.lqr", "must be an object {\"q\", \"r\"}")
    })?;
    if let Some(k) = obj.keys().find(|k| *k != "q" && *k != "r") {
        return Err(ApiError::bad_request(
            Some(format!("controller.lqr.{k}")),
            format!("unknown key `{k}`"),
        ));
    }
    let q = obj
        .get("q")
        .ok_or_else(|| ApiError::validation("controller.lqr.q", "is required"))?;
    q_matrix(q)?;
    let r = obj
        .get("r")
        .ok_or_else(|| ApiError::validation("controller.lqr.r", "is required"))?
        .as_f64()
        .filter(|r| r.is_finite() && *r > 0.0)
        .ok_or_else(|| ApiError::validation("controller.lqr.r", "must be a finite number > 0"))?;
    if !(1.0 / MAX_LQR_WEIGHT..=MAX_LQR_WEIGHT).contains(&r) {
        return Err(ApiError::validation(
            "controller.lqr.r",
            format!("must be within 1e-8 .. {MAX_LQR_WEIGHT:e}"),
        ));
    }
    Ok(LqrInput { q: q.clone(), r })
}

/// Q as a full 5x5 matrix (row major), checked: finite, symmetric, PSD.
pub fn q_matrix(q: &Value) -> ApiResult<[[f64; 5]; 5]> {
    const F: &str = "controller.lqr.q";
    let arr = q
        .as_array()
        .ok_or_else(|| ApiError::validation(F, "must be 5 numbers or 5 rows of 5"))?;
    let mut m = [[0.0; 5]; 5];
    if arr.iter().all(|x| x.is_number()) {
        let d = finite_numbers(F, q)?;
        if d.len() != 5 {
            return Err(ApiError::validation(
                F,
                format!("a diagonal Q holds 5 numbers, not {}", d.len()),
            ));
        }
        for (i, di) in d.iter().enumerate() {
            m[i][i] = *di;
        }
    } else {
        if arr.len() != 5 {
            return Err(ApiError::validation(
                F,
                format!("a full Q has 5 rows, not {}", arr.len()),
            ));
        }
        for (i, row) in arr.iter().enumerate() {
            let r = finite_numbers(&format!("{F}[{i}]"), row)?;
            if r.len() != 5 {
                return Err(ApiError::validation(
                    format!("{F}[{i}]"),
                    "each row holds 5 numbers",
                ));
            }
            m[i].copy_from_slice(&r);
        }
    }
    let scale = m
        .iter()
        .flatten()
        .fold(0.0f64, |a, v| a.max(v.abs()))
        .max(1e-300);
    for (i, row) in m.iter().enumerate() {
        for (j, mij) in row.iter().enumerate().take(i) {
            if (mij - m[j][i]).abs() > 1e-9 * scale {
                return Err(ApiError::validation(
                    F,
                    format!("must be symmetric: Q[{i}][{j}] != Q[{j}][{i}]"),
                ));
            }
        }
    }
    let eig = nalgebra::Matrix5::from_fn(|i, j| m[i][j]).symmetric_eigenvalues();
    if eig.iter().any(|&e| e < -1e-9 * scale) {
        return Err(ApiError::validation(
            F,
            "must be positive semi-definite (it has a negative eigenvalue)",
        ));
    }
    Ok(m)
}

fn parse_reference(v: &Value) -> ApiResult<Reference> {
    let obj = v
        .as_object()
        .ok_or_else(|| ApiError::validation("reference", "must be an object with a `kind`"))?;
    let kind = obj.get("kind").and_then(Value::as_str).ok_or_else(|| {
        ApiError::validation(
            "reference.kind",
            "is required (zero, step, square, sine, samples)",
        )
    })?;
    let allowed: &[&str] = match kind {
        "zero" => &[],
        "step" => &["amplitude", "at"],
        "square" | "sine" => &["amplitude", "period"],
        "samples" => &["dt", "values"],
        other => {
            return Err(ApiError::validation(
                "reference.kind",
                format!("unknown kind `{other}` (zero, step, square, sine, samples)"),
            ))
        }
    };
    for k in obj.keys().filter(|k| *k != "kind") {
        if !allowed.contains(&k.as_str()) {
            return Err(ApiError::bad_request(
                Some(format!("reference.{k}")),
                format!("unknown key `{k}` for a {kind} reference"),
            ));
        }
    }
    for k in allowed {
        if *k != "at" && !obj.contains_key(*k) {
            return Err(ApiError::validation(
                format!("reference.{k}"),
                "is required",
            ));
        }
        if *k != "values" {
            if let Some(x) = obj.get(*k) {
                if x.as_f64().is_none() {
                    return Err(ApiError::validation(
                        format!("reference.{k}"),
                        "must be a number",
                    ));
                }
            }
        }
    }
    if kind == "samples" {
        finite_numbers("reference.values", &obj["values"])?;
    }
    let r: Reference = serde_json::from_value(v.clone())
        .map_err(|e| ApiError::validation("reference", e.to_string()))?;
    r.validate()
        .and_then(|()| bounds::reference(&r, MAX_DURATION_S))
        .map_err(|(f, why)| ApiError::validation(format!("reference.{f}"), why))?;
    match &r {
        Reference::Step { amplitude, .. }
        | Reference::Square { amplitude, .. }
        | Reference::Sine { amplitude, .. }
            if amplitude.abs() > SOFT_LIMIT_M =>
        {
            return Err(ApiError::validation(
                "reference.amplitude",
                format!("|amplitude| must be at most the soft limit {SOFT_LIMIT_M} m"),
            ))
        }
        Reference::Samples { dt, values } => {
            if *dt < MIN_SAMPLE_DT_S {
                return Err(ApiError::validation(
                    "reference.dt",
                    format!("must be at least the control period {MIN_SAMPLE_DT_S} s"),
                ));
            }
            if (values.len() - 1) as f64 * dt > MAX_DURATION_S + 1e-9 {
                return Err(ApiError::validation(
                    "reference.values",
                    format!("at most {MAX_DURATION_S} s of samples"),
                ));
            }
            if let Some(i) = values.iter().position(|v| v.abs() > SOFT_LIMIT_M) {
                return Err(ApiError::validation(
                    format!("reference.values[{i}]"),
                    format!("must be within the soft limit +-{SOFT_LIMIT_M} m"),
                ));
            }
        }
        _ => {}
    }
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field_of(body: &str) -> String {
        let e = parse(body.as_bytes(), &["sim-1".into()]).unwrap_err();
        e.field.unwrap_or_default()
    }

    #[test]
    fn the_issue_example_parses() {
        let s = parse(
            br#"{"target": "virtual", "configuration": "inverted", "controller": {"lqr": {"q": [200, 0, 500, 0, 1300], "r": 0.35}}, "reference": {"kind": "square", "amplitude": 0.03, "period": 10}, "duration_s": 10}"#,
            &[],
        )
        .unwrap();
        assert_eq!(s.target, Target::Virtual);
        assert_eq!(s.configuration, Configuration::Inverted);
        assert!(matches!(s.controller, ControllerInput::Lqr(_)));
    }

    #[test]
    fn bad_fields_are_named() {
        let ok = r#""target": "virtual", "configuration": "gantry", "controller": {"gains": [1,2,3,4,5]}, "duration_s": 5"#;
        assert_eq!(
            field_of(&format!(
                r#"{{{ok}, "reference": {{"kind": "square", "amplitude": 0.01, "period": 0}}}}"#
            )),
            "reference.period"
        );
        assert_eq!(
            field_of(&format!(r#"{{{ok}, "reference": {{"kind": "wobble"}}}}"#)),
            "reference.kind"
        );
        assert_eq!(
            field_of(&format!(
                r#"{{{ok}, "reference": {{"kind": "samples", "dt": 0.01, "values": [0, 0.5]}}}}"#
            )),
            "reference.values[1]"
        );
        assert_eq!(
            field_of(
                r#"{"target": "virtual", "configuration": "gantry", "controller": {"lqr": {"q": [1, -2, 0, 0, 0], "r": 1}}, "reference": {"kind": "zero"}, "duration_s": 5}"#
            ),
            "controller.lqr.q"
        );
        assert_eq!(
            field_of(
                r#"{"target": "virtual", "configuration": "gantry", "controller": {"poles": [[-1, 1], [-2, 0], [-3, 0], [-4, 0], [-5, 0]]}, "reference": {"kind": "zero"}, "duration_s": 5}"#
            ),
            "controller.poles[0]"
        );
    }
}

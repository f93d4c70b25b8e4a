//! An assignment: the experiment every submission runs (configuration, reference,
//! optional disturbance, duration, where), the rules (deadline, attempts) and the
//! criteria it is graded by. Read from TOML (the CLI) or JSON (the API), then
//! validated; every error names the field.

use crate::bounds;
use crate::limits::{FALL_LIMIT_RAD, MAX_DURATION_S, SOFT_LIMIT_M};
use crate::metrics::{MetricName, MetricSettings};
use rt_loop::configuration::Configuration;
use rt_loop::recording::ControllerSpec;
use rt_loop::reference::Reference;
use rt_loop::sim::{Disturbance, Experiment};
use rt_loop::RigParams;
use serde::{Deserialize, Serialize};
use time::OffsetDateTime;

/// Where submissions run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunsOn {
    #[default]
    Virtual,
    Rig,
    /// On the virtual model first; on the rig only if that run is safe.
    VirtualThenRig,
}

/// The virtual supervisor's limits for graded runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SupervisorLimits {
    /// Stop when `|x|` exceeds this (m); default 0.13 m, the lab's soft limit
    /// (2 cm inside the end stops of the 30 cm track).
    pub soft_limit_m: f64,
    /// Stop when the upright rod leaves `|phi| <= fall_limit_rad` (inverted only).
    pub fall_limit_rad: f64,
}

impl Default for SupervisorLimits {
    fn default() -> Self {
        Self {
            soft_limit_m: SOFT_LIMIT_M,
            fall_limit_rad: FALL_LIMIT_RAD,
        }
    }
}

/// How a criterion turns a metric value into a score in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rule {
    /// 1 if `value <= limit`, else 0.
    AtMost(f64),
    /// 1 if `value >= limit`, else 0.
    AtLeast(f64),
    /// Yes/no metrics: 1 if the value is this.
    Equals(bool),
    /// 1 at `full` or better, 0 at `zero` or worse, linear between. "Better" is
    /// the direction from `zero` to `full` (lower is better when `full < zero`).
    Band { full: f64, zero: f64 },
}

/// One criterion: a metric, its rule, and its weight in the total.
/// Exactly one of `at_most`, `at_least`, `equals` or the pair `full`/`zero` is given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Criterion {
    pub metric: MetricName,
    #[serde(default = "one")]
    pub weight: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at_most: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at_least: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub equals: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub full: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zero: Option<f64>,
}

fn one() -> f64 {
    1.0
}

impl Criterion {
    /// The rule, or why the fields do not make one (field name relative to the criterion).
    pub fn rule(&self) -> Result<Rule, (String, String)> {
        let given = [
            self.at_most.is_some(),
            self.at_least.is_some(),
            self.equals.is_some(),
            self.full.is_some() || self.zero.is_some(),
        ]
        .iter()
        .filter(|b| **b)
        .count();
        if given != 1 {
            return Err((
                "at_most".into(),
                "give exactly one rule: at_most, at_least, equals, or full and zero".into(),
            ));
        }
        let fin = |name: &str, v: f64| {
            if v.is_finite() {
                Ok(v)
            } else {
                Err((name.to_string(), "must be a finite number".to_string()))
            }
        };
        if let Some(v) = self.at_most {
            return Ok(Rule::AtMost(fin("at_most", v)?));
        }
        if let Some(v) = self.at_least {
            return Ok(Rule::AtLeast(fin("at_least", v)?));
        }
        if let Some(b) = self.equals {
            return Ok(Rule::Equals(b));
        }
        let full = fin(
            "full",
            self.full
                .ok_or(("full".into(), "a band needs `full` and `zero`".into()))?,
        )?;
        let zero = fin(
            "zero",
            self.zero
                .ok_or(("zero".into(), "a band needs `full` and `zero`".into()))?,
        )?;
        if full == zero {
            return Err(("zero".into(), "must differ from `full`".into()));
        }
        Ok(Rule::Band { full, zero })
    }
}

/// An assignment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Assignment {
    pub title: String,
    #[serde(default)]
    pub description: String,
    pub configuration: Configuration,
    #[serde(default = "zero_reference")]
    pub reference: Reference,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disturbance: Option<Disturbance>,
    pub duration_s: f64,
    #[serde(default)]
    pub runs_on: RunsOn,
    /// RFC 3339 (`2026-12-20T23:59:00Z`); attempts after it are refused.
    #[serde(
        default,
        with = "time::serde::rfc3339::option",
        skip_serializing_if = "Option::is_none"
    )]
    pub deadline: Option<OffsetDateTime>,
    /// Most attempts a student may make; none = unlimited.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_attempts: Option<u32>,
    #[serde(default)]
    pub metrics: MetricSettings,
    #[serde(default)]
    pub supervisor: SupervisorLimits,
    pub criteria: Vec<Criterion>,
}

fn zero_reference() -> Reference {
    Reference::Zero
}

/// A bad assignment: the field (dotted path) and the reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct AssignmentError {
    pub field: String,
    pub reason: String,
}

impl AssignmentError {
    fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

impl Assignment {
    /// Parse and validate a TOML assignment. TOML dates (unquoted) are accepted
    /// for `deadline` as well as RFC 3339 strings.
    pub fn from_toml(text: &str) -> Result<Self, AssignmentError> {
        let v: toml::Value = toml::from_str(text)
            .map_err(|e| AssignmentError::new("toml", e.message().to_string()))?;
        Self::from_value(toml_to_json(v))
    }

    /// Parse and validate a JSON assignment.
    pub fn from_json(text: &str) -> Result<Self, AssignmentError> {
        let v: serde_json::Value =
            serde_json::from_str(text).map_err(|e| AssignmentError::new("json", e.to_string()))?;
        Self::from_value(v)
    }

    /// Deserialize a JSON value (errors carry the path of the bad field) and validate.
    pub fn from_value(v: serde_json::Value) -> Result<Self, AssignmentError> {
        let a: Assignment = serde_path_to_error::deserialize(v).map_err(|e| {
            let path = e.path().to_string();
            AssignmentError::new(
                if path == "." {
                    "assignment".into()
                } else {
                    path
                },
                e.inner().to_string(),
            )
        })?;
        a.validate()?;
        Ok(a)
    }

    /// Read a TOML (or, by extension `.json`, JSON) assignment file.
    pub fn load(path: &std::path::Path) -> Result<Self, AssignmentError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| AssignmentError::new("file", format!("{}: {e}", path.display())))?;
        if path.extension().is_some_and(|e| e == "json") {
            Self::from_json(&text)
        } else {
            Self::from_toml(&text)
        }
    }

    /// Check every number and that each criterion can be measured in this experiment.
    pub fn validate(&self) -> Result<(), AssignmentError> {
        let e = |f: &str, r: &str| AssignmentError::new(f, r);
        if self.title.trim().is_empty() {
            return Err(e("title", "must not be empty"));
        }
        if self.configuration == Configuration::CartOnly {
            return Err(e(
                "configuration",
                "assignments are gantry, inverted or swing_up",
            ));
        }
        bounds::run_duration(self.duration_s, MAX_DURATION_S)
            .map_err(|(f, r)| AssignmentError::new(f, r))?;
        self.reference
            .validate()
            .and_then(|()| bounds::reference(&self.reference, MAX_DURATION_S))
            .map_err(|(f, r)| AssignmentError::new(format!("reference.{f}"), r))?;
        let peak = self.reference.peak(self.duration_s);
        if peak >= self.supervisor.soft_limit_m {
            let field = match self.reference {
                Reference::Samples { .. } => "reference.values",
                _ => "reference.amplitude",
            };
            return Err(e(
                field,
                &format!(
                    "the reference reaches {peak} m, beyond the soft limit {} m",
                    self.supervisor.soft_limit_m
                ),
            ));
        }
        if let Some(d) = &self.disturbance {
            validate_disturbance(d, self.duration_s)?;
        }
        if self.max_attempts == Some(0) {
            return Err(e("max_attempts", "must be at least 1"));
        }
        self.validate_metrics()?;
        self.validate_supervisor()?;
        self.validate_criteria()
    }

    fn validate_metrics(&self) -> Result<(), AssignmentError> {
        let m = &self.metrics;
        let e = |f: &str, r: &str| AssignmentError::new(f, r);
        if !(m.settling_band > 0.0 && m.settling_band < 1.0) {
            return Err(e(
                "metrics.settling_band",
                "must be a fraction in (0, 1), e.g. 0.02 for 2 %",
            ));
        }
        if !(m.min_step_window_s.is_finite()
            && (0.0..=MAX_DURATION_S).contains(&m.min_step_window_s))
        {
            return Err(e(
                "metrics.min_step_window_s",
                &format!("must be within [0, {MAX_DURATION_S}] s"),
            ));
        }
        let broken = |(f, r): bounds::Broken| AssignmentError::new(f, r);
        for (name, v) in [
            ("metrics.recovery_band_rad", m.recovery_band_rad),
            ("metrics.upright_band_rad", m.upright_band_rad),
            ("metrics.balance_band_rad", m.balance_band_rad),
        ] {
            bounds::positive_at_most(name, v, bounds::MAX_ANGLE_RAD, "rad").map_err(broken)?;
        }
        bounds::positive_at_most(
            "metrics.saturation_tolerance_n",
            m.saturation_tolerance_n,
            bounds::MAX_FORCE_N,
            "N",
        )
        .map_err(broken)?;
        if let Some(b) = m.recovery_band_m {
            bounds::positive_at_most("metrics.recovery_band_m", b, SOFT_LIMIT_M, "m")
                .map_err(broken)?;
        }
        let w = m.lqr().map_err(|r| e("metrics.lqr_q", &r.to_string()))?;
        if let Some(w) = w {
            if !(w.r.is_finite() && w.r > 0.0) {
                return Err(e("metrics.lqr_r", "must be positive"));
            }
            for i in 0..5 {
                for j in 0..5 {
                    if !w.q[i][j].is_finite()
                        || (i == j && w.q[i][j] < 0.0)
                        || w.q[i][j] != w.q[j][i]
                    {
                        return Err(e(
                            "metrics.lqr_q",
                            "must be symmetric with finite entries and a non-negative diagonal",
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    fn validate_supervisor(&self) -> Result<(), AssignmentError> {
        // An assignment may tighten the rig's limits, not widen them.
        let s = &self.supervisor;
        bounds::positive_at_most("supervisor.soft_limit_m", s.soft_limit_m, SOFT_LIMIT_M, "m")
            .and_then(|()| {
                bounds::positive_at_most(
                    "supervisor.fall_limit_rad",
                    s.fall_limit_rad,
                    bounds::MAX_ANGLE_RAD,
                    "rad",
                )
            })
            .map_err(|(f, r)| AssignmentError::new(f, r))
    }

    fn validate_criteria(&self) -> Result<(), AssignmentError> {
        if self.criteria.is_empty() {
            return Err(AssignmentError::new(
                "criteria",
                "needs at least one criterion",
            ));
        }
        let mut total = 0.0;
        for (i, c) in self.criteria.iter().enumerate() {
            let f = |name: &str| format!("criteria[{i}].{name}");
            if !(c.weight.is_finite() && (0.0..=bounds::MAX_WEIGHT).contains(&c.weight)) {
                return Err(AssignmentError::new(
                    f("weight"),
                    format!("must be within [0, {}]", bounds::MAX_WEIGHT),
                ));
            }
            total += c.weight;
            let rule = c.rule().map_err(|(n, r)| AssignmentError::new(f(&n), r))?;
            if c.metric.is_boolean() != matches!(rule, Rule::Equals(_)) {
                let why = if c.metric.is_boolean() {
                    format!(
                        "{} is yes/no: use `equals = true` or `equals = false`",
                        c.metric
                    )
                } else {
                    format!(
                        "`equals` is for yes/no metrics, and {} is a number",
                        c.metric
                    )
                };
                return Err(AssignmentError::new(f("metric"), why));
            }
            if let Some(why) = self.inapplicable(c.metric) {
                return Err(AssignmentError::new(f("metric"), why));
            }
        }
        if total <= 0.0 {
            return Err(AssignmentError::new(
                "criteria",
                "the weights must not all be zero",
            ));
        }
        Ok(())
    }

    /// Why a metric cannot be measured in this assignment's experiment, if it cannot.
    pub fn inapplicable(&self, m: MetricName) -> Option<String> {
        let steps = matches!(
            self.reference,
            Reference::Step { .. } | Reference::Square { .. }
        );
        if m.needs_steps() && !steps {
            return Some(format!("{m} needs a reference with steps (step or square)"));
        }
        match m {
            MetricName::RecoveryTimeS if self.disturbance.is_none() => {
                Some(format!("{m} needs a `disturbance`"))
            }
            MetricName::TimeToUprightS | MetricName::StayedBalanced
                if self.configuration != Configuration::SwingUp =>
            {
                Some(format!("{m} applies to the swing_up configuration only"))
            }
            MetricName::LqrCost if self.metrics.lqr_q.is_none() => {
                Some(format!("{m} needs `metrics.lqr_q` and `metrics.lqr_r`"))
            }
            _ => None,
        }
    }

    /// Whether an attempt at `now` is late.
    pub fn is_late(&self, now: OffsetDateTime) -> bool {
        self.deadline.is_some_and(|d| now > d)
    }

    /// The virtual experiment a submission with state feedback `k` runs: the
    /// configuration's start (at rest, at the equilibrium; hanging down for the
    /// swing-up), the reference, the disturbance and the supervisor's limits.
    pub fn experiment(&self, params: &RigParams, k: [f64; 5]) -> Experiment {
        let mut exp = Experiment::state_feedback(
            params.clone(),
            self.configuration,
            k,
            self.reference.clone(),
            self.duration_s,
        );
        if let rt_loop::sim::Drive::Closed { controller, .. } = &mut exp.drive {
            *controller = self.controller_spec(k);
        }
        exp.disturbances = self.disturbance.iter().cloned().collect();
        exp.soft_limit_m = Some(self.supervisor.soft_limit_m);
        exp.fall_limit_rad = (self.configuration == Configuration::Inverted)
            .then_some(self.supervisor.fall_limit_rad);
        exp.record_velocities = true;
        exp
    }

    /// The controller a gain vector means here: state feedback, or for the swing-up
    /// the energy-shaping swing-up that hands over to that feedback.
    pub fn controller_spec(&self, k: [f64; 5]) -> ControllerSpec {
        match self.configuration {
            Configuration::SwingUp => ControllerSpec::SwingUp {
                k,
                params: Default::default(),
            },
            _ => ControllerSpec::StateFeedback { k },
        }
    }
}

fn validate_disturbance(d: &Disturbance, duration_s: f64) -> Result<(), AssignmentError> {
    d.check(duration_s)
        .map_err(|(f, r)| (f.to_string(), r.to_string()))
        .and_then(|()| bounds::disturbance(d, duration_s))
        .map_err(|(f, r)| AssignmentError::new(format!("disturbance.{f}"), r))
}

/// TOML to JSON, TOML dates becoming their RFC 3339 text.
fn toml_to_json(v: toml::Value) -> serde_json::Value {
    use serde_json::Value as J;
    match v {
        toml::Value::String(s) => J::String(s),
        toml::Value::Integer(i) => J::from(i),
        toml::Value::Float(f) => serde_json::Number::from_f64(f).map_or(J::Null, J::Number),
        toml::Value::Boolean(b) => J::Bool(b),
        toml::Value::Datetime(d) => J::String(d.to_string()),
        toml::Value::Array(a) => J::Array(a.into_iter().map(toml_to_json).collect()),
        toml::Value::Table(t) => {
            J::Object(t.into_iter().map(|(k, v)| (k, toml_to_json(v))).collect())
        }
    }
}

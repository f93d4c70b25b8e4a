//! Scores: each criterion's score in [0, 1] from its rule, and the weighted total
//! in percent. A metric that has no value (a step that never settled, a pendulum
//! that never came up) scores 0, with the reason in the note.

use crate::assignment::{Assignment, Rule};
use crate::metrics::{MetricName, Metrics};
use serde::{Deserialize, Serialize};

/// One criterion's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CriterionScore {
    pub metric: MetricName,
    /// The metric's value (yes/no as 1/0), if it has one.
    pub value: Option<f64>,
    /// In [0, 1].
    pub score: f64,
    pub weight: f64,
    /// `100 weight score / sum of weights`: this criterion's share of the total.
    pub points: f64,
    /// The rule, as a person reads it, and why a value is missing.
    pub note: String,
}

/// The outcome of a whole assignment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Score {
    pub criteria: Vec<CriterionScore>,
    /// `100 sum(weight score) / sum(weight)`, in [0, 100].
    pub total: f64,
}

/// The score of a rule for a value.
pub fn rule_score(rule: Rule, v: f64) -> f64 {
    match rule {
        Rule::AtMost(l) => f64::from(u8::from(v <= l)),
        Rule::AtLeast(l) => f64::from(u8::from(v >= l)),
        Rule::Equals(b) => f64::from(u8::from((v != 0.0) == b)),
        Rule::Band { full, zero } => ((v - zero) / (full - zero)).clamp(0.0, 1.0),
    }
}

fn describe(rule: Rule) -> String {
    match rule {
        Rule::AtMost(l) => format!("at most {l}"),
        Rule::AtLeast(l) => format!("at least {l}"),
        Rule::Equals(b) => format!("must be {b}"),
        Rule::Band { full, zero } => format!("full marks at {full}, none at {zero}"),
    }
}

/// Score the metrics against the assignment's criteria. The assignment is
/// validated, so every rule is well formed; a malformed one scores 0 with its reason.
pub fn score(a: &Assignment, m: &Metrics) -> Score {
    let sum_w: f64 = a.criteria.iter().map(|c| c.weight).sum();
    let criteria: Vec<CriterionScore> = a
        .criteria
        .iter()
        .map(|c| {
            let (value, score, note) = match (c.rule(), m.value(c.metric)) {
                (Err((f, r)), _) => (None, 0.0, format!("{f}: {r}")),
                (Ok(rule), Ok(v)) => (Some(v), rule_score(rule, v), describe(rule)),
                (Ok(rule), Err(why)) => (None, 0.0, format!("{}; no value: {why}", describe(rule))),
            };
            let points = if sum_w > 0.0 {
                100.0 * c.weight * score / sum_w
            } else {
                0.0
            };
            CriterionScore {
                metric: c.metric,
                value,
                score,
                weight: c.weight,
                points,
                note,
            }
        })
        .collect();
    let total = criteria.iter().map(|c| c.points).sum();
    Score { criteria, total }
}

//! Grading a folder of controller submissions on the virtual model, in parallel on
//! all cores. A submission is a JSON file, `{"gains": [k1, k2, k3, k4, ki]}`,
//! `{"poles": [[re, im], ...]}` or `{"lqr": {"q": [...], "r": R}}` (the job API's
//! controller forms); its name is the file's stem.

use grading::assignment::Assignment;
use grading::error::{GradeError, SubmissionError};
use grading::metrics::{self, Metrics, QMatrix, StopInfo};
use grading::score::{self, Score};
use indicatif::ProgressBar;
use rayon::prelude::*;
use rt_loop::configuration::Configuration;
use rt_loop::design::{design, Complex, DesignSpec};
use rt_loop::sim::simulate;
use rt_loop::RigParams;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A controller as a student submits it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum ControllerSubmission {
    /// `K = [k1, k2, k3, k4, ki]` of `u = -K [x, xd, theta or phi, thd, w]`.
    Gains([f64; 5]),
    /// Desired closed-loop poles `[re, im]` (complex ones in conjugate pairs).
    Poles(Vec<[f64; 2]>),
    /// LQR weights of eq. 24: `q` diagonal (5) or full (5x5), `r` > 0.
    Lqr { q: QMatrix, r: f64 },
}

impl ControllerSubmission {
    /// The state-feedback gains this submission means on `params`: the gains as
    /// given, or designed by `rt_loop::design::design` on the augmented model
    /// (eq. 15) of the assignment's configuration (the swing-up's catch is the
    /// upright design).
    pub fn gains(&self, params: &RigParams, a: &Assignment) -> Result<[f64; 5], SubmissionError> {
        let configuration = match a.configuration {
            Configuration::SwingUp => Configuration::Inverted,
            c => c,
        };
        let spec = match self {
            ControllerSubmission::Gains(k) => {
                if let Some(i) = k.iter().position(|v| !v.is_finite()) {
                    return Err(SubmissionError::NotFinite(i));
                }
                return Ok(*k);
            }
            ControllerSubmission::Poles(p) => {
                DesignSpec::Poles(p.iter().map(|[re, im]| Complex::new(*re, *im)).collect())
            }
            ControllerSubmission::Lqr { q, r } => {
                let entries: Vec<f64> = match q {
                    QMatrix::Diagonal(d) => d.clone(),
                    QMatrix::Full(rows) => {
                        if rows.iter().any(|row| row.len() != 5) {
                            return Err(SubmissionError::FullQShape);
                        }
                        rows.concat()
                    }
                };
                DesignSpec::lqr_from_entries(&entries, *r).map_err(SubmissionError::LqrWeights)?
            }
        };
        let field = match self {
            ControllerSubmission::Poles(_) => "poles",
            _ => "lqr",
        };
        design(params, configuration, &spec)
            .map(|d| d.k)
            .map_err(|reason| SubmissionError::Design { field, reason })
    }
}

/// A submission that was graded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Graded {
    pub gains: [f64; 5],
    pub metrics: Metrics,
    pub score: Score,
}

/// Run a submission's controller on the virtual model and grade the run.
pub fn grade_submission(
    a: &Assignment,
    params: &RigParams,
    sub: &ControllerSubmission,
) -> Result<Graded, GradeError> {
    let gains = sub.gains(params, a)?;
    let exp = a.experiment(params, gains);
    let run = simulate(&exp);
    let stop = run.stopped.map(|(t, why)| StopInfo {
        t: Some(t),
        reason: serde_json::to_value(why)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_else(|| format!("{why:?}")),
    });
    let ctx = super::context(Some(a), &exp.params, stop);
    let metrics = metrics::compute(&run.recording, &ctx)?;
    let score = score::score(a, &metrics);
    Ok(Graded {
        gains,
        metrics,
        score,
    })
}

/// One row of a batch's results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BatchRow {
    /// The submission's name (its file stem).
    pub submission: String,
    /// The total score (%), when it could be graded.
    pub total: Option<f64>,
    /// Why it could not be graded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub graded: Option<Graded>,
}

/// A parsed submission file, or why it could not be read.
pub type Loaded = (String, Result<ControllerSubmission, SubmissionError>);

/// The `*.json` files of `dir`, sorted by name, parsed as submissions.
pub fn load_dir(dir: &Path) -> anyhow::Result<Vec<Loaded>> {
    use anyhow::Context;
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot read the folder", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    files.sort();
    Ok(files
        .into_iter()
        .map(|p| {
            let name = p
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let sub = std::fs::read_to_string(&p)
                .map_err(|e| SubmissionError::Read(std::sync::Arc::new(e)))
                .and_then(|t| parse_submission(&t));
            (name, sub)
        })
        .collect())
}

/// Parse a submission's JSON; the error names the field.
pub fn parse_submission(text: &str) -> Result<ControllerSubmission, SubmissionError> {
    let de = &mut serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        if path == "." {
            SubmissionError::NotASubmission(e.inner().to_string())
        } else {
            SubmissionError::BadField {
                path,
                reason: e.inner().to_string(),
            }
        }
    })
}

/// Grade every submission in parallel (rayon, all cores), ticking `progress`.
/// Rows keep the input order.
pub fn grade_all(
    a: &Assignment,
    params: &RigParams,
    subs: &[Loaded],
    progress: &ProgressBar,
) -> Vec<BatchRow> {
    subs.par_iter()
        .map(|(name, sub)| {
            let res = sub
                .as_ref()
                .map_err(|e| GradeError::from(e.clone()))
                .and_then(|s| grade_submission(a, params, s));
            progress.inc(1);
            match res {
                Ok(g) => BatchRow {
                    submission: name.clone(),
                    total: Some(g.score.total),
                    error: None,
                    graded: Some(g),
                },
                Err(e) => BatchRow {
                    submission: name.clone(),
                    total: None,
                    error: Some(e.to_string()),
                    graded: None,
                },
            }
        })
        .collect()
}

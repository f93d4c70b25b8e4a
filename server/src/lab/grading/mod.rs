//! Automated grading in the lab: a recording graded into a [`Report`], a folder of
//! controller submissions graded on the virtual model, the gradebook and the
//! assignments' and grades' storage. What is computed (the metrics, the assignment
//! and its validation, the scores) is the `grading` crate's.

pub mod batch;
pub mod gradebook;
pub mod store;

use grading::assignment::Assignment;
use grading::error::GradeError;
use grading::metrics::{self, MetricContext, MetricSettings, Metrics, StopInfo};
use grading::score::{self, Score};
use rt_loop::recording::Recording;
use rt_loop::RigParams;
use serde::{Deserialize, Serialize};

/// What grading a recording produces: the metrics, and the score when an
/// assignment was given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub metrics: Metrics,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub score: Option<Score>,
}

/// The metric context of an assignment (or the defaults) on a rig.
pub fn context(
    a: Option<&Assignment>,
    params: &RigParams,
    stop: Option<StopInfo>,
) -> MetricContext {
    MetricContext {
        settings: a.map_or_else(MetricSettings::default, |a| a.metrics.clone()),
        force_limit_n: Some(params.force_limit_n),
        disturbance: a.and_then(|a| a.disturbance.clone()),
        stop,
    }
}

/// Grade a recording: its metrics (settings from the assignment, if any) and score.
pub fn grade_recording(
    rec: &Recording,
    a: Option<&Assignment>,
    params: &RigParams,
) -> Result<Report, GradeError> {
    grade_run(rec, a, params, None)
}

/// Grade a recording whose supervisor stop is known from elsewhere (a job's row);
/// `stop = None` reads it from the sidecar.
pub fn grade_run(
    rec: &Recording,
    a: Option<&Assignment>,
    params: &RigParams,
    stop: Option<StopInfo>,
) -> Result<Report, GradeError> {
    if let Some(a) = a {
        if a.configuration != rec.meta.configuration {
            return Err(GradeError::WrongConfiguration {
                recording: rec.meta.configuration.name(),
                assignment: a.configuration.name(),
            });
        }
    }
    let params = rec.meta.declared_params(params)?;
    let metrics = metrics::compute(rec, &context(a, &params, stop))?;
    let score = a.map(|a| score::score(a, &metrics));
    Ok(Report { metrics, score })
}

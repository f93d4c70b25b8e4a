//! Why a run could not be graded, why a submission means no controller, and why a
//! metric has no value. The messages are what grades and the CLI show.

use rt_loop::design::DesignError;
use rt_loop::recording::RecordingError;
use std::sync::Arc;

/// Why a run could not be graded.
#[derive(Debug, Clone, thiserror::Error)]
pub enum GradeError {
    #[error("the recording is a {recording} run and the assignment asks for {assignment}")]
    WrongConfiguration {
        recording: &'static str,
        assignment: &'static str,
    },
    #[error("the recording has no samples")]
    Empty,
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error(transparent)]
    Weights(#[from] WeightsError),
    #[error(transparent)]
    Submission(#[from] SubmissionError),
}

/// Why the LQR cost's weights are not usable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WeightsError {
    #[error("a diagonal Q has 5 entries, not {0}")]
    DiagonalLength(usize),
    #[error("a full Q has 5 rows of 5 entries")]
    FullShape,
    #[error("lqr_q is given without lqr_r")]
    QWithoutR,
    #[error("lqr_r is given without lqr_q")]
    RWithoutQ,
}

/// Why a submission file means no controller; it names the field.
#[derive(Debug, Clone, thiserror::Error)]
pub enum SubmissionError {
    #[error("{0}")]
    Read(Arc<std::io::Error>),
    #[error("{0}")]
    NotASubmission(String),
    #[error("{path}: {reason}")]
    BadField { path: String, reason: String },
    #[error("gains[{0}]: must be a finite number")]
    NotFinite(usize),
    #[error("lqr.q: a full Q has 5 rows of 5 entries")]
    FullQShape,
    #[error("lqr.{0}")]
    LqrWeights(DesignError),
    /// The design on the model failed (`field` is `poles` or `lqr`).
    #[error("{field}: {reason}")]
    Design {
        field: &'static str,
        reason: DesignError,
    },
}

/// Why a metric has no value for a run (a criterion on it then scores 0).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoValue {
    #[error("the step at t = {t:.3} s did not settle within the {band_pct} % band before t = {window_end_s:.3} s")]
    Unsettled {
        t: f64,
        band_pct: f64,
        window_end_s: f64,
    },
    #[error("the reference has no step")]
    NoStep,
    #[error("the cart never reached 90 % of a step")]
    NeverRose,
    #[error("the recording is empty")]
    Empty,
    #[error("the pendulum never reached upright")]
    NeverUpright,
    #[error("no Q and R were given")]
    NoWeights,
    #[error("the run had no disturbance")]
    NoDisturbance,
    #[error("the supervisor stopped the run before it recovered")]
    StoppedBeforeRecovery,
    #[error("the pendulum did not recover within the band")]
    NotRecovered,
    #[error("not a swing-up run")]
    NotSwingUp,
}

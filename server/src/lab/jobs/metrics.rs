//! What a student first wants to know about a run, computed from its recording:
//! the summary grading's metrics also hold ([`RunMetrics`]), under the same names.

use grading::metrics::RunMetrics;
use rt_loop::recording::Recording;
use rt_loop::Configuration;

/// A job's summary: a sample is saturated within a millionth of the force limit.
pub fn compute(
    rec: &Recording,
    configuration: Configuration,
    force_limit_n: f64,
    stop_hits: u32,
) -> RunMetrics {
    RunMetrics::of(
        rec,
        configuration,
        force_limit_n,
        force_limit_n * 1e-6,
        stop_hits,
    )
}

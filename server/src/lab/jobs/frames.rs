//! A recording thinned to the live stream's 100 Hz: what viewers and the precheck's
//! refusal show.

use crate::lab::live::FRAME_RATE_HZ;
use rt_loop::recording::Recording;
use serde_json::{json, Value};

/// Every how many control samples one frame is taken.
pub fn stride(sample_rate_hz: f64) -> usize {
    ((sample_rate_hz / FRAME_RATE_HZ).round() as usize).max(1)
}

/// Indices of the frames of a recording.
pub fn indices(rec: &Recording) -> impl Iterator<Item = usize> {
    (0..rec.len()).step_by(stride(rec.meta.sample_rate_hz))
}

/// `{"t": [...], "x": [...], "theta": [...], "u": [...], "r": [...]}` at 100 Hz.
pub fn columns(rec: &Recording) -> Value {
    let idx: Vec<usize> = indices(rec).collect();
    let pick = |v: &[f64]| idx.iter().map(|&i| v[i]).collect::<Vec<f64>>();
    let r = rec
        .r
        .as_deref()
        .map(pick)
        .unwrap_or_else(|| vec![0.0; idx.len()]);
    json!({"t": pick(&rec.t), "x": pick(&rec.x), "theta": pick(&rec.theta), "u": pick(&rec.u), "r": r})
}

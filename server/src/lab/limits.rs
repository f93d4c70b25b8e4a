//! The lab's run limits: what a submission may ask for, and where the supervisor
//! and the simulator stop a run. The cart's soft limit is
//! `grading::limits::SOFT_LIMIT_M`, shared with the assignments' validation.

/// Longest run (s), and longest reference given as samples.
pub const MAX_DURATION_S: f64 = 60.0;
/// Largest excursion from upright (rad) before an inverted run counts as fallen.
pub const FALL_LIMIT_RAD: f64 = 0.6;

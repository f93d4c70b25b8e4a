//! The lab's run limits: what a submission may ask for, and where the supervisor
//! and the simulator stop a run.

/// Longest run (s), and longest reference given as samples.
pub const MAX_DURATION_S: f64 = 60.0;
/// The rig's soft limit on the cart (m): references stay inside it, runs stop past it.
pub const SOFT_LIMIT_M: f64 = 0.13;
/// Largest excursion from upright (rad) before an inverted run counts as fallen.
pub const FALL_LIMIT_RAD: f64 = 0.6;

//! The rig's run limits, which an assignment is validated against and every job
//! runs under. They live here rather than with the server so that an assignment's
//! checks compile without the server; the server's jobs, rigs and agent use these
//! same definitions, so an assignment and a job agree on them.

/// The rig's soft limit on the cart (m): references stay inside it, runs stop past it.
pub const SOFT_LIMIT_M: f64 = 0.13;
/// Longest run (s), and longest reference given as samples.
pub const MAX_DURATION_S: f64 = 60.0;
/// Largest excursion from upright (rad) before an inverted run counts as fallen.
pub const FALL_LIMIT_RAD: f64 = 0.6;

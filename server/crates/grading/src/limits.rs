//! The rig's limits an assignment is validated against. The soft limit lives here
//! rather than with the server's other run limits so that the assignment's checks
//! compile without the server; the server's jobs and rigs use this one definition,
//! so an assignment and a job agree on where the cart must stay.

/// The rig's soft limit on the cart (m): references stay inside it, runs stop past it.
pub const SOFT_LIMIT_M: f64 = 0.13;

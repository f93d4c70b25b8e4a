//! The lab's run limits: what a submission may ask for, and where the supervisor
//! and the simulator stop a run. Defined once in `grading::limits`, where the
//! assignments' validation uses them too.

pub use grading::limits::{FALL_LIMIT_RAD, MAX_DURATION_S, SOFT_LIMIT_M};

//! The rig's integration tests, in one binary (one link instead of one per file).
//! Tests that run a real-time loop hold a guard from `common` (`alone` for the
//! serial ones, `beside_other_loops` for the rest): the serial tests' reply
//! deadlines of tens of milliseconds need the machine to themselves.
//!
//! `rt_alloc` is a binary of its own: it counts every allocation in the process, so
//! no other test may run beside it.

mod common;

mod design_linearise;
mod design_paper;
mod design_sim;
mod design_solvers;
mod design_swingup_alloc;
mod reference_rig;
mod rt_serial;
mod rt_sim;
mod rt_supervisor;

//! # grading: metrics, assignments and scores
//!
//! What automated grading computes, apart from the lab that stores and serves it:
//! the metrics of one recording ([`metrics`]), the assignment that says which of
//! them count and how ([`assignment`], read from TOML or JSON and validated against
//! the rig's [`bounds`] and [`limits`]), and the scores ([`score`]). Pure
//! computation on `rt-loop`'s recordings: no database, no HTTP, no async, so a
//! notebook, the CLI or a test can grade a recording without the server.

pub mod assignment;
pub mod bounds;
pub mod error;
pub mod limits;
pub mod metrics;
pub mod score;

//! The mismatch diagnosis is the `diagnosis` crate (`server/crates/diagnosis`);
//! this module re-exports it for the CLI and adds the one part that needs the
//! server, the HTTP handler.

pub use ::diagnosis::*;

pub mod api;

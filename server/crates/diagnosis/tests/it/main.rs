//! The diagnosis crate's integration tests, one binary, one module per concern
//! (none needs the server; the HTTP ones stay in `server/tests/`).

mod cart_axis;
mod edge;
mod generator;
mod horizons;
mod identify;
mod input;
mod other_rig;
mod recordings;

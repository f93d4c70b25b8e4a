//! # server: the remote lab
//!
//! The service people use: HTTP + WebSocket API, accounts, the job queue, rig
//! scheduling, SQLite storage, grading, mismatch diagnosis, and the `cartpole-lab`
//! command line. The rig itself (physics, controllers, the 2 kHz loop) is `rt-loop`.
//!
//! Layers, arrows pointing down only: [`cli`] (the binary's subcommands) uses
//! [`http`] (axum: router, handlers, extractors, `AppState`), which uses [`lab`]
//! (the domain: plain structs and functions, no axum), which uses [`db`], `rt-loop`
//! and the library crates.

pub mod agent;
pub mod cli;
pub mod db;
pub mod http;
pub mod lab;

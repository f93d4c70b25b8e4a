//! # server: the remote lab
//!
//! The service people use: HTTP + WebSocket API, accounts, the job queue, rig
//! scheduling, SQLite storage, grading, mismatch diagnosis, and the `cartpole-lab`
//! command line. The rig itself (physics, controllers, the 2 kHz loop) is `rt-loop`.

pub mod app;
pub mod auth;
pub mod cli;
pub mod courses;
pub mod db;
pub mod diagnosis;
pub mod error;
pub mod grading;
pub mod jobs;
pub mod live;
pub mod login_throttle;
pub mod openapi;
pub mod rigs;
pub mod state;
pub mod users;

// New modules at their places in the http/lab layout (being built): temporary paths.
#[path = "lab/bounds.rs"]
pub mod bounds;
#[path = "http/csrf.rs"]
pub mod csrf;
#[path = "http/json_errors.rs"]
pub mod json_errors;
#[path = "lab/accounts/passwords.rs"]
pub mod passwords;
#[path = "lab/accounts/tokens.rs"]
pub mod tokens;
#[path = "http/tokens.rs"]
pub mod tokens_api;
#[path = "http/ws_limits.rs"]
pub mod ws_limits;

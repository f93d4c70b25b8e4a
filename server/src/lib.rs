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
#[path = "http/page.rs"]
pub mod page;
pub mod rigs;
pub mod state;
pub mod users;

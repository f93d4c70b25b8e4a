//! The server's integration tests, in one binary (one link instead of one per file;
//! the tests of every module run in one process and share the harness in `common`).
//! Each test starts the real `cartpole-lab` binary on its own database and port, but
//! those of `router`, which send requests to the router in process.

mod agent_support;
mod common;

mod agent_faults;
mod agent_serial;
mod api_access;
mod api_disturbance;
mod api_live;
mod api_restart;
mod api_rig_queue;
mod api_validation;
mod api_whole_path;
mod cli_simulate;
mod diagnosis_api;
mod diagnosis_sim_effect;
mod grading_api;
mod grading_assignment;
mod grading_cli;
mod grading_gradebook;
mod grading_paper;
mod layers;
mod login_memory;
mod lti;
mod openapi_document;
mod query_plans;
mod router;
mod scale_api;
mod security_bounds;
mod security_csrf;
mod security_live;
mod security_login;
mod security_reach;
mod security_roster;
mod security_tokens;
mod security_transport;
mod sqlx_offline;

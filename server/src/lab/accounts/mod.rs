//! Accounts: users, their sessions and API tokens, passwords, and the pause after
//! repeated wrong passwords.

pub mod credentials;
pub mod login_throttle;
pub mod users;

pub use credentials::{CurrentUser, Role};

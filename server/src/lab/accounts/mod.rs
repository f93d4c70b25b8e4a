//! Accounts: users, their sessions and API tokens, passwords (hashed on a bounded
//! pool), and the pause after repeated wrong passwords.

pub mod credentials;
pub mod login_throttle;
pub mod passwords;
pub mod store;
pub mod tokens;
pub mod users;

pub use credentials::{CurrentUser, Role};

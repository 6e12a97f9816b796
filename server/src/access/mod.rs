//! Who may do what: bearer tokens and roles, and the control lease (only one
//! operator drives the robot at a time). The config and the console both
//! use these types; neither depends on the other for them.

mod lease;
mod tokens;

pub use lease::{ControlLease, LeaseError};
pub use tokens::{Principal, Role, TokenStore, generate_token, sha256_hex};

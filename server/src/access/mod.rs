//! Who may do what: bearer tokens and roles, and the control lease (only one
//! operator drives the robot at a time). The config and the console both
//! use these types; neither depends on the other for them. WebSocket
//! tickets stand in for tokens where a URL must carry the credential.

mod hosts;
mod lease;
mod tickets;
mod tokens;

pub use hosts::{host_name, origin_host};
pub use lease::{ControlLease, LeaseError, Takeover};
pub use tickets::{TICKET_LIFETIME, Tickets};
pub use tokens::{Principal, Role, TokenStore, generate_token, sha256_hex};

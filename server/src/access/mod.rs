//! Who may do what: bearer tokens, people's sign-ins (and their accounts
//! in the database, `accounts`), a sign-on proxy's word, roles, and the
//! control lease (only one operator drives the robot at a time). WebSocket
//! tickets stand in for tokens where a URL must carry the credential.
//!
//! `Access` (`component.rs`) is the console's component over all of it:
//! identify a request, sign in and out, tickets and origins, the lease's
//! use, the audit log's budget (`audit.rs`) and who watches
//! (`watchers.rs`). The config uses the value types here; this room
//! imports neither the config nor the console, only the journal it writes.

pub mod accounts;
mod audit;
mod component;
mod directory;
mod error;
mod hosts;
mod lease;
mod logins;
mod passwords;
mod proxy;
mod throttle;
mod tickets;
mod tokens;
mod watchers;

pub use accounts::{AccountError, AccountStore, TokenRow, UserRow};
pub use audit::{AUDIT_BURST, AUDIT_RATE_PER_S, AuditLog, MAX_AUDIT_PATH_CHARS};
pub use component::{ACCOUNTS_POLL, Access, AccessOptions, Announce, Credentials, MAX_CONCURRENT_SIGN_INS};
pub use directory::{Directory, MAX_NAME_CHARS, UserRecord, valid_name};
pub use error::AccessError;
pub use hosts::{host_name, origin_host};
pub use lease::{ControlChange, ControlLease, LeaseError, Takeover};
pub use logins::{Login, LoginLifetime, Logins, MAX_LOGINS, MAX_LOGINS_PER_USER, NewLogin, same_secret};
pub use passwords::{
    MAX_PASSWORD_CHARS, MIN_PASSWORD_CHARS, PasswordError, hash_password, verify_nobody, verify_password,
};
pub use proxy::{Cidr, DEFAULT_SECRET_HEADER, MAX_PROXY_GROUPS, ProxyAuth, ProxyVerdict};
pub use throttle::{FREE_FAILURES, KNOWN_FOR, SignInThrottle, prefix as address_prefix};
pub use tickets::{Credential, MAX_TICKETS_PER_CALLER, TICKET_LIFETIME, TicketPurpose, Tickets, Via};
pub use tokens::{Principal, Role, TokenStore, generate_token, sha256_hex};
pub use watchers::{Watch, Watching};

//! Who may do what: bearer tokens, people's sign-ins (and their accounts
//! in the database, `accounts`), a sign-on proxy's word, roles, and the
//! control lease (only one operator drives the robot at a time). The config and the console both
//! use these types; neither depends on the other for them. WebSocket
//! tickets stand in for tokens where a URL must carry the credential.

pub mod accounts;
mod directory;
mod hosts;
mod lease;
mod logins;
mod passwords;
mod proxy;
mod throttle;
mod tickets;
mod tokens;

pub use accounts::{AccountError, AccountStore, TokenRow, UserRow};
pub use directory::{Directory, MAX_NAME_CHARS, UserRecord, valid_name};
pub use hosts::{host_name, origin_host};
pub use lease::{ControlLease, LeaseError, Takeover};
pub use logins::{Login, LoginLifetime, Logins, MAX_LOGINS, MAX_LOGINS_PER_USER, NewLogin, same_secret};
pub use passwords::{
    MAX_PASSWORD_CHARS, MIN_PASSWORD_CHARS, PasswordError, hash_password, verify_nobody, verify_password,
};
pub use proxy::{Cidr, DEFAULT_SECRET_HEADER, MAX_PROXY_GROUPS, ProxyAuth, ProxyVerdict};
pub use throttle::{FREE_FAILURES, KNOWN_FOR, SignInThrottle, prefix as address_prefix};
pub use tickets::{Credential, MAX_TICKETS_PER_CALLER, TICKET_LIFETIME, TicketPurpose, Tickets, Via};
pub use tokens::{Principal, Role, TokenStore, generate_token, sha256_hex};

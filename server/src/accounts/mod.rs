//! Accounts on disk: people (argon2id password hashes) and script tokens
//! (SHA-256 hashes), managed by `ilc-console user …` and `token …`.

mod store;

pub use store::{AccountError, AccountStore, TokenRow, UserRow, valid_name};

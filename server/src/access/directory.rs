//! What a running console knows of the accounts on disk: a snapshot,
//! replaced whole when the database changes.

use std::collections::HashMap;

use super::tokens::{Role, TokenStore};

/// One person who may sign in.
#[derive(Debug, Clone, PartialEq)]
pub struct UserRecord {
    pub role: Role,
    /// argon2id, PHC string.
    pub password_hash: String,
    /// Moves on with each new password: a sign-in made under an older one ends.
    pub generation: i64,
}

#[derive(Debug, Clone, Default)]
pub struct Directory {
    pub users: HashMap<String, UserRecord>,
    /// Tokens made by `ilc-console token add`.
    pub tokens: TokenStore,
}

/// A user or token name: 1 to this many characters…
pub const MAX_NAME_CHARS: usize = 64;

/// …of ASCII letters, digits, `.`, `_`, `-` and `@` (an e-mail address or
/// a login), starting with a letter or digit: names appear in journals and
/// reports, and a proxy's header carries them.
pub fn valid_name(name: &str) -> bool {
    (1..=MAX_NAME_CHARS).contains(&name.len())
        && name.bytes().next().is_some_and(|c| c.is_ascii_alphanumeric())
        && name
            .bytes()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, b'.' | b'_' | b'-' | b'@'))
}

//! People and script tokens in the console's database (`<data>/journal.db`,
//! beside the journal, on a connection of their own). `ilc-console user …`
//! and `token …` write here; a running console reads a [`Directory`] of it
//! whenever another process changed the file (`PRAGMA data_version`).
//!
//! Every call does file I/O: call it off the async runtime.

use std::path::{Path, PathBuf};

use rusqlite::{Connection, OptionalExtension, params};

use super::{Directory, MAX_NAME_CHARS, Principal, Role, UserRecord, generate_token, sha256_hex};

#[derive(Debug, thiserror::Error)]
pub enum AccountError {
    #[error("accounts in {path}: {source}")]
    Sqlite { path: PathBuf, source: rusqlite::Error },
    #[error(
        "name `{0}`: 1 to {MAX_NAME_CHARS} ASCII letters, digits, `.`, `_`, `-` and `@`, starting with a letter or digit"
    )]
    BadName(String),
    #[error("there is already a user named `{0}`")]
    UserExists(String),
    #[error("no user named `{0}`")]
    NoUser(String),
    #[error("there is already a token named `{0}`")]
    TokenExists(String),
    #[error("no token named `{0}`")]
    NoToken(String),
}

/// A name [`access::valid_name`](crate::access::valid_name) accepts.
pub fn valid_name(name: &str) -> Result<(), AccountError> {
    if crate::access::valid_name(name) {
        Ok(())
    } else {
        Err(AccountError::BadName(name.to_string()))
    }
}

/// A user as `user list` shows it (never the hash).
#[derive(Debug, Clone, PartialEq)]
pub struct UserRow {
    pub name: String,
    pub role: Role,
    pub created_unix_s: f64,
    pub password_changed_unix_s: f64,
}

/// A token as `token list` shows it (never the token).
#[derive(Debug, Clone, PartialEq)]
pub struct TokenRow {
    pub name: String,
    pub role: Role,
    pub created_unix_s: f64,
}

/// A random generation: a user removed and added again, or given a new
/// password, never matches a sign-in made before.
fn fresh_generation() -> i64 {
    let hex = generate_token();
    i64::from_str_radix(&hex[..15], 16).unwrap_or(0)
}

pub struct AccountStore {
    path: PathBuf,
    conn: Connection,
}

fn role_text(role: Role) -> &'static str {
    match role {
        Role::Operator => "operator",
        Role::Viewer => "viewer",
    }
}

fn parse_role(text: &str) -> Role {
    // Written by this module only; anything else reads as the lesser role.
    if text == "operator" {
        Role::Operator
    } else {
        Role::Viewer
    }
}

impl AccountStore {
    /// Opens the accounts of `<data>/journal.db`, creating their tables.
    pub fn open(data_dir: &Path) -> Result<AccountStore, AccountError> {
        let path = data_dir.join("journal.db");
        let conn = Connection::open(&path).map_err(|source| AccountError::Sqlite {
            path: path.clone(),
            source,
        })?;
        let store = AccountStore { path, conn };
        store
            .conn
            .busy_timeout(std::time::Duration::from_secs(5))
            .map_err(|e| store.err(e))?;
        store
            .conn
            .execute_batch(
                "PRAGMA journal_mode = WAL; PRAGMA synchronous = FULL;
                 CREATE TABLE IF NOT EXISTS users (
                     name TEXT PRIMARY KEY,
                     role TEXT NOT NULL,
                     password TEXT NOT NULL,
                     created_unix_s REAL NOT NULL,
                     password_changed_unix_s REAL NOT NULL,
                     generation INTEGER NOT NULL
                 );
                 CREATE TABLE IF NOT EXISTS api_tokens (
                     name TEXT PRIMARY KEY,
                     role TEXT NOT NULL,
                     sha256 TEXT NOT NULL,
                     created_unix_s REAL NOT NULL
                 );",
            )
            .map_err(|e| store.err(e))?;
        Ok(store)
    }

    fn err(&self, source: rusqlite::Error) -> AccountError {
        AccountError::Sqlite {
            path: self.path.clone(),
            source,
        }
    }

    /// Adds a user with an argon2id hash (see `access::hash_password`).
    pub fn add_user(&self, name: &str, role: Role, password_hash: &str) -> Result<(), AccountError> {
        valid_name(name)?;
        let now = crate::clock::unix_s_now();
        let added = self
            .conn
            .execute(
                "INSERT OR IGNORE INTO users (name, role, password, created_unix_s, password_changed_unix_s, generation)
                 VALUES (?1, ?2, ?3, ?4, ?4, ?5)",
                params![name, role_text(role), password_hash, now, fresh_generation()],
            )
            .map_err(|e| self.err(e))?;
        if added == 0 {
            return Err(AccountError::UserExists(name.into()));
        }
        Ok(())
    }

    /// A new password: a new generation, which ends the user's sign-ins.
    pub fn set_password(&self, name: &str, password_hash: &str) -> Result<(), AccountError> {
        let changed = self
            .conn
            .execute(
                "UPDATE users SET password = ?2, password_changed_unix_s = ?3, generation = ?4 WHERE name = ?1",
                params![name, password_hash, crate::clock::unix_s_now(), fresh_generation()],
            )
            .map_err(|e| self.err(e))?;
        if changed == 0 {
            return Err(AccountError::NoUser(name.into()));
        }
        Ok(())
    }

    pub fn remove_user(&self, name: &str) -> Result<(), AccountError> {
        let removed = self
            .conn
            .execute("DELETE FROM users WHERE name = ?1", params![name])
            .map_err(|e| self.err(e))?;
        if removed == 0 {
            return Err(AccountError::NoUser(name.into()));
        }
        Ok(())
    }

    pub fn users(&self) -> Result<Vec<UserRow>, AccountError> {
        let mut q = self
            .conn
            .prepare("SELECT name, role, created_unix_s, password_changed_unix_s FROM users ORDER BY name")
            .map_err(|e| self.err(e))?;
        let rows = q
            .query_map([], |r| {
                Ok(UserRow {
                    name: r.get(0)?,
                    role: parse_role(&r.get::<_, String>(1)?),
                    created_unix_s: r.get(2)?,
                    password_changed_unix_s: r.get(3)?,
                })
            })
            .map_err(|e| self.err(e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.err(e))
    }

    /// A new token for scripts: returned once, only its SHA-256 is kept.
    pub fn add_token(&self, name: &str, role: Role) -> Result<String, AccountError> {
        valid_name(name)?;
        let token = generate_token();
        let added = self
            .conn
            .execute(
                "INSERT OR IGNORE INTO api_tokens (name, role, sha256, created_unix_s) VALUES (?1, ?2, ?3, ?4)",
                params![name, role_text(role), sha256_hex(&token), crate::clock::unix_s_now()],
            )
            .map_err(|e| self.err(e))?;
        if added == 0 {
            return Err(AccountError::TokenExists(name.into()));
        }
        Ok(token)
    }

    pub fn remove_token(&self, name: &str) -> Result<(), AccountError> {
        let removed = self
            .conn
            .execute("DELETE FROM api_tokens WHERE name = ?1", params![name])
            .map_err(|e| self.err(e))?;
        if removed == 0 {
            return Err(AccountError::NoToken(name.into()));
        }
        Ok(())
    }

    pub fn tokens(&self) -> Result<Vec<TokenRow>, AccountError> {
        let mut q = self
            .conn
            .prepare("SELECT name, role, created_unix_s FROM api_tokens ORDER BY name")
            .map_err(|e| self.err(e))?;
        let rows = q
            .query_map([], |r| {
                Ok(TokenRow {
                    name: r.get(0)?,
                    role: parse_role(&r.get::<_, String>(1)?),
                    created_unix_s: r.get(2)?,
                })
            })
            .map_err(|e| self.err(e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.err(e))
    }

    /// Changes made by other connections since the last call show as a new
    /// value (SQLite's `data_version`).
    pub fn data_version(&self) -> Result<i64, AccountError> {
        self.conn
            .query_row("PRAGMA data_version", [], |r| r.get(0))
            .map_err(|e| self.err(e))
    }

    /// Everything a running console authenticates against.
    pub fn directory(&self) -> Result<Directory, AccountError> {
        let mut directory = Directory::default();
        let mut q = self
            .conn
            .prepare("SELECT name, role, password, generation FROM users")
            .map_err(|e| self.err(e))?;
        let users = q
            .query_map([], |r| {
                Ok((
                    r.get::<_, String>(0)?,
                    UserRecord {
                        role: parse_role(&r.get::<_, String>(1)?),
                        password_hash: r.get(2)?,
                        generation: r.get(3)?,
                    },
                ))
            })
            .map_err(|e| self.err(e))?;
        for u in users {
            let (name, record) = u.map_err(|e| self.err(e))?;
            directory.users.insert(name, record);
        }
        let mut q = self
            .conn
            .prepare("SELECT name, role, sha256 FROM api_tokens")
            .map_err(|e| self.err(e))?;
        let tokens = q
            .query_map([], |r| {
                Ok((
                    r.get::<_, String>(0)?,
                    parse_role(&r.get::<_, String>(1)?),
                    r.get::<_, String>(2)?,
                ))
            })
            .map_err(|e| self.err(e))?;
        for t in tokens {
            let (name, role, hash) = t.map_err(|e| self.err(e))?;
            directory.tokens.add_hash(&hash, Principal { name, role });
        }
        Ok(directory)
    }

    /// Whether a user of that name exists (for the CLI's messages).
    pub fn has_user(&self, name: &str) -> Result<bool, AccountError> {
        self.conn
            .query_row("SELECT 1 FROM users WHERE name = ?1", params![name], |_| Ok(()))
            .optional()
            .map(|r| r.is_some())
            .map_err(|e| self.err(e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn users_and_tokens_round_trip_and_a_new_password_or_a_new_user_gets_a_new_generation() {
        let dir = tempfile::tempdir().unwrap();
        let store = AccountStore::open(dir.path()).unwrap();
        store.add_user("ada", Role::Operator, "$argon2id$x").unwrap();
        assert!(matches!(
            store.add_user("ada", Role::Viewer, "h"),
            Err(AccountError::UserExists(_))
        ));
        assert!(matches!(
            store.add_user("-x", Role::Viewer, "h"),
            Err(AccountError::BadName(_))
        ));
        assert!(matches!(
            store.add_user("a b", Role::Viewer, "h"),
            Err(AccountError::BadName(_))
        ));
        let before = store.directory().unwrap().users["ada"].generation;
        store.set_password("ada", "$argon2id$y").unwrap();
        let d = store.directory().unwrap();
        assert_ne!(d.users["ada"].generation, before);
        assert_eq!(d.users["ada"].password_hash, "$argon2id$y");
        let token = store.add_token("ci", Role::Viewer).unwrap();
        assert_eq!(
            store.directory().unwrap().tokens.authenticate(&token).map(|p| p.name),
            Some("ci".to_string())
        );
        assert_eq!(store.tokens().unwrap()[0].name, "ci");
        store.remove_token("ci").unwrap();
        assert!(store.directory().unwrap().tokens.authenticate(&token).is_none());
        let current = store.directory().unwrap().users["ada"].generation;
        store.remove_user("ada").unwrap();
        assert!(matches!(store.remove_user("ada"), Err(AccountError::NoUser(_))));
        // Added again: a sign-in from before does not match.
        store.add_user("ada", Role::Operator, "$argon2id$z").unwrap();
        assert_ne!(store.directory().unwrap().users["ada"].generation, current);
        store.remove_user("ada").unwrap();
        assert!(store.users().unwrap().is_empty());
    }

    #[test]
    fn another_connection_s_change_shows_in_the_data_version() {
        let dir = tempfile::tempdir().unwrap();
        let reader = AccountStore::open(dir.path()).unwrap();
        let v0 = reader.data_version().unwrap();
        AccountStore::open(dir.path())
            .unwrap()
            .add_user("bo", Role::Viewer, "h")
            .unwrap();
        assert_ne!(reader.data_version().unwrap(), v0);
    }
}

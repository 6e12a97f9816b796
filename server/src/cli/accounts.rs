//! `ilc-console user …` and `token …`: people and script tokens in the
//! console's database, found as `serve` finds it (`--config`, `--data-dir`).
//! A running console picks changes up within a second; a removed user or a
//! new password ends that person's sign-ins.

use std::io::{BufRead as _, IsTerminal as _, Write as _};
use std::path::PathBuf;

use super::anyhow_lite::Result;
use crate::access::AccountStore;
use crate::access::{Role, hash_password};
use crate::config::{ConfigSource, load_server_from};
use crate::journal::{Entry, EntryKind, Journal};

/// Where the database is: as `serve` finds it.
#[derive(Debug, Clone, clap::Args)]
pub struct Where {
    /// Robot config (TOML) whose `[server] data_dir` holds the database.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The data folder (overrides the config's).
    #[arg(long)]
    pub data_dir: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum RoleArg {
    Operator,
    Viewer,
}

impl From<RoleArg> for Role {
    fn from(r: RoleArg) -> Role {
        match r {
            RoleArg::Operator => Role::Operator,
            RoleArg::Viewer => Role::Viewer,
        }
    }
}

#[derive(Debug, clap::Subcommand)]
pub enum UserCommand {
    /// Add a person; the password is read from the terminal (twice), or
    /// one line from stdin when stdin is not a terminal.
    Add {
        name: String,
        #[arg(long, value_enum)]
        role: RoleArg,
        #[command(flatten)]
        at: Where,
    },
    /// List people and roles (never their passwords).
    List {
        #[command(flatten)]
        at: Where,
    },
    /// Remove a person; their sign-ins end.
    Remove {
        name: String,
        #[command(flatten)]
        at: Where,
    },
    /// Set a new password; the person's sign-ins end.
    Passwd {
        name: String,
        #[command(flatten)]
        at: Where,
    },
}

#[derive(Debug, clap::Subcommand)]
pub enum TokenCommand {
    /// Make a token for a script; it is printed once, only its hash is kept.
    Add {
        name: String,
        #[arg(long, value_enum)]
        role: RoleArg,
        #[command(flatten)]
        at: Where,
    },
    /// List tokens by name and role.
    List {
        #[command(flatten)]
        at: Where,
    },
    /// Revoke a token.
    Remove {
        name: String,
        #[command(flatten)]
        at: Where,
    },
}

/// The journal and the accounts of the data folder `at` names.
fn open(at: &Where) -> Result<(Journal, AccountStore)> {
    let source = ConfigSource::from_arg(at.config.as_deref());
    let server = load_server_from(&source)?;
    let dir = super::serve::data_dir(at.data_dir.as_deref(), &server)?;
    crate::data_folder::make_private(&dir)?;
    // A console running on the folder re-reads the accounts within a
    // second: the change goes through its database, no lock needed.
    if let Some(holder) = crate::data_folder::holder(&dir) {
        eprintln!(
            "the console running on {} ({holder}) applies this within a second",
            dir.display()
        );
    }
    let journal = Journal::open(&dir)?;
    let store = AccountStore::open(&dir)?;
    Ok((journal, store))
}

/// Who ran the command, for the journal.
fn actor() -> String {
    let user = std::env::var("USER").unwrap_or_else(|_| "unknown".into());
    format!("cli:{user}")
}

fn journal(journal: &Journal, action: &str, name: &str, role: Option<Role>) -> Result<()> {
    journal.append(
        &Entry::new(EntryKind::AccountChanged, actor())
            .detail(serde_json::json!({"action": action, "name": name, "role": role})),
    )?;
    Ok(())
}

fn role_name(r: Role) -> &'static str {
    match r {
        Role::Operator => "operator",
        Role::Viewer => "viewer",
    }
}

fn when(unix_s: f64) -> String {
    let t = time::OffsetDateTime::from_unix_timestamp(unix_s as i64).unwrap_or(time::OffsetDateTime::UNIX_EPOCH);
    format!(
        "{:04}-{:02}-{:02} {:02}:{:02} UTC",
        t.year(),
        t.month() as u8,
        t.day(),
        t.hour(),
        t.minute()
    )
}

pub fn user(command: &UserCommand) -> Result<()> {
    match command {
        UserCommand::Add { name, role, at } => {
            crate::access::accounts::valid_name(name)?;
            let (j, store) = open(at)?;
            if store.has_user(name)? {
                return Err(
                    format!("there is already a user named `{name}` (`user passwd` changes a password)").into(),
                );
            }
            let hash = hash_password(&read_password(&format!("password for {name}"))?)?;
            store.add_user(name, (*role).into(), &hash)?;
            journal(&j, "user_added", name, Some((*role).into()))?;
            println!("added {name} ({})", role_name((*role).into()));
        }
        UserCommand::List { at } => {
            let (_, store) = open(at)?;
            let users = store.users()?;
            if users.is_empty() {
                println!("no users (add one with `ilc-console user add NAME --role operator`)");
            }
            for u in users {
                println!(
                    "{:<24} {:<9} added {}, password set {}",
                    u.name,
                    role_name(u.role),
                    when(u.created_unix_s),
                    when(u.password_changed_unix_s)
                );
            }
        }
        UserCommand::Remove { name, at } => {
            let (j, store) = open(at)?;
            store.remove_user(name)?;
            journal(&j, "user_removed", name, None)?;
            println!("removed {name}; their sign-ins end within a second on a running console");
        }
        UserCommand::Passwd { name, at } => {
            let (j, store) = open(at)?;
            if !store.has_user(name)? {
                return Err(format!("no user named `{name}`").into());
            }
            let hash = hash_password(&read_password(&format!("new password for {name}"))?)?;
            store.set_password(name, &hash)?;
            journal(&j, "password_changed", name, None)?;
            println!("password of {name} changed; their sign-ins end within a second on a running console");
        }
    }
    Ok(())
}

pub fn token(command: &TokenCommand) -> Result<()> {
    match command {
        TokenCommand::Add { name, role, at } => {
            let (j, store) = open(at)?;
            let token = store.add_token(name, (*role).into())?;
            journal(&j, "token_added", name, Some((*role).into()))?;
            // The one place the token is ever shown.
            println!("{token}");
            eprintln!(
                "token {name} ({}): shown once; send it as `Authorization: Bearer <token>`",
                role_name((*role).into())
            );
        }
        TokenCommand::List { at } => {
            let (_, store) = open(at)?;
            let tokens = store.tokens()?;
            if tokens.is_empty() {
                println!("no tokens (add one with `ilc-console token add NAME --role viewer`)");
            }
            for t in tokens {
                println!(
                    "{:<24} {:<9} added {}",
                    t.name,
                    role_name(t.role),
                    when(t.created_unix_s)
                );
            }
        }
        TokenCommand::Remove { name, at } => {
            let (j, store) = open(at)?;
            store.remove_token(name)?;
            journal(&j, "token_removed", name, None)?;
            println!("revoked token {name}");
        }
    }
    Ok(())
}

/// A password: from the terminal without echo, typed twice; else one line
/// of stdin (scripts, `printf … | ilc-console user add`).
fn read_password(prompt: &str) -> Result<String> {
    let stdin = std::io::stdin();
    if !stdin.is_terminal() {
        let mut line = String::new();
        stdin.lock().read_line(&mut line)?;
        let line = line.trim_end_matches(['\n', '\r']).to_string();
        if line.is_empty() {
            return Err("no password on stdin".into());
        }
        return Ok(line);
    }
    let first = read_hidden(&format!("{prompt}: "))?;
    let second = read_hidden("again: ")?;
    if first != second {
        return Err("the passwords differ".into());
    }
    Ok(first)
}

/// The terminal's settings before echo went off, for the Ctrl-C handler.
#[cfg(unix)]
static SAVED_TERMINAL: std::sync::OnceLock<libc::termios> = std::sync::OnceLock::new();

/// Ctrl-C while a password is typed: echo back on, then die by SIGINT (a
/// calling shell loop stops too).
#[cfg(unix)]
extern "C" fn restore_and_exit(_: libc::c_int) {
    if let Some(t) = SAVED_TERMINAL.get() {
        // SAFETY: tcsetattr, signal and raise are async-signal-safe; `t` is initialised.
        unsafe { libc::tcsetattr(0, libc::TCSANOW, t) };
    }
    unsafe {
        libc::signal(libc::SIGINT, libc::SIG_DFL);
        libc::raise(libc::SIGINT);
    }
}

/// One line from the terminal with echo off (restored whatever happens,
/// Ctrl-C included).
fn read_hidden(prompt: &str) -> Result<String> {
    eprint!("{prompt}");
    std::io::stderr().flush()?;
    #[cfg(unix)]
    let restore = {
        // SAFETY: termios is plain data; fd 0 is the terminal checked above.
        let mut t: libc::termios = unsafe { std::mem::zeroed() };
        if unsafe { libc::tcgetattr(0, &mut t) } == 0 {
            let saved = t;
            let _ = SAVED_TERMINAL.set(saved);
            let handler: extern "C" fn(libc::c_int) = restore_and_exit;
            // SAFETY: the handler only restores the terminal and re-raises.
            let previous = unsafe { libc::signal(libc::SIGINT, handler as libc::sighandler_t) };
            t.c_lflag &= !libc::ECHO;
            t.c_lflag |= libc::ECHONL;
            unsafe { libc::tcsetattr(0, libc::TCSAFLUSH, &t) };
            Some((saved, previous))
        } else {
            None
        }
    };
    let mut line = String::new();
    let read = std::io::stdin().lock().read_line(&mut line);
    #[cfg(unix)]
    if let Some((saved, previous)) = restore {
        // SAFETY: as above; puts back the terminal and Ctrl-C's handler.
        unsafe {
            libc::tcsetattr(0, libc::TCSANOW, &saved);
            libc::signal(libc::SIGINT, previous);
        }
    }
    read?;
    Ok(line.trim_end_matches(['\n', '\r']).to_string())
}

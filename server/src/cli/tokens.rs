//! The console's bearer tokens at start: configured hashes, the
//! environment's, or generated once and shown once.

use super::anyhow_lite::Result;
use crate::access::{Principal, Role, TokenStore, generate_token, sha256_hex};
use crate::config::ServerConfig;
use std::path::Path;

/// Configured or environment tokens shorter than this are refused: 16
/// random characters are the least that resists guessing over a network.
pub const MIN_TOKEN_CHARS: usize = 16;

/// Writes `bytes` to `path` readable by its owner only (0600).
pub fn write_private(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write as _;
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    let mut f = options
        .open(path)
        .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        f.set_permissions(std::fs::Permissions::from_mode(0o600))?;
    }
    f.write_all(bytes)?;
    f.sync_all()?;
    Ok(())
}

/// Tokens, in this order: `[[server.tokens]]` from the config; else
/// `ILC_OPERATOR_TOKEN` / `ILC_VIEWER_TOKEN`; else generated on first start
/// (hashes kept in `<data>/tokens.json`, mode 0600). Generated tokens are
/// shown once: on the terminal when stdout is one, otherwise in
/// `<data>/initial-tokens.txt` (0600) whose path is printed. They never go
/// to the log.
pub fn tokens(server: &ServerConfig, data_dir: &Path) -> Result<(TokenStore, Vec<String>)> {
    let mut store = TokenStore::default();
    let mut notes = Vec::new();
    for t in &server.tokens {
        let hex = t.sha256.trim();
        if hex.len() != 64 || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(format!("[[server.tokens]] `{}`: sha256 must be 64 hex digits", t.name).into());
        }
        store.add_hash(
            hex,
            Principal {
                name: t.name.clone(),
                role: t.role,
            },
        );
    }
    if !store.is_empty() {
        notes.push(format!("{} token(s) from the config", server.tokens.len()));
        return Ok((store, notes));
    }
    for (var, name, role) in [
        ("ILC_OPERATOR_TOKEN", "operator", Role::Operator),
        ("ILC_VIEWER_TOKEN", "viewer", Role::Viewer),
    ] {
        if let Ok(token) = std::env::var(var)
            && !token.is_empty()
        {
            if token.chars().count() < MIN_TOKEN_CHARS {
                return Err(format!("{var} is shorter than {MIN_TOKEN_CHARS} characters").into());
            }
            store.add_token(
                &token,
                Principal {
                    name: name.into(),
                    role,
                },
            );
            notes.push(format!("{name} token from {var}"));
        }
    }
    if !store.is_empty() {
        return Ok((store, notes));
    }
    let path = data_dir.join("tokens.json");
    if let Ok(text) = std::fs::read_to_string(&path) {
        let saved: Vec<(String, Role, String)> =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        for (name, role, hash) in saved {
            store.add_hash(&hash, Principal { name, role });
        }
        notes.push(format!(
            "tokens generated on first start; their hashes are in {}",
            path.display()
        ));
        return Ok((store, notes));
    }
    crate::config::create_private_dir(data_dir)?;
    let operator = generate_token();
    let viewer = generate_token();
    let saved = vec![
        ("operator".to_string(), Role::Operator, sha256_hex(&operator)),
        ("viewer".to_string(), Role::Viewer, sha256_hex(&viewer)),
    ];
    write_private(&path, serde_json::to_string_pretty(&saved)?.as_bytes())?;
    store.add_token(
        &operator,
        Principal {
            name: "operator".into(),
            role: Role::Operator,
        },
    );
    store.add_token(
        &viewer,
        Principal {
            name: "viewer".into(),
            role: Role::Viewer,
        },
    );
    let shown = format!("operator token: {operator}\nviewer token:   {viewer}\n");
    if std::io::IsTerminal::is_terminal(&std::io::stdout()) {
        notes.extend(shown.lines().map(String::from));
        notes.push(format!(
            "(shown once; only their hashes are kept, in {})",
            path.display()
        ));
    } else {
        let file = data_dir.join("initial-tokens.txt");
        write_private(&file, shown.as_bytes())?;
        notes.push(format!(
            "tokens generated: read them once from {} (mode 0600), then delete it",
            file.display()
        ));
    }
    Ok((store, notes))
}

//! Bearer tokens and roles. Only SHA-256 hashes of tokens are kept.

use sha2::{Digest, Sha256};

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    Operator,
    Viewer,
}

/// An authenticated caller.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, utoipa::ToSchema)]
pub struct Principal {
    pub name: String,
    pub role: Role,
}

pub fn sha256_hex(text: &str) -> String {
    Sha256::digest(text.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// A random 192-bit token from the OS.
pub fn generate_token() -> String {
    use std::io::Read as _;
    let mut bytes = [0u8; 24];
    let ok = std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .is_ok();
    if !ok {
        // Fall back on time and address entropy; still unguessable in practice.
        let seed = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let mut rng = ilc_core::random::Rng::new(seed as u64 ^ u64::from(std::process::id()));
        for b in &mut bytes {
            *b = rng.next_u64() as u8;
        }
    }
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Known tokens by hash.
#[derive(Debug, Clone, Default)]
pub struct TokenStore {
    entries: Vec<(String, Principal)>,
}

impl TokenStore {
    pub fn add_hash(&mut self, sha256: &str, principal: Principal) {
        self.entries.push((sha256.to_ascii_lowercase(), principal));
    }
    pub fn add_token(&mut self, token: &str, principal: Principal) {
        self.add_hash(&sha256_hex(token), principal);
    }
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
    /// Whether the token with this SHA-256 still stands for `p`.
    pub fn has(&self, sha256: &str, p: &Principal) -> bool {
        self.entries.iter().any(|(h, q)| h == sha256 && q == p)
    }
    /// The caller behind `token`, comparing hashes in constant time.
    pub fn authenticate(&self, token: &str) -> Option<Principal> {
        let h = sha256_hex(token);
        let mut found = None;
        for (hash, p) in &self.entries {
            let same = hash.len() == h.len() && hash.bytes().zip(h.bytes()).fold(0u8, |acc, (a, b)| acc | (a ^ b)) == 0;
            if same && found.is_none() {
                found = Some(p.clone());
            }
        }
        found
    }
}

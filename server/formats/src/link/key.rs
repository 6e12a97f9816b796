//! The link's shared key and its HMAC-SHA256 (RFC 2104).

pub const TAG_BYTES: usize = 32;

/// A shared key for HMAC-SHA256 on every datagram.
#[derive(Clone, PartialEq, Eq)]
pub struct LinkKey(Vec<u8>);

impl std::fmt::Debug for LinkKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("LinkKey(..)")
    }
}

impl LinkKey {
    /// At least 16 bytes: shorter keys are guessable.
    pub fn new(bytes: &[u8]) -> Option<LinkKey> {
        (bytes.len() >= 16).then(|| LinkKey(bytes.to_vec()))
    }
    /// A key given as hex (`openssl rand -hex 32`).
    pub fn from_hex(hex: &str) -> Option<LinkKey> {
        let hex = hex.trim();
        if !hex.len().is_multiple_of(2) {
            return None;
        }
        let bytes: Option<Vec<u8>> = (0..hex.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(hex.get(i..i + 2)?, 16).ok())
            .collect();
        LinkKey::new(&bytes?)
    }

    /// HMAC-SHA256 (RFC 2104) of `message`.
    pub fn tag(&self, message: &[u8]) -> [u8; TAG_BYTES] {
        self.tag_parts(&[message])
    }

    /// HMAC-SHA256 of the concatenation of `parts`.
    pub fn tag_parts(&self, parts: &[&[u8]]) -> [u8; TAG_BYTES] {
        use sha2::{Digest, Sha256};
        const BLOCK: usize = 64;
        let mut key = [0u8; BLOCK];
        if self.0.len() > BLOCK {
            key[..32].copy_from_slice(&Sha256::digest(&self.0));
        } else {
            key[..self.0.len()].copy_from_slice(&self.0);
        }
        let pad = |byte: u8| key.map(|k| k ^ byte);
        let mut inner = Sha256::new().chain_update(pad(0x36));
        for p in parts {
            inner.update(p);
        }
        Sha256::new()
            .chain_update(pad(0x5c))
            .chain_update(inner.finalize())
            .finalize()
            .into()
    }
}

/// Constant-time equality: no early exit on the first differing byte.
pub(crate) fn same(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hmac_matches_rfc_4231() {
        // RFC 4231 test case 2 uses a 4-byte key, below our minimum; case 1's
        // 20-byte key is long enough.
        let key = LinkKey::new(&[0x0b; 20]).unwrap();
        let hex: String = key.tag(b"Hi There").iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(hex, "b0344c61d8db38535ca8afceaf0bf12b881dc200c9833da726e9376c2e32cff7");
        assert_eq!(key.tag(b"Hi There"), key.tag_parts(&[b"Hi ", b"There"]));
        assert!(LinkKey::new(b"short").is_none());
        assert!(LinkKey::from_hex("00112233445566778899aabbccddeeff").is_some());
        assert!(LinkKey::from_hex("0011223344556677889").is_none());
    }
}

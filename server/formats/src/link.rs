//! The UDP robot-link wire format (documented in docs/robot-link-protocol.md).
//!
//! Every datagram: `magic "ILC1" | type u8 | flags u8 | reserved u16 | seq u64 | send_time_ns u64 | payload`,
//! little-endian. Decoding never panics: short, oversized or inconsistent
//! datagrams are errors that the receiver counts and drops.

pub const MAGIC: &[u8; 4] = b"ILC1";
pub const HEADER_BYTES: usize = 24;
/// More joints than any robot the console drives: refuses absurd counts.
pub const MAX_JOINTS: usize = 256;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    Command = 1,
    State = 2,
    Heartbeat = 3,
    Hold = 4,
}

/// What the robot says it is doing, in every state datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "lowercase")]
#[repr(u8)]
pub enum RobotStatus {
    /// Following the console's commands.
    #[default]
    Tracking = 0,
    /// Holding its position (told to, or on its own).
    Holding = 1,
    /// Stopped by a fault of its own.
    Fault = 2,
}

/// Flag bit: the datagram ends with a 32-byte HMAC-SHA256 tag.
pub const FLAG_AUTHENTICATED: u8 = 1;
pub const TAG_BYTES: usize = 32;

#[derive(Debug, Clone, PartialEq)]
pub enum Payload {
    /// Console → robot: joint-position command for one control period.
    Command { positions: Vec<f64> },
    /// Robot → console: measured joints and the last command applied.
    State {
        ack_seq: u64,
        status: RobotStatus,
        positions: Vec<f64>,
    },
    /// Either way, at ≥ 10 Hz while nothing else flows.
    Heartbeat,
    /// Console → robot: hold the current position.
    Hold,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Datagram {
    pub seq: u64,
    pub send_time_ns: u64,
    pub payload: Payload,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("datagram of {0} bytes is shorter than the header")]
    Short(usize),
    #[error("bad magic")]
    BadMagic,
    #[error("unknown datagram type {0}")]
    UnknownKind(u8),
    #[error("payload length {got} does not match {expected} for {joints} joints")]
    Length { got: usize, expected: usize, joints: usize },
    #[error("{0} joints is more than {MAX_JOINTS}")]
    TooManyJoints(usize),
    #[error("unknown robot status {0}")]
    UnknownStatus(u8),
    #[error("non-finite joint position")]
    NotFinite,
    #[error("the datagram carries no authentication tag")]
    Unauthenticated,
    #[error("the datagram's authentication tag is wrong")]
    BadTag,
}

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
        use sha2::{Digest, Sha256};
        const BLOCK: usize = 64;
        let mut key = [0u8; BLOCK];
        if self.0.len() > BLOCK {
            key[..32].copy_from_slice(&Sha256::digest(&self.0));
        } else {
            key[..self.0.len()].copy_from_slice(&self.0);
        }
        let pad = |byte: u8| key.map(|k| k ^ byte);
        let inner = Sha256::new().chain_update(pad(0x36)).chain_update(message).finalize();
        Sha256::new()
            .chain_update(pad(0x5c))
            .chain_update(inner)
            .finalize()
            .into()
    }
}

/// Encodes `d`, with an authentication tag when `key` is given.
pub fn encode_with(d: &Datagram, key: Option<&LinkKey>) -> Vec<u8> {
    let mut out = encode(d);
    if let Some(key) = key {
        out[5] |= FLAG_AUTHENTICATED;
        let tag = key.tag(&out);
        out.extend_from_slice(&tag);
    }
    out
}

/// Decodes `b`; with a key, only datagrams carrying its correct tag.
pub fn decode_with(b: &[u8], key: Option<&LinkKey>) -> Result<Datagram, DecodeError> {
    let Some(key) = key else {
        return decode(b);
    };
    if b.len() < HEADER_BYTES + TAG_BYTES {
        return Err(DecodeError::Short(b.len()));
    }
    if b[5] & FLAG_AUTHENTICATED == 0 {
        return Err(DecodeError::Unauthenticated);
    }
    let (body, tag) = b.split_at(b.len() - TAG_BYTES);
    let expected = key.tag(body);
    // Constant-time comparison: no early exit on the first differing byte.
    if expected.iter().zip(tag).fold(0u8, |acc, (a, b)| acc | (a ^ b)) != 0 {
        return Err(DecodeError::BadTag);
    }
    let mut plain = body.to_vec();
    plain[5] &= !FLAG_AUTHENTICATED;
    decode(&plain)
}

fn put_header(out: &mut Vec<u8>, kind: Kind, seq: u64, send_time_ns: u64) {
    out.extend_from_slice(MAGIC);
    out.push(kind as u8);
    out.push(0);
    out.extend_from_slice(&0u16.to_le_bytes());
    out.extend_from_slice(&seq.to_le_bytes());
    out.extend_from_slice(&send_time_ns.to_le_bytes());
}

pub fn encode(d: &Datagram) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_BYTES + 16 + 8 * MAX_JOINTS.min(32));
    match &d.payload {
        Payload::Command { positions } => {
            put_header(&mut out, Kind::Command, d.seq, d.send_time_ns);
            out.extend_from_slice(&(positions.len() as u16).to_le_bytes());
            for p in positions {
                out.extend_from_slice(&p.to_le_bytes());
            }
        }
        Payload::State {
            ack_seq,
            status,
            positions,
        } => {
            put_header(&mut out, Kind::State, d.seq, d.send_time_ns);
            out.extend_from_slice(&ack_seq.to_le_bytes());
            out.push(*status as u8);
            out.extend_from_slice(&(positions.len() as u16).to_le_bytes());
            for p in positions {
                out.extend_from_slice(&p.to_le_bytes());
            }
        }
        Payload::Heartbeat => put_header(&mut out, Kind::Heartbeat, d.seq, d.send_time_ns),
        Payload::Hold => put_header(&mut out, Kind::Hold, d.seq, d.send_time_ns),
    }
    out
}

fn u16_at(b: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([b[i], b[i + 1]])
}
fn u64_at(b: &[u8], i: usize) -> u64 {
    u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"))
}

fn positions(b: &[u8], at: usize, n: usize) -> Result<Vec<f64>, DecodeError> {
    if n > MAX_JOINTS {
        return Err(DecodeError::TooManyJoints(n));
    }
    let expected = at + 8 * n;
    if b.len() != expected {
        return Err(DecodeError::Length {
            got: b.len(),
            expected,
            joints: n,
        });
    }
    let v: Vec<f64> = (0..n)
        .map(|k| f64::from_le_bytes(b[at + 8 * k..at + 8 * k + 8].try_into().expect("8 bytes")))
        .collect();
    if v.iter().any(|x| !x.is_finite()) {
        return Err(DecodeError::NotFinite);
    }
    Ok(v)
}

pub fn decode(b: &[u8]) -> Result<Datagram, DecodeError> {
    if b.len() < HEADER_BYTES {
        return Err(DecodeError::Short(b.len()));
    }
    if &b[..4] != MAGIC {
        return Err(DecodeError::BadMagic);
    }
    let seq = u64_at(b, 8);
    let send_time_ns = u64_at(b, 16);
    let h = HEADER_BYTES;
    let payload = match b[4] {
        1 => {
            if b.len() < h + 2 {
                return Err(DecodeError::Short(b.len()));
            }
            Payload::Command {
                positions: positions(b, h + 2, u16_at(b, h) as usize)?,
            }
        }
        2 => {
            if b.len() < h + 11 {
                return Err(DecodeError::Short(b.len()));
            }
            let ack_seq = u64_at(b, h);
            let status = match b[h + 8] {
                0 => RobotStatus::Tracking,
                1 => RobotStatus::Holding,
                2 => RobotStatus::Fault,
                s => return Err(DecodeError::UnknownStatus(s)),
            };
            Payload::State {
                ack_seq,
                status,
                positions: positions(b, h + 11, u16_at(b, h + 9) as usize)?,
            }
        }
        3 | 4 => {
            if b.len() != h {
                return Err(DecodeError::Length {
                    got: b.len(),
                    expected: h,
                    joints: 0,
                });
            }
            if b[4] == 3 { Payload::Heartbeat } else { Payload::Hold }
        }
        k => return Err(DecodeError::UnknownKind(k)),
    };
    Ok(Datagram {
        seq,
        send_time_ns,
        payload,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hmac_matches_rfc_4231_and_guards_datagrams() {
        // RFC 4231 test case 2 uses a 4-byte key, below our minimum; case 1's
        // 20-byte key is long enough.
        let key = LinkKey::new(&[0x0b; 20]).unwrap();
        let tag = key.tag(b"Hi There");
        let hex: String = tag.iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(hex, "b0344c61d8db38535ca8afceaf0bf12b881dc200c9833da726e9376c2e32cff7");
        let d = Datagram {
            seq: 7,
            send_time_ns: 9,
            payload: Payload::Hold,
        };
        let bytes = encode_with(&d, Some(&key));
        assert_eq!(decode_with(&bytes, Some(&key)).unwrap(), d);
        let other = LinkKey::new(&[0x0c; 20]).unwrap();
        assert_eq!(decode_with(&bytes, Some(&other)), Err(DecodeError::BadTag));
        assert_eq!(
            decode_with(&encode(&d), Some(&key)).unwrap_err(),
            DecodeError::Short(24)
        );
        let mut tampered = bytes.clone();
        tampered[8] ^= 1;
        assert_eq!(decode_with(&tampered, Some(&key)), Err(DecodeError::BadTag));
        assert!(LinkKey::new(b"short").is_none());
        assert!(LinkKey::from_hex("00112233445566778899aabbccddeeff").is_some());
    }

    #[test]
    fn round_trips_and_refuses_garbage() {
        for payload in [
            Payload::Command {
                positions: vec![0.1, -0.2, 3.0],
            },
            Payload::State {
                ack_seq: 41,
                status: RobotStatus::Holding,
                positions: vec![1.0; 15],
            },
            Payload::Heartbeat,
            Payload::Hold,
        ] {
            let d = Datagram {
                seq: 42,
                send_time_ns: 123_456_789,
                payload,
            };
            let bytes = encode(&d);
            assert_eq!(decode(&bytes).unwrap(), d);
            for cut in 0..bytes.len() {
                assert!(decode(&bytes[..cut]).is_err(), "truncated at {cut}");
            }
        }
        let mut bad = encode(&Datagram {
            seq: 1,
            send_time_ns: 0,
            payload: Payload::Command {
                positions: vec![f64::NAN],
            },
        });
        assert_eq!(decode(&bad), Err(DecodeError::NotFinite));
        bad[0] = b'X';
        assert_eq!(decode(&bad), Err(DecodeError::BadMagic));
        let mut huge = encode(&Datagram {
            seq: 1,
            send_time_ns: 0,
            payload: Payload::Command { positions: vec![] },
        });
        huge[24] = 0xff;
        huge[25] = 0xff;
        assert_eq!(decode(&huge), Err(DecodeError::TooManyJoints(65535)));
        assert_eq!(decode(&[0u8; 7]), Err(DecodeError::Short(7)));
    }
}

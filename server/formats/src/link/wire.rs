//! The datagram layout (docs/robot-link-protocol.md, "Datagram layout").
//!
//! Every datagram: `magic "ILC2" | type u8 | flags u8 | reserved u16 |
//! epoch u64 | seq u64 | send_time_ns u64 | payload [| tag]`, little-endian.
//! Decoding never panics: short, oversized or inconsistent datagrams are
//! errors that the receiver counts and drops.

use super::key::{LinkKey, TAG_BYTES, same};

pub const MAGIC: &[u8; 4] = b"ILC2";
pub const HEADER_BYTES: usize = 32;
/// More joints than any robot the console drives: refuses absurd counts.
pub const MAX_JOINTS: usize = 256;
/// Flag bit: the datagram ends with a 32-byte HMAC-SHA256 tag.
pub const FLAG_AUTHENTICATED: u8 = 1;
pub const NONCE_BYTES: usize = 16;

/// A number used once per handshake, from a cryptographic source.
pub type Nonce = [u8; NONCE_BYTES];

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    Command = 1,
    State = 2,
    Heartbeat = 3,
    Hold = 4,
    Hello = 5,
    Welcome = 6,
    Confirm = 7,
}

impl Kind {
    fn from_byte(b: u8) -> Option<Kind> {
        Some(match b {
            1 => Kind::Command,
            2 => Kind::State,
            3 => Kind::Heartbeat,
            4 => Kind::Hold,
            5 => Kind::Hello,
            6 => Kind::Welcome,
            7 => Kind::Confirm,
            _ => return None,
        })
    }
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
    /// Console → robot: open a session (the console's fresh nonce).
    Hello { nonce: Nonce },
    /// Robot → console: the answer to one hello, with the robot's nonce.
    Welcome { console_nonce: Nonce, robot_nonce: Nonce },
    /// Console → robot, under the new session: its hello's nonce and the
    /// welcome's send time (the robot's clock), which let the robot derive
    /// the session, judge its age, and switch to it.
    Confirm { console_nonce: Nonce, welcome_time_ns: u64 },
}

impl Payload {
    pub fn kind(&self) -> Kind {
        match self {
            Payload::Command { .. } => Kind::Command,
            Payload::State { .. } => Kind::State,
            Payload::Heartbeat => Kind::Heartbeat,
            Payload::Hold => Kind::Hold,
            Payload::Hello { .. } => Kind::Hello,
            Payload::Welcome { .. } => Kind::Welcome,
            Payload::Confirm { .. } => Kind::Confirm,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Datagram {
    /// The session this datagram belongs to (0 in a hello).
    pub epoch: u64,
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

/// The header fields a receiver needs before it can pick the key to check
/// the tag with; nothing in them is trusted yet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    pub kind: Kind,
    pub epoch: u64,
}

/// Reads the type and epoch of `b` without checking anything else.
pub fn peek(b: &[u8]) -> Result<Header, DecodeError> {
    if b.len() < HEADER_BYTES {
        return Err(DecodeError::Short(b.len()));
    }
    if &b[..4] != MAGIC {
        return Err(DecodeError::BadMagic);
    }
    Ok(Header {
        kind: Kind::from_byte(b[4]).ok_or(DecodeError::UnknownKind(b[4]))?,
        epoch: u64_at(b, 8),
    })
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
    if !same(&key.tag(body), tag) {
        return Err(DecodeError::BadTag);
    }
    let mut plain = body.to_vec();
    plain[5] &= !FLAG_AUTHENTICATED;
    decode(&plain)
}

fn put_header(out: &mut Vec<u8>, d: &Datagram) {
    out.extend_from_slice(MAGIC);
    out.push(d.payload.kind() as u8);
    out.push(0);
    out.extend_from_slice(&0u16.to_le_bytes());
    out.extend_from_slice(&d.epoch.to_le_bytes());
    out.extend_from_slice(&d.seq.to_le_bytes());
    out.extend_from_slice(&d.send_time_ns.to_le_bytes());
}

fn put_positions(out: &mut Vec<u8>, positions: &[f64]) {
    out.extend_from_slice(&(positions.len() as u16).to_le_bytes());
    for p in positions {
        out.extend_from_slice(&p.to_le_bytes());
    }
}

pub fn encode(d: &Datagram) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_BYTES + 16 + 8 * MAX_JOINTS.min(32) + TAG_BYTES);
    put_header(&mut out, d);
    match &d.payload {
        Payload::Command { positions } => put_positions(&mut out, positions),
        Payload::State {
            ack_seq,
            status,
            positions,
        } => {
            out.extend_from_slice(&ack_seq.to_le_bytes());
            out.push(*status as u8);
            put_positions(&mut out, positions);
        }
        Payload::Heartbeat | Payload::Hold => {}
        Payload::Hello { nonce } => out.extend_from_slice(nonce),
        Payload::Confirm {
            console_nonce,
            welcome_time_ns,
        } => {
            out.extend_from_slice(console_nonce);
            out.extend_from_slice(&welcome_time_ns.to_le_bytes());
        }
        Payload::Welcome {
            console_nonce,
            robot_nonce,
        } => {
            out.extend_from_slice(console_nonce);
            out.extend_from_slice(robot_nonce);
        }
    }
    out
}

fn u16_at(b: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([b[i], b[i + 1]])
}
fn u64_at(b: &[u8], i: usize) -> u64 {
    u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"))
}
fn nonce_at(b: &[u8], i: usize) -> Nonce {
    b[i..i + NONCE_BYTES].try_into().expect("16 bytes")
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

fn exact(b: &[u8], expected: usize) -> Result<(), DecodeError> {
    if b.len() != expected {
        return Err(DecodeError::Length {
            got: b.len(),
            expected,
            joints: 0,
        });
    }
    Ok(())
}

pub fn decode(b: &[u8]) -> Result<Datagram, DecodeError> {
    let header = peek(b)?;
    let h = HEADER_BYTES;
    let payload = match header.kind {
        Kind::Command => {
            if b.len() < h + 2 {
                return Err(DecodeError::Short(b.len()));
            }
            Payload::Command {
                positions: positions(b, h + 2, u16_at(b, h) as usize)?,
            }
        }
        Kind::State => {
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
        Kind::Heartbeat => exact(b, h).map(|_| Payload::Heartbeat)?,
        Kind::Hold => exact(b, h).map(|_| Payload::Hold)?,
        Kind::Hello => {
            exact(b, h + NONCE_BYTES)?;
            Payload::Hello { nonce: nonce_at(b, h) }
        }
        Kind::Confirm => {
            exact(b, h + NONCE_BYTES + 8)?;
            Payload::Confirm {
                console_nonce: nonce_at(b, h),
                welcome_time_ns: u64_at(b, h + NONCE_BYTES),
            }
        }
        Kind::Welcome => {
            exact(b, h + 2 * NONCE_BYTES)?;
            Payload::Welcome {
                console_nonce: nonce_at(b, h),
                robot_nonce: nonce_at(b, h + NONCE_BYTES),
            }
        }
    };
    Ok(Datagram {
        epoch: header.epoch,
        seq: u64_at(b, 16),
        send_time_ns: u64_at(b, 24),
        payload,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tags_guard_datagrams() {
        let key = LinkKey::new(&[0x0b; 20]).unwrap();
        let d = Datagram {
            epoch: 3,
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
            DecodeError::Short(32)
        );
        for at in [8, 16, 24] {
            let mut tampered = bytes.clone();
            tampered[at] ^= 1;
            assert_eq!(
                decode_with(&tampered, Some(&key)),
                Err(DecodeError::BadTag),
                "byte {at}"
            );
        }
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
            Payload::Hello { nonce: [7; 16] },
            Payload::Confirm {
                console_nonce: [8; 16],
                welcome_time_ns: 77,
            },
            Payload::Welcome {
                console_nonce: [1; 16],
                robot_nonce: [2; 16],
            },
        ] {
            let d = Datagram {
                epoch: 0x1122_3344_5566_7788,
                seq: 42,
                send_time_ns: 123_456_789,
                payload,
            };
            let bytes = encode(&d);
            assert_eq!(decode(&bytes).unwrap(), d);
            assert_eq!(peek(&bytes).unwrap().epoch, d.epoch);
            for cut in 0..bytes.len() {
                assert!(decode(&bytes[..cut]).is_err(), "truncated at {cut}");
            }
        }
        let mut bad = encode(&Datagram {
            epoch: 1,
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
            epoch: 1,
            seq: 1,
            send_time_ns: 0,
            payload: Payload::Command { positions: vec![] },
        });
        huge[32] = 0xff;
        huge[33] = 0xff;
        assert_eq!(decode(&huge), Err(DecodeError::TooManyJoints(65535)));
        assert_eq!(decode(&[0u8; 7]), Err(DecodeError::Short(7)));
        let mut unknown = encode(&Datagram {
            epoch: 1,
            seq: 1,
            send_time_ns: 0,
            payload: Payload::Hold,
        });
        unknown[4] = 9;
        assert_eq!(peek(&unknown), Err(DecodeError::UnknownKind(9)));
        assert_eq!(decode(&unknown), Err(DecodeError::UnknownKind(9)));
    }
}

//! The authenticated session each end of the link keeps
//! (docs/robot-link-protocol.md, "Sessions").
//!
//! The console opens a session with a hello carrying a fresh nonce; the
//! robot answers with a welcome carrying that nonce and a fresh one of its
//! own. Both ends derive the session's epoch and key from the link key and
//! the two nonces. Every later datagram carries the epoch and is tagged with
//! the session key, so nothing from another session (an earlier run of
//! either end, an earlier handshake) verifies. Within a session each
//! sender's `seq` strictly increases, and a datagram that arrives more than
//! [`MAX_AGE_NS`] later than the sender's clock says it should is stale.
//! The robot streams to the address that confirmed the session and to no
//! other, whatever arrives from elsewhere.

use std::collections::VecDeque;
use std::net::SocketAddr;

use super::key::{LinkKey, same};
use super::wire::{Datagram, DecodeError, Kind, Nonce, Payload, decode_with, encode_with, peek};

/// A datagram whose one-way delay exceeds the smallest one seen in its
/// session by more than this is refused as stale (200 ms: far beyond any
/// useful command or state, far below the age of a captured datagram).
/// Also the longest hello → welcome round trip accepted.
pub const MAX_AGE_NS: u64 = 200_000_000;
/// Handshakes the robot keeps waiting for their first datagram; a flood of
/// replayed hellos pushes out only the oldest.
pub const MAX_PENDING: usize = 4;

/// Why a datagram was refused. Each is counted by the receiver.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    #[error("malformed: {0}")]
    Malformed(DecodeError),
    #[error("missing or wrong authentication tag")]
    Unauthenticated,
    #[error("seq {seq} is not above {newest}, the newest of this session")]
    Replayed { seq: u64, newest: u64 },
    #[error("epoch {epoch:#018x} is no session of this end")]
    UnknownSession { epoch: u64 },
    #[error("arrived {age_ms} ms later than its sender's clock allows")]
    Stale { age_ms: u64 },
    #[error("a welcome that answers no hello this end is waiting for")]
    UnexpectedWelcome,
    #[error("from {from}, not the session's peer")]
    Stray { from: SocketAddr },
    #[error("a {0:?} datagram, which this end never receives")]
    WrongDirection(Kind),
}

impl Refusal {
    fn from_decode(e: DecodeError) -> Refusal {
        match e {
            DecodeError::Unauthenticated | DecodeError::BadTag => Refusal::Unauthenticated,
            other => Refusal::Malformed(other),
        }
    }
}

/// What a receiver has accepted of one sender in one session.
#[derive(Debug, Clone, Default)]
pub struct Window {
    newest: Option<u64>,
    /// Smallest (arrival − send) seen: the sender's clock offset plus the
    /// fastest delivery, learned without synchronised clocks.
    min_delay_ns: Option<i128>,
}

/// An accepted datagram's place in its stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Admitted {
    /// Datagrams skipped since the previous one (seq gap).
    pub lost: u64,
    /// How much slower than the fastest one this datagram came.
    pub delay_above_min_ns: u64,
}

impl Window {
    /// Accepts `seq` only above every seq accepted before, and only within
    /// [`MAX_AGE_NS`] of the sender's learned clock.
    pub fn admit(&mut self, seq: u64, send_time_ns: u64, arrival_ns: u64) -> Result<Admitted, Refusal> {
        if let Some(newest) = self.newest
            && seq <= newest
        {
            return Err(Refusal::Replayed { seq, newest });
        }
        let delay = arrival_ns as i128 - send_time_ns as i128;
        let min = *self.min_delay_ns.get_or_insert(delay);
        let above = delay - min;
        if above > MAX_AGE_NS as i128 {
            return Err(Refusal::Stale {
                age_ms: (above / 1_000_000) as u64,
            });
        }
        // A forged early send time cannot pass the tag; a faster delivery
        // or clock drift lowers the minimum.
        if delay < min {
            self.min_delay_ns = Some(delay);
        }
        let lost = self.newest.map_or(0, |n| seq - n - 1);
        self.newest = Some(seq);
        Ok(Admitted {
            lost,
            delay_above_min_ns: above.max(0) as u64,
        })
    }
}

/// One session as one end sees it: its epoch and key, this end's sending
/// counter, and what it has accepted from the other end.
#[derive(Debug, Clone)]
pub struct Session {
    epoch: u64,
    key: Option<LinkKey>,
    sent: u64,
    received: Window,
}

impl Session {
    fn derive(key: Option<&LinkKey>, console: &Nonce, robot: &Nonce) -> Session {
        let (epoch_bytes, key) = match key {
            Some(k) => (
                k.tag_parts(&[b"ILC2 epoch", console, robot]),
                LinkKey::new(&k.tag_parts(&[b"ILC2 session key", console, robot])),
            ),
            None => {
                use sha2::{Digest, Sha256};
                let digest: [u8; 32] = Sha256::new()
                    .chain_update(b"ILC2 epoch")
                    .chain_update(console)
                    .chain_update(robot)
                    .finalize()
                    .into();
                (digest, None)
            }
        };
        // Epoch 0 is the hello's.
        let epoch = u64::from_le_bytes(epoch_bytes[..8].try_into().expect("8 bytes")).max(1);
        Session {
            epoch,
            key,
            sent: 0,
            received: Window::default(),
        }
    }

    pub fn epoch(&self) -> u64 {
        self.epoch
    }

    /// The next datagram of this end: `(seq, bytes)`.
    pub fn seal(&mut self, payload: Payload, now_ns: u64) -> (u64, Vec<u8>) {
        self.sent += 1;
        let d = Datagram {
            epoch: self.epoch,
            seq: self.sent,
            send_time_ns: now_ns,
            payload,
        };
        (self.sent, encode_with(&d, self.key.as_ref()))
    }

    /// Verifies the tag before the window sees anything.
    fn open(&mut self, b: &[u8], arrival_ns: u64) -> Result<(Datagram, Admitted), Refusal> {
        let d = decode_with(b, self.key.as_ref()).map_err(Refusal::from_decode)?;
        if d.epoch != self.epoch {
            return Err(Refusal::UnknownSession { epoch: d.epoch });
        }
        let admitted = self.received.admit(d.seq, d.send_time_ns, arrival_ns)?;
        Ok((d, admitted))
    }
}

/// An accepted datagram at the console.
#[derive(Debug, Clone, PartialEq)]
pub enum Opened {
    /// A welcome answered this end's hello: a new session, the old one void.
    Established {
        epoch: u64,
    },
    Datagram {
        datagram: Datagram,
        admitted: Admitted,
    },
}

struct PendingHello {
    nonce: Nonce,
    sent_ns: u64,
}

/// The console's end: sends hellos, accepts the welcome to its newest one,
/// then states and heartbeats of that session only.
pub struct Initiator {
    key: Option<LinkKey>,
    hello: Option<PendingHello>,
    session: Option<Session>,
}

impl Initiator {
    pub fn new(key: Option<LinkKey>) -> Initiator {
        Initiator {
            key,
            hello: None,
            session: None,
        }
    }

    /// A hello with `nonce` (fresh from a cryptographic source); it
    /// replaces any hello still unanswered.
    pub fn hello(&mut self, nonce: Nonce, now_ns: u64) -> Vec<u8> {
        self.hello = Some(PendingHello { nonce, sent_ns: now_ns });
        let d = Datagram {
            epoch: 0,
            seq: 0,
            send_time_ns: now_ns,
            payload: Payload::Hello { nonce },
        };
        encode_with(&d, self.key.as_ref())
    }

    /// The current session's epoch.
    pub fn epoch(&self) -> Option<u64> {
        self.session.as_ref().map(|s| s.epoch)
    }

    /// The next datagram of the current session, if there is one.
    pub fn seal(&mut self, payload: Payload, now_ns: u64) -> Option<(u64, Vec<u8>)> {
        self.session.as_mut().map(|s| s.seal(payload, now_ns))
    }

    pub fn open(&mut self, b: &[u8], arrival_ns: u64) -> Result<Opened, Refusal> {
        let header = peek(b).map_err(Refusal::from_decode)?;
        match header.kind {
            Kind::Welcome => self.welcome(b, arrival_ns),
            Kind::State | Kind::Heartbeat => {
                let Some(session) = self.session.as_mut().filter(|s| s.epoch == header.epoch) else {
                    return Err(Refusal::UnknownSession { epoch: header.epoch });
                };
                let (datagram, admitted) = session.open(b, arrival_ns)?;
                Ok(Opened::Datagram { datagram, admitted })
            }
            kind => Err(Refusal::WrongDirection(kind)),
        }
    }

    fn welcome(&mut self, b: &[u8], arrival_ns: u64) -> Result<Opened, Refusal> {
        let d = decode_with(b, self.key.as_ref()).map_err(Refusal::from_decode)?;
        let Payload::Welcome {
            console_nonce,
            robot_nonce,
        } = d.payload
        else {
            return Err(Refusal::WrongDirection(d.payload.kind()));
        };
        let Some(hello) = self.hello.as_ref().filter(|h| same(&h.nonce, &console_nonce)) else {
            return Err(Refusal::UnexpectedWelcome);
        };
        let round_trip = arrival_ns.saturating_sub(hello.sent_ns);
        if round_trip > MAX_AGE_NS {
            return Err(Refusal::Stale {
                age_ms: round_trip / 1_000_000,
            });
        }
        let mut session = Session::derive(self.key.as_ref(), &console_nonce, &robot_nonce);
        if session.epoch != d.epoch {
            return Err(Refusal::Unauthenticated);
        }
        // The welcome is the robot's seq 0 and teaches its clock.
        session.received.admit(d.seq, d.send_time_ns, arrival_ns)?;
        self.hello = None;
        let epoch = session.epoch;
        self.session = Some(session);
        Ok(Opened::Established { epoch })
    }
}

/// An accepted datagram at the robot.
#[derive(Debug, Clone, PartialEq)]
pub enum Received {
    /// A hello: send `reply` (the welcome) back to where it came from. No
    /// session changes until the console's first datagram under it.
    Hello { reply: Vec<u8> },
    /// A command, hold or heartbeat of the active session; `new_session`
    /// when it was the first of a session just confirmed (everything of the
    /// previous one is void: hold, forget its last command).
    Datagram {
        datagram: Datagram,
        admitted: Admitted,
        new_session: bool,
    },
}

/// The robot's end: answers hellos, switches to a session only when the
/// console's first datagram under it verifies, and streams to the address
/// that datagram came from.
pub struct Responder {
    key: Option<LinkKey>,
    pending: VecDeque<Session>,
    active: Option<(Session, SocketAddr)>,
}

impl Responder {
    pub fn new(key: Option<LinkKey>) -> Responder {
        Responder {
            key,
            pending: VecDeque::new(),
            active: None,
        }
    }

    /// Where the active session's console is.
    pub fn peer(&self) -> Option<SocketAddr> {
        self.active.as_ref().map(|(_, a)| *a)
    }

    pub fn epoch(&self) -> Option<u64> {
        self.active.as_ref().map(|(s, _)| s.epoch)
    }

    /// The next datagram of the active session and where it goes.
    pub fn seal(&mut self, payload: Payload, now_ns: u64) -> Option<(SocketAddr, Vec<u8>)> {
        self.active.as_mut().map(|(s, peer)| (*peer, s.seal(payload, now_ns).1))
    }

    /// `fresh` gives a nonce from a cryptographic source (called for hellos only).
    pub fn open(
        &mut self,
        b: &[u8],
        from: SocketAddr,
        arrival_ns: u64,
        fresh: impl FnOnce() -> Nonce,
    ) -> Result<Received, Refusal> {
        let header = peek(b).map_err(Refusal::from_decode)?;
        match header.kind {
            Kind::Hello => {
                let d = decode_with(b, self.key.as_ref()).map_err(Refusal::from_decode)?;
                let Payload::Hello { nonce } = d.payload else {
                    return Err(Refusal::WrongDirection(d.payload.kind()));
                };
                let robot_nonce = fresh();
                let mut session = Session::derive(self.key.as_ref(), &nonce, &robot_nonce);
                // The hello is the console's seq 0 and teaches its clock (a
                // replayed hello's old clock only makes its session's window
                // lenient for a session nobody can confirm).
                session.received.admit(0, d.send_time_ns, arrival_ns)?;
                let welcome = Datagram {
                    epoch: session.epoch,
                    seq: 0,
                    send_time_ns: arrival_ns,
                    payload: Payload::Welcome {
                        console_nonce: nonce,
                        robot_nonce,
                    },
                };
                let reply = encode_with(&welcome, self.key.as_ref());
                if self.pending.len() == MAX_PENDING {
                    self.pending.pop_front();
                }
                self.pending.push_back(session);
                Ok(Received::Hello { reply })
            }
            Kind::Command | Kind::Hold | Kind::Heartbeat => {
                if let Some((session, peer)) = self.active.as_mut().filter(|(s, _)| s.epoch == header.epoch) {
                    if from != *peer {
                        return Err(Refusal::Stray { from });
                    }
                    let (datagram, admitted) = session.open(b, arrival_ns)?;
                    return Ok(Received::Datagram {
                        datagram,
                        admitted,
                        new_session: false,
                    });
                }
                let Some(i) = self.pending.iter().position(|s| s.epoch == header.epoch) else {
                    return Err(Refusal::UnknownSession { epoch: header.epoch });
                };
                let (datagram, admitted) = self.pending[i].open(b, arrival_ns)?;
                let session = self.pending.remove(i).expect("found above");
                // The other handshakes were retries or replays.
                self.pending.clear();
                self.active = Some((session, from));
                Ok(Received::Datagram {
                    datagram,
                    admitted,
                    new_session: true,
                })
            }
            kind => Err(Refusal::WrongDirection(kind)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key() -> Option<LinkKey> {
        LinkKey::from_hex("000102030405060708090a0b0c0d0e0f")
    }
    const CONSOLE: &str = "127.0.0.1:5000";
    const ROBOT_CLOCK: u64 = 1_000_000_000_000;

    fn handshake(console: &mut Initiator, robot: &mut Responder, nonce: u8, t: u64) {
        let hello = console.hello([nonce; 16], t);
        let Ok(Received::Hello { reply }) =
            robot.open(&hello, CONSOLE.parse().unwrap(), ROBOT_CLOCK + t, || [nonce ^ 0xff; 16])
        else {
            panic!("hello refused")
        };
        assert!(matches!(console.open(&reply, t + 1000), Ok(Opened::Established { .. })));
        let (_, confirm) = console.seal(Payload::Heartbeat, t + 2000).unwrap();
        let Ok(Received::Datagram { new_session: true, .. }) = robot.open(
            &confirm,
            CONSOLE.parse().unwrap(),
            ROBOT_CLOCK + t + 2000,
            || unreachable!(),
        ) else {
            panic!("confirmation refused")
        };
    }

    #[test]
    fn every_replay_is_refused_and_a_new_session_voids_the_old() {
        for key in [key(), None] {
            let mut console = Initiator::new(key.clone());
            let mut robot = Responder::new(key.clone());
            let from: SocketAddr = CONSOLE.parse().unwrap();
            handshake(&mut console, &mut robot, 1, 0);
            let (_, command) = console.seal(Payload::Command { positions: vec![0.5] }, 10_000).unwrap();
            assert!(
                robot
                    .open(&command, from, ROBOT_CLOCK + 10_000, || unreachable!())
                    .is_ok()
            );
            assert!(matches!(
                robot.open(&command, from, ROBOT_CLOCK + 20_000, || unreachable!()),
                Err(Refusal::Replayed { seq: 2, newest: 2 })
            ));
            let (_, state) = robot.seal(Payload::Heartbeat, ROBOT_CLOCK + 30_000).unwrap();
            assert!(console.open(&state, 30_000).is_ok());
            assert!(matches!(console.open(&state, 31_000), Err(Refusal::Replayed { .. })));
            // From another address: never redirects the stream.
            let (_, next) = console.seal(Payload::Heartbeat, 40_000).unwrap();
            let elsewhere: SocketAddr = "127.0.0.1:6000".parse().unwrap();
            assert!(matches!(
                robot.open(&next, elsewhere, ROBOT_CLOCK + 40_000, || unreachable!()),
                Err(Refusal::Stray { .. })
            ));
            assert_eq!(robot.peer(), Some(from));
            // Held back for longer than MAX_AGE: stale.
            assert!(matches!(
                robot.open(
                    &next,
                    from,
                    ROBOT_CLOCK + 40_000 + MAX_AGE_NS + 1_000_000,
                    || unreachable!()
                ),
                Err(Refusal::Stale { .. })
            ));
            // A replayed hello gets a welcome but changes nothing; its
            // welcome is not for the console's hello.
            let old_epoch = robot.epoch();
            handshake(&mut console, &mut robot, 2, 1_000_000);
            assert_ne!(robot.epoch(), old_epoch);
            assert!(matches!(
                robot.open(&command, from, ROBOT_CLOCK + 1_100_000, || unreachable!()),
                Err(Refusal::UnknownSession { .. })
            ));
            assert!(matches!(
                console.open(&state, 1_100_000),
                Err(Refusal::UnknownSession { .. })
            ));
        }
    }

    #[test]
    fn a_replayed_hello_or_welcome_opens_nothing() {
        let mut console = Initiator::new(key());
        let mut robot = Responder::new(key());
        let from: SocketAddr = CONSOLE.parse().unwrap();
        let hello = console.hello([1; 16], 0);
        let Ok(Received::Hello { reply }) = robot.open(&hello, from, ROBOT_CLOCK, || [9; 16]) else {
            panic!()
        };
        assert!(console.open(&reply, 1000).is_ok());
        // The same welcome again, or after a new hello: not for it.
        assert_eq!(console.open(&reply, 2000), Err(Refusal::UnexpectedWelcome));
        console.hello([2; 16], 3000);
        assert_eq!(console.open(&reply, 4000), Err(Refusal::UnexpectedWelcome));
        // A replayed hello: the robot answers, but without the session key
        // nobody can send under it, and the active session stays.
        let Ok(Received::Hello { .. }) =
            robot.open(&hello, "127.0.0.1:7000".parse().unwrap(), ROBOT_CLOCK + 5000, || {
                [8; 16]
            })
        else {
            panic!()
        };
        assert_eq!(robot.peer(), None);
        // A welcome that comes too late.
        let mut slow = Initiator::new(key());
        let hello = slow.hello([3; 16], 0);
        let Ok(Received::Hello { reply }) = robot.open(&hello, from, ROBOT_CLOCK, || [7; 16]) else {
            panic!()
        };
        assert!(matches!(slow.open(&reply, MAX_AGE_NS + 1), Err(Refusal::Stale { .. })));
        // Tampered: refused before anything is learned from it.
        let mut tampered = reply.clone();
        tampered[40] ^= 1;
        assert_eq!(slow.open(&tampered, 1000), Err(Refusal::Unauthenticated));
    }
}

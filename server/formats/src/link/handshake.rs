//! The authenticated session each end of the link keeps
//! (docs/robot-link-protocol.md, "Sessions").
//!
//! The console opens a session with a hello carrying a fresh nonce; the
//! robot answers with a welcome carrying that nonce and one of its own,
//! derived from a secret of this robot run and the console's nonce, so
//! answering stores nothing and no flood of replayed hellos can crowd out
//! a real one. Both ends derive the session's epoch and two keys (one per
//! direction) from the link key and the two nonces. The console's first
//! datagram under the session, a confirm carrying its nonce, switches the
//! robot to it; a console nonce confirmed once in a robot run is never
//! accepted again. Every datagram after the handshake carries the epoch and
//! is tagged with its direction's key, so nothing from another session, and
//! nothing reflected back to its sender, verifies. Within a session each
//! sender's `seq` strictly increases, and a datagram that arrives more than
//! [`MAX_AGE_NS`] later than the sender's recent clock offset says it
//! should is stale. The robot streams to the address that confirmed the
//! session and to no other.

use std::collections::{HashMap, VecDeque};
use std::net::SocketAddr;

use super::key::{LinkKey, same};
use super::wire::{Datagram, DecodeError, Kind, NONCE_BYTES, Nonce, Payload, decode_with, encode_with, peek};

/// A datagram whose one-way delay exceeds the smallest one seen recently
/// in its session by more than this is refused as stale (200 ms: far beyond
/// any useful command or state, far below the age of a captured datagram).
/// Also the longest hello → welcome round trip accepted.
pub const MAX_AGE_NS: u64 = 200_000_000;
/// The clock offset is the smallest delay of the last one or two windows
/// of this length, so it follows two clocks drifting apart (100 ppm is
/// 1 ms per window) instead of refusing everything after an hour.
pub const OFFSET_WINDOW_NS: u64 = 10_000_000_000;
/// A confirm is accepted only this soon after the welcome it answers (on
/// the robot's own clock): a captured confirm cannot be used later.
pub const MAX_CONFIRM_AGE_NS: u64 = 2 * MAX_AGE_NS;
/// Hellos the console waits an answer for at once (it says hello again
/// every 100 ms; a slow robot's welcome to an earlier one still counts).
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
    #[error("a confirm of a session this robot run already had, or of a welcome sent too long ago")]
    ReplayedConfirm,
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

/// The counter a refusal goes to, at either end (docs/robot-link-protocol.md
/// names them): decided here once.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RefusalCounter {
    Replayed,
    ForeignSession,
    Stale,
    Unauthenticated,
    Stray,
    Malformed,
}

impl Refusal {
    pub fn counter(&self) -> RefusalCounter {
        match self {
            Refusal::Replayed { .. } | Refusal::ReplayedConfirm => RefusalCounter::Replayed,
            Refusal::UnknownSession { .. } | Refusal::UnexpectedWelcome => RefusalCounter::ForeignSession,
            Refusal::Stale { .. } => RefusalCounter::Stale,
            Refusal::Unauthenticated => RefusalCounter::Unauthenticated,
            Refusal::Stray { .. } => RefusalCounter::Stray,
            Refusal::Malformed(_) | Refusal::WrongDirection(_) => RefusalCounter::Malformed,
        }
    }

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
    /// Smallest (arrival − send) of the current and the previous window:
    /// the sender's clock offset plus the fastest delivery, learned without
    /// synchronised clocks.
    current_min: Option<i128>,
    previous_min: Option<i128>,
    window_start_ns: Option<u64>,
}

/// An accepted datagram's place in its stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Admitted {
    /// Datagrams skipped since the previous one (seq gap).
    pub lost: u64,
    /// How much slower than the fastest recent one this datagram came.
    pub delay_above_min_ns: u64,
}

impl Window {
    /// Accepts `seq` only above every seq accepted before, and only within
    /// [`MAX_AGE_NS`] of the sender's recent clock offset.
    pub fn admit(&mut self, seq: u64, send_time_ns: u64, arrival_ns: u64) -> Result<Admitted, Refusal> {
        if let Some(newest) = self.newest
            && seq <= newest
        {
            return Err(Refusal::Replayed { seq, newest });
        }
        let delay = arrival_ns as i128 - send_time_ns as i128;
        let min = match (self.current_min, self.previous_min) {
            (Some(a), Some(b)) => a.min(b),
            (Some(a), None) | (None, Some(a)) => a,
            (None, None) => delay,
        };
        let above = delay - min;
        if above > MAX_AGE_NS as i128 {
            return Err(Refusal::Stale {
                age_ms: (above / 1_000_000) as u64,
            });
        }
        // Accepted. Only accepted datagrams move the window, and a minimum
        // once learned is never forgotten: refused or missing datagrams
        // cannot wipe the offset a replay is judged against.
        let start = *self.window_start_ns.get_or_insert(arrival_ns);
        if arrival_ns.saturating_sub(start) >= OFFSET_WINDOW_NS
            && let Some(current) = self.current_min.take()
        {
            self.previous_min = Some(current);
            self.window_start_ns = Some(arrival_ns);
        }
        // A forged early send time cannot pass the tag.
        self.current_min = Some(self.current_min.map_or(delay, |m| m.min(delay)));
        let lost = self.newest.map_or(0, |n| seq - n - 1);
        self.newest = Some(seq);
        Ok(Admitted {
            lost,
            delay_above_min_ns: above.max(0) as u64,
        })
    }
}

/// Which end a [`Epoch`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum End {
    Console,
    Robot,
}

/// One session of the link as one end sees it: its epoch and keys, this end's sending
/// counter, and what it has accepted from the other end.
#[derive(Debug, Clone)]
pub struct Epoch {
    epoch: u64,
    console_nonce: Nonce,
    /// The welcome's send time (robot clock), echoed in the confirm.
    welcome_time_ns: u64,
    send_key: Option<LinkKey>,
    receive_key: Option<LinkKey>,
    sent: u64,
    received: Window,
}

impl Epoch {
    fn derive(key: Option<&LinkKey>, console: &Nonce, robot: &Nonce, end: End) -> Epoch {
        let (epoch_bytes, to_robot, to_console) = match key {
            Some(k) => (
                k.tag_parts(&[b"ILC2 epoch", console, robot]),
                LinkKey::new(&k.tag_parts(&[b"ILC2 console to robot", console, robot])),
                LinkKey::new(&k.tag_parts(&[b"ILC2 robot to console", console, robot])),
            ),
            None => {
                use sha2::{Digest, Sha256};
                let digest: [u8; 32] = Sha256::new()
                    .chain_update(b"ILC2 epoch")
                    .chain_update(console)
                    .chain_update(robot)
                    .finalize()
                    .into();
                (digest, None, None)
            }
        };
        let (send_key, receive_key) = match end {
            End::Console => (to_robot, to_console),
            End::Robot => (to_console, to_robot),
        };
        // Epoch 0 is the hello's.
        let epoch = u64::from_le_bytes(epoch_bytes[..8].try_into().expect("8 bytes")).max(1);
        Epoch {
            epoch,
            console_nonce: *console,
            welcome_time_ns: 0,
            send_key,
            receive_key,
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
        (self.sent, encode_with(&d, self.send_key.as_ref()))
    }

    /// Verifies the tag before the window sees anything.
    fn open(&mut self, b: &[u8], arrival_ns: u64) -> Result<(Datagram, Admitted), Refusal> {
        let d = decode_with(b, self.receive_key.as_ref()).map_err(Refusal::from_decode)?;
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
    /// A welcome answered one of this end's hellos: a new session, the old
    /// one void. Send `confirm` to the robot at once.
    Established {
        epoch: u64,
        confirm: Vec<u8>,
        /// From the answered hello to its welcome (on this end's clock).
        round_trip_ns: u64,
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

/// The console's end: sends hellos, accepts the welcome to one of its last
/// few, then states and heartbeats of that session only.
pub struct Initiator {
    key: Option<LinkKey>,
    hellos: VecDeque<PendingHello>,
    session: Option<Epoch>,
    /// The robot has sent something under the current session: it switched.
    heard_in_session: bool,
}

impl Initiator {
    pub fn new(key: Option<LinkKey>) -> Initiator {
        Initiator {
            key,
            hellos: VecDeque::new(),
            session: None,
            heard_in_session: false,
        }
    }

    /// A hello with `nonce` (fresh from a cryptographic source).
    pub fn hello(&mut self, nonce: Nonce, now_ns: u64) -> Vec<u8> {
        if self.hellos.len() == MAX_PENDING {
            self.hellos.pop_front();
        }
        self.hellos.push_back(PendingHello { nonce, sent_ns: now_ns });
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

    /// The next datagram of the current session, if there is one. Until
    /// the robot is heard under it, a heartbeat goes as a confirm (the
    /// first one may have been lost).
    pub fn seal(&mut self, payload: Payload, now_ns: u64) -> Option<(u64, Vec<u8>)> {
        let heard = self.heard_in_session;
        self.session.as_mut().map(|s| {
            let payload = match payload {
                Payload::Heartbeat if !heard => Payload::Confirm {
                    console_nonce: s.console_nonce,
                    welcome_time_ns: s.welcome_time_ns,
                },
                other => other,
            };
            s.seal(payload, now_ns)
        })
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
                self.heard_in_session = true;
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
        let Some(hello) = self.hellos.iter().find(|h| same(&h.nonce, &console_nonce)) else {
            return Err(Refusal::UnexpectedWelcome);
        };
        let round_trip = arrival_ns.saturating_sub(hello.sent_ns);
        if round_trip > MAX_AGE_NS {
            return Err(Refusal::Stale {
                age_ms: round_trip / 1_000_000,
            });
        }
        let mut session = Epoch::derive(self.key.as_ref(), &console_nonce, &robot_nonce, End::Console);
        if session.epoch != d.epoch {
            return Err(Refusal::Unauthenticated);
        }
        session.welcome_time_ns = d.send_time_ns;
        // The welcome is the robot's seq 0 and teaches its clock.
        session.received.admit(d.seq, d.send_time_ns, arrival_ns)?;
        self.hellos.clear();
        let epoch = session.epoch;
        let welcome_time_ns = d.send_time_ns;
        let (_, confirm) = session.seal(
            Payload::Confirm {
                console_nonce,
                welcome_time_ns,
            },
            arrival_ns,
        );
        self.session = Some(session);
        self.heard_in_session = false;
        Ok(Opened::Established {
            epoch,
            confirm,
            round_trip_ns: round_trip,
        })
    }
}

/// An accepted datagram at the robot.
#[derive(Debug, Clone, PartialEq)]
pub enum Received {
    /// A hello: send `reply` (the welcome) back to where it came from.
    /// Nothing changes at the robot.
    Hello { reply: Vec<u8> },
    /// A command, hold, heartbeat or confirm of the active session;
    /// `new_session` when it confirmed a session just now (everything of
    /// the previous one is void: hold, forget its last command).
    Datagram {
        datagram: Datagram,
        admitted: Admitted,
        new_session: bool,
    },
}

/// The robot's end: answers hellos without keeping anything, switches to a
/// session when the console's confirm of it verifies (once, and only soon
/// after its welcome),
/// and streams to the address that confirm came from.
pub struct Responder {
    key: Option<LinkKey>,
    /// This run's secret, from which the robot's nonce for each hello comes.
    secret: LinkKey,
    /// The console nonce of each session confirmed in this run, with its
    /// welcome's time; kept while a confirm of that age could still pass.
    confirmed: HashMap<Nonce, u64>,
    active: Option<(Epoch, SocketAddr)>,
}

impl Responder {
    /// `secret`: at least 16 bytes fresh from a cryptographic source at
    /// the robot's start (never stored: a restarted robot is a new run).
    pub fn new(key: Option<LinkKey>, secret: &[u8]) -> Responder {
        Responder {
            key,
            secret: LinkKey::new(secret).expect("a run secret of at least 16 bytes"),
            confirmed: HashMap::new(),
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

    fn robot_nonce(&self, console: &Nonce, welcome_time_ns: u64) -> Nonce {
        let tag = self
            .secret
            .tag_parts(&[b"ILC2 robot nonce", console, &welcome_time_ns.to_le_bytes()]);
        tag[..NONCE_BYTES].try_into().expect("16 bytes")
    }

    pub fn open(&mut self, b: &[u8], from: SocketAddr, arrival_ns: u64) -> Result<Received, Refusal> {
        let header = peek(b).map_err(Refusal::from_decode)?;
        match header.kind {
            Kind::Hello => {
                let d = decode_with(b, self.key.as_ref()).map_err(Refusal::from_decode)?;
                let Payload::Hello { nonce } = d.payload else {
                    return Err(Refusal::WrongDirection(d.payload.kind()));
                };
                let robot_nonce = self.robot_nonce(&nonce, arrival_ns);
                let session = Epoch::derive(self.key.as_ref(), &nonce, &robot_nonce, End::Robot);
                let welcome = Datagram {
                    epoch: session.epoch,
                    seq: 0,
                    send_time_ns: arrival_ns,
                    payload: Payload::Welcome {
                        console_nonce: nonce,
                        robot_nonce,
                    },
                };
                Ok(Received::Hello {
                    reply: encode_with(&welcome, self.key.as_ref()),
                })
            }
            Kind::Command | Kind::Hold | Kind::Heartbeat | Kind::Confirm => {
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
                if header.kind != Kind::Confirm {
                    return Err(Refusal::UnknownSession { epoch: header.epoch });
                }
                self.confirm(b, header.epoch, from, arrival_ns)
            }
            kind => Err(Refusal::WrongDirection(kind)),
        }
    }

    /// A confirm of a session other than the active one: derived from its
    /// console nonce and welcome time, verified, and accepted once, within
    /// [`MAX_CONFIRM_AGE_NS`] of its welcome.
    fn confirm(&mut self, b: &[u8], epoch: u64, from: SocketAddr, arrival_ns: u64) -> Result<Received, Refusal> {
        // The nonce is read before the tag is checked only to derive the
        // key the tag is checked with.
        let unverified = super::wire::decode(&strip_tag(b)).map_err(Refusal::from_decode)?;
        let Payload::Confirm {
            console_nonce,
            welcome_time_ns,
        } = unverified.payload
        else {
            return Err(Refusal::WrongDirection(unverified.payload.kind()));
        };
        // The welcome time is authentic once the tag verifies: it is part
        // of the robot nonce the session key comes from.
        let robot_nonce = self.robot_nonce(&console_nonce, welcome_time_ns);
        let mut session = Epoch::derive(self.key.as_ref(), &console_nonce, &robot_nonce, End::Robot);
        if session.epoch != epoch {
            return Err(Refusal::UnknownSession { epoch });
        }
        let (datagram, admitted) = session.open(b, arrival_ns)?;
        if arrival_ns.saturating_sub(welcome_time_ns) > MAX_CONFIRM_AGE_NS {
            return Err(Refusal::ReplayedConfirm);
        }
        // Older entries can go: their confirms fail the age check anyway.
        self.confirmed
            .retain(|_, t| arrival_ns.saturating_sub(*t) <= MAX_CONFIRM_AGE_NS);
        if self.confirmed.insert(console_nonce, welcome_time_ns).is_some() {
            return Err(Refusal::ReplayedConfirm);
        }
        self.active = Some((session, from));
        Ok(Received::Datagram {
            datagram,
            admitted,
            new_session: true,
        })
    }
}

/// `b` without its tag and flag, for reading fields before verification.
fn strip_tag(b: &[u8]) -> Vec<u8> {
    use super::wire::{FLAG_AUTHENTICATED, HEADER_BYTES};
    let mut plain = b.to_vec();
    if plain.len() >= HEADER_BYTES + super::key::TAG_BYTES && plain[5] & FLAG_AUTHENTICATED != 0 {
        plain.truncate(plain.len() - super::key::TAG_BYTES);
        plain[5] &= !FLAG_AUTHENTICATED;
    }
    plain
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key() -> Option<LinkKey> {
        LinkKey::from_hex("000102030405060708090a0b0c0d0e0f")
    }
    fn from() -> SocketAddr {
        "127.0.0.1:5000".parse().unwrap()
    }
    const ROBOT_CLOCK: u64 = 1_000_000_000_000;
    const SECRET: &[u8] = b"this robot run's secret";

    fn handshake(console: &mut Initiator, robot: &mut Responder, nonce: u8, t: u64) -> Vec<u8> {
        let hello = console.hello([nonce; 16], t);
        let Ok(Received::Hello { reply }) = robot.open(&hello, from(), ROBOT_CLOCK + t) else {
            panic!("hello refused")
        };
        let Ok(Opened::Established { confirm, .. }) = console.open(&reply, t + 1000) else {
            panic!("welcome refused")
        };
        let Ok(Received::Datagram { new_session: true, .. }) = robot.open(&confirm, from(), ROBOT_CLOCK + t + 2000)
        else {
            panic!("confirmation refused")
        };
        confirm
    }

    #[test]
    fn every_replay_is_refused_and_a_new_session_voids_the_old() {
        for key in [key(), None] {
            let mut console = Initiator::new(key.clone());
            let mut robot = Responder::new(key.clone(), SECRET);
            let first_confirm = handshake(&mut console, &mut robot, 1, 0);
            let (_, command) = console.seal(Payload::Command { positions: vec![0.5] }, 10_000).unwrap();
            assert!(robot.open(&command, from(), ROBOT_CLOCK + 10_000).is_ok());
            assert!(matches!(
                robot.open(&command, from(), ROBOT_CLOCK + 20_000),
                Err(Refusal::Replayed { seq: 2, newest: 2 })
            ));
            let (_, state) = robot.seal(Payload::Heartbeat, ROBOT_CLOCK + 30_000).unwrap();
            assert!(console.open(&state, 30_000).is_ok());
            assert!(matches!(console.open(&state, 31_000), Err(Refusal::Replayed { .. })));
            // From another address: never redirects the stream.
            let (_, next) = console.seal(Payload::Heartbeat, 40_000).unwrap();
            let elsewhere: SocketAddr = "127.0.0.1:6000".parse().unwrap();
            assert!(matches!(
                robot.open(&next, elsewhere, ROBOT_CLOCK + 40_000),
                Err(Refusal::Stray { .. })
            ));
            assert_eq!(robot.peer(), Some(from()));
            // Held back for longer than MAX_AGE: stale.
            assert!(matches!(
                robot.open(&next, from(), ROBOT_CLOCK + 40_000 + MAX_AGE_NS + 1_000_000),
                Err(Refusal::Stale { .. })
            ));
            // A new session: the old one's datagrams are foreign, and its
            // confirm, replayed, opens nothing.
            let old_epoch = robot.epoch();
            handshake(&mut console, &mut robot, 2, 1_000_000);
            assert_ne!(robot.epoch(), old_epoch);
            assert!(matches!(
                robot.open(&command, from(), ROBOT_CLOCK + 1_100_000),
                Err(Refusal::UnknownSession { .. })
            ));
            assert!(matches!(
                console.open(&state, 1_100_000),
                Err(Refusal::UnknownSession { .. })
            ));
            let replayed = robot.open(&first_confirm, from(), ROBOT_CLOCK + 1_200_000);
            if key.is_some() {
                assert_eq!(replayed, Err(Refusal::ReplayedConfirm));
            } else {
                assert!(replayed.is_err(), "{replayed:?}");
            }
        }
    }

    #[test]
    fn a_reflected_datagram_does_not_verify() {
        let mut console = Initiator::new(key());
        let mut robot = Responder::new(key(), SECRET);
        handshake(&mut console, &mut robot, 1, 0);
        // The console's own heartbeat sent back to it as if from the robot.
        let (_, mine) = console.seal(Payload::Heartbeat, 5_000).unwrap();
        assert_eq!(console.open(&mine, 6_000), Err(Refusal::WrongDirection(Kind::Confirm)));
        robot.open(&mine, from(), ROBOT_CLOCK + 5_000).unwrap();
        let (_, first_state) = robot.seal(Payload::Heartbeat, ROBOT_CLOCK + 6_000).unwrap();
        console.open(&first_state, 6_500).unwrap();
        let (_, heartbeat) = console.seal(Payload::Heartbeat, 7_000).unwrap();
        assert_eq!(
            heartbeat[4],
            Kind::Heartbeat as u8,
            "a plain heartbeat once the robot was heard"
        );
        assert_eq!(console.open(&heartbeat, 8_000), Err(Refusal::Unauthenticated));
        // The robot's state sent back to the robot.
        let (_, state) = robot.seal(Payload::Heartbeat, ROBOT_CLOCK + 9_000).unwrap();
        assert_eq!(
            robot.open(&state, from(), ROBOT_CLOCK + 9_500),
            Err(Refusal::Unauthenticated)
        );
    }

    #[test]
    fn hellos_leave_nothing_behind_and_welcomes_answer_only_this_consoles_hellos() {
        let mut console = Initiator::new(key());
        let mut robot = Responder::new(key(), SECRET);
        // A flood of replayed hellos: answered, and nothing is kept.
        let old = Initiator::new(key()).hello([9; 16], 0);
        for _ in 0..1000 {
            assert!(matches!(
                robot.open(&old, from(), ROBOT_CLOCK),
                Ok(Received::Hello { .. })
            ));
        }
        let first = console.hello([1; 16], 0);
        let second = console.hello([2; 16], 100_000);
        // The answer to the first hello still counts after the second.
        let Ok(Received::Hello { reply }) = robot.open(&first, from(), ROBOT_CLOCK) else {
            panic!()
        };
        let Ok(Opened::Established { confirm, .. }) = console.open(&reply, 150_000) else {
            panic!()
        };
        assert!(robot.open(&confirm, from(), ROBOT_CLOCK + 160_000).is_ok());
        // The same welcome again, or the answer to the other hello: not for it.
        assert_eq!(console.open(&reply, 200_000), Err(Refusal::UnexpectedWelcome));
        let Ok(Received::Hello { reply }) = robot.open(&second, from(), ROBOT_CLOCK) else {
            panic!()
        };
        assert_eq!(console.open(&reply, 210_000), Err(Refusal::UnexpectedWelcome));
        // A welcome that comes too late.
        let mut slow = Initiator::new(key());
        let hello = slow.hello([3; 16], 0);
        let Ok(Received::Hello { reply }) = robot.open(&hello, from(), ROBOT_CLOCK) else {
            panic!()
        };
        assert!(matches!(slow.open(&reply, MAX_AGE_NS + 1), Err(Refusal::Stale { .. })));
        // Tampered: refused before anything is learned from it.
        let mut tampered = reply.clone();
        tampered[40] ^= 1;
        assert_eq!(slow.open(&tampered, 1000), Err(Refusal::Unauthenticated));
        // A robot of another run derives other nonces: the confirm of this
        // run's session opens nothing there.
        let mut restarted = Responder::new(key(), b"the next run's secret!");
        assert!(matches!(
            restarted.open(&confirm, from(), ROBOT_CLOCK + 300_000),
            Err(Refusal::UnknownSession { .. })
        ));
    }

    #[test]
    fn the_clock_offset_follows_drift_and_still_refuses_old_datagrams() {
        let mut w = Window::default();
        // The sender's clock runs 100 ppm slow for two hours: its datagrams
        // seem to take longer and longer, 720 ms more by the end.
        let mut seq = 0;
        for k in 0..72_000u64 {
            let arrival = k * 100_000_000;
            let send = arrival - arrival / 10_000;
            seq += 1;
            assert!(w.admit(seq, send, arrival + 1_000_000).is_ok(), "refused at {k}");
        }
        // A datagram captured a second ago and sent again now: stale.
        let arrival = 72_000u64 * 100_000_000;
        let send = arrival - arrival / 10_000 - 1_000_000_000;
        assert!(matches!(w.admit(seq + 1, send, arrival), Err(Refusal::Stale { .. })));
    }

    #[test]
    fn refused_datagrams_cannot_wipe_the_learned_offset() {
        let mut w = Window::default();
        for k in 1..=100u64 {
            assert!(w.admit(k, k * 8_000_000, k * 8_000_000 + 500_000).is_ok());
        }
        // The sender falls silent; an attacker holds a captured datagram
        // with a higher seq and sends it again and again, windows apart.
        let captured_send = 101 * 8_000_000;
        for tries in 1..=5u64 {
            let arrival = captured_send + tries * 11 * OFFSET_WINDOW_NS / 10;
            assert!(
                matches!(w.admit(101, captured_send, arrival), Err(Refusal::Stale { .. })),
                "try {tries}"
            );
        }
    }

    #[test]
    fn a_confirm_is_accepted_only_soon_after_its_welcome() {
        let mut console = Initiator::new(key());
        let mut robot = Responder::new(key(), SECRET);
        let hello = console.hello([5; 16], 0);
        let Ok(Received::Hello { reply }) = robot.open(&hello, from(), ROBOT_CLOCK) else {
            panic!()
        };
        let Ok(Opened::Established { confirm, .. }) = console.open(&reply, 1_000) else {
            panic!()
        };
        // Held back (captured, or lost and replayed) past the bound: refused.
        assert_eq!(
            robot.open(&confirm, from(), ROBOT_CLOCK + MAX_CONFIRM_AGE_NS + 1),
            Err(Refusal::ReplayedConfirm)
        );
        assert_eq!(robot.peer(), None);
        // In time: accepted once.
        let mut fresh = Responder::new(key(), SECRET);
        assert!(matches!(
            fresh.open(&confirm, from(), ROBOT_CLOCK + 10_000),
            Ok(Received::Datagram { new_session: true, .. })
        ));
    }
}

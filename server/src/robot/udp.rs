//! The console side of the UDP robot link.
//!
//! The link opens an authenticated session with the robot (hello → welcome,
//! `ilc_formats::link::Initiator`) and re-opens one whenever the robot has
//! been silent, so a restart of either end is authenticated afresh, never
//! trusted. A receiver thread verifies every datagram, keeps the newest
//! state and counts what it refuses: replays (a `seq` not above the
//! session's newest), datagrams of another session, stale ones (held back
//! longer than the protocol allows), unauthenticated, malformed and stray
//! ones. `state` reports the link silent once no state arrived for the
//! timeout, and refuses to go on when the robot has not acknowledged the
//! commands of the last few periods.

use std::collections::VecDeque;
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use super::link::{JointState, LinkError, LinkSecurity, LinkStats, RobotLink, RobotStatus};
use ilc_formats::link::{Initiator, LinkKey, MAX_AGE_NS, Nonce, Opened, Payload, Refusal, RefusalCounter, peek};

/// Between hellos while the robot does not answer.
const HELLO_INTERVAL: Duration = Duration::from_millis(100);
/// A session just opened is given this long to be heard before a new hello
/// may replace it (docs/robot-link-protocol.md: 400 ms, twice the longest
/// round trip the protocol accepts).
pub const SESSION_GRACE: Duration = Duration::from_millis(400);
/// The longest round trip the protocol supports: a welcome later than this
/// after its hello is stale, so no session opens over a slower path.
pub const MAX_ROUND_TRIP: Duration = Duration::from_nanos(MAX_AGE_NS);

struct Latest {
    arrival: Instant,
    ack_seq: u64,
    status: RobotStatus,
    positions: Vec<f64>,
}

struct Shared {
    session: Initiator,
    last_hello: Option<Instant>,
    /// When the current session opened: it gets its confirm's time to be
    /// heard before a new hello would replace it.
    established: Option<Instant>,
    latest: Option<Latest>,
    /// The largest round trip measured in the current session.
    round_trip: Option<Duration>,
    stats: LinkStats,
}

/// Refused before the shared state's lock is taken: junk from another
/// address, or that is no datagram of the protocol, costs no contention
/// with the control thread.
#[derive(Default)]
struct Early {
    stray: AtomicU64,
    malformed: AtomicU64,
}

/// Settings of a UDP link.
#[derive(Debug, Clone)]
pub struct UdpLinkOptions {
    pub joints: usize,
    pub period_s: f64,
    /// No state for this long: the link is silent.
    pub silence: Duration,
    /// Commands must be acknowledged within this many periods.
    pub ack_periods: usize,
    /// HMAC-SHA256 on every datagram, both ways, with per-session keys.
    /// `None` only where the config says `insecure_no_key`.
    pub key: Option<LinkKey>,
}

pub struct UdpLink {
    socket: UdpSocket,
    peer: SocketAddr,
    options: UdpLinkOptions,
    epoch: Instant,
    /// Wire seqs of the commands since the last hold and when they left,
    /// newest last.
    in_flight: VecDeque<(u64, Instant)>,
    shared: Arc<Mutex<Shared>>,
    early: Arc<Early>,
    stop: Arc<AtomicBool>,
    receiver: Option<std::thread::JoinHandle<()>>,
}

fn guard(shared: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    shared.lock().unwrap_or_else(|e| e.into_inner())
}

/// A nonce from the operating system's cryptographic source.
pub fn fresh_nonce() -> Nonce {
    let mut nonce = [0u8; 16];
    getrandom::fill(&mut nonce).expect("the operating system's random source");
    nonce
}

fn io(e: std::io::Error) -> LinkError {
    LinkError::Io(e.to_string())
}

impl UdpLink {
    pub fn connect(peer: &str, local: &str, options: UdpLinkOptions) -> Result<UdpLink, LinkError> {
        let peer = peer
            .to_socket_addrs()
            .map_err(io)?
            .next()
            .ok_or_else(|| LinkError::Io(format!("cannot resolve {peer}")))?;
        let socket = UdpSocket::bind(local).map_err(io)?;
        socket.set_read_timeout(Some(Duration::from_millis(20))).map_err(io)?;
        crate::socket_options::set_receive_buffer(&socket);
        let shared = Arc::new(Mutex::new(Shared {
            session: Initiator::new(options.key.clone()),
            last_hello: None,
            established: None,
            latest: None,
            round_trip: None,
            stats: LinkStats::default(),
        }));
        let early = Arc::new(Early::default());
        let stop = Arc::new(AtomicBool::new(false));
        crate::clock::now_s();
        let epoch = Instant::now();
        let receiver = {
            let socket = socket.try_clone().map_err(io)?;
            let shared = shared.clone();
            let early = early.clone();
            let stop = stop.clone();
            let options = options.clone();
            std::thread::Builder::new()
                .name("udp-link-rx".into())
                .spawn(move || receive(socket, peer, options, epoch, shared, early, stop))
                .map_err(io)?
        };
        let mut link = UdpLink {
            socket,
            peer,
            options,
            epoch,
            in_flight: VecDeque::new(),
            shared,
            early,
            stop,
            receiver: Some(receiver),
        };
        link.heartbeat()?;
        Ok(link)
    }

    fn now_ns(&self) -> u64 {
        self.epoch.elapsed().as_nanos() as u64
    }

    fn send_payload(&mut self, payload: Payload) -> Result<u64, LinkError> {
        let now = self.now_ns();
        let sealed = guard(&self.shared).session.seal(payload, now);
        let (seq, bytes) = sealed.ok_or(LinkError::NoSession)?;
        self.socket.send_to(&bytes, self.peer).map_err(io)?;
        Ok(seq)
    }

    /// Sends a hello unless one went out less than [`HELLO_INTERVAL`] ago.
    fn hello(&mut self) -> Result<(), LinkError> {
        let now = self.now_ns();
        if guard(&self.shared)
            .last_hello
            .is_some_and(|t| t.elapsed() < HELLO_INTERVAL)
        {
            return Ok(());
        }
        // The system call outside the lock the receiver thread takes.
        let nonce = fresh_nonce();
        let bytes = {
            let mut s = guard(&self.shared);
            s.last_hello = Some(Instant::now());
            s.stats.hellos_sent += 1;
            s.session.hello(nonce, now)
        };
        self.socket.send_to(&bytes, self.peer).map_err(io)?;
        Ok(())
    }

    /// Waits until a session is open and the robot has sent a state in it.
    pub fn wait_connected(&mut self, timeout: Duration) -> Result<(), LinkError> {
        let start = Instant::now();
        while start.elapsed() < timeout {
            if guard(&self.shared).latest.is_some() {
                return Ok(());
            }
            self.heartbeat()?;
            std::thread::sleep(Duration::from_millis(20));
        }
        Err(LinkError::Silent {
            silent_ms: timeout.as_secs_f64() * 1e3,
        })
    }

    /// The current session's epoch (for tests and diagnostics).
    pub fn session_epoch(&self) -> Option<u64> {
        guard(&self.shared).session.epoch()
    }

    /// Periods a command may go unacknowledged: the configured
    /// `ack_periods` (the robot's own latency) plus the largest round trip
    /// measured in this session (at most [`MAX_ROUND_TRIP`]), in periods.
    fn ack_window(&self, round_trip: Option<Duration>) -> usize {
        self.options.ack_periods
            + super::link::round_trip_periods(round_trip.unwrap_or_default(), self.options.period_s)
    }

    /// The most commands kept in flight: the widest window, and one.
    fn max_in_flight(&self) -> usize {
        self.ack_window(Some(MAX_ROUND_TRIP)) + 1
    }
}

fn count(stats: &mut LinkStats, refusal: &Refusal) {
    let counter = match refusal.counter() {
        RefusalCounter::Replayed => &mut stats.replayed,
        RefusalCounter::ForeignSession => &mut stats.foreign_session,
        RefusalCounter::Stale => &mut stats.stale,
        RefusalCounter::Unauthenticated => &mut stats.unauthenticated,
        RefusalCounter::Stray => &mut stats.stray,
        RefusalCounter::Malformed => &mut stats.malformed,
    };
    *counter += 1;
}

fn receive(
    socket: UdpSocket,
    peer: SocketAddr,
    options: UdpLinkOptions,
    epoch: Instant,
    shared: Arc<Mutex<Shared>>,
    early: Arc<Early>,
    stop: Arc<AtomicBool>,
) {
    let mut buf = [0u8; 4096];
    let late_ns = (2.0 * options.period_s * 1e9) as u64;
    while !stop.load(Ordering::Relaxed) {
        let Ok((n, from)) = socket.recv_from(&mut buf) else {
            continue;
        };
        let arrival = Instant::now();
        let arrival_ns = (arrival - epoch).as_nanos() as u64;
        // Cheap checks first, without the lock: the address, the size and
        // the magic. Only then the session's epoch and the tag.
        if from != peer {
            early.stray.fetch_add(1, Ordering::Relaxed);
            continue;
        }
        if peek(&buf[..n]).is_err() {
            early.malformed.fetch_add(1, Ordering::Relaxed);
            continue;
        }
        let mut s = guard(&shared);
        match s.session.open(&buf[..n], arrival_ns) {
            Ok(Opened::Established {
                confirm, round_trip_ns, ..
            }) => {
                s.stats.sessions += 1;
                s.established = Some(arrival);
                s.round_trip = Some(Duration::from_nanos(round_trip_ns));
                // States of the old session are void; the confirm switches
                // the robot to the new one (heartbeats repeat it until the
                // robot is heard).
                s.latest = None;
                drop(s);
                if let Err(e) = socket.send_to(&confirm, peer) {
                    tracing::warn!("the robot link could not confirm its session: {e}");
                }
            }
            Ok(Opened::Datagram { datagram, admitted }) => match datagram.payload {
                Payload::State {
                    ack_seq,
                    status,
                    positions,
                } if positions.len() == options.joints => {
                    s.stats.states_received += 1;
                    s.stats.lost += admitted.lost;
                    if admitted.delay_above_min_ns > late_ns {
                        s.stats.late += 1;
                    }
                    s.latest = Some(Latest {
                        arrival,
                        ack_seq,
                        status,
                        positions,
                    });
                }
                Payload::Heartbeat => s.stats.heartbeats_received += 1,
                _ => s.stats.malformed += 1,
            },
            Err(refusal) => count(&mut s.stats, &refusal),
        }
    }
}

impl RobotLink for UdpLink {
    fn joint_count(&self) -> usize {
        self.options.joints
    }
    fn period_s(&self) -> f64 {
        self.options.period_s
    }
    fn send(&mut self, _seq: u64, positions: &[f64]) -> Result<(), LinkError> {
        if positions.len() != self.options.joints {
            return Err(LinkError::JointCount {
                expected: self.options.joints,
                got: positions.len(),
            });
        }
        // Wire sequence numbers belong to the session and never repeat in
        // it, though each trial numbers its own commands from 1.
        let seq = self.send_payload(Payload::Command {
            positions: positions.to_vec(),
        })?;
        self.in_flight.push_back((seq, Instant::now()));
        if self.in_flight.len() > self.max_in_flight() {
            self.in_flight.pop_front();
        }
        guard(&self.shared).stats.commands_sent += 1;
        Ok(())
    }
    fn state(&mut self) -> Result<JointState, LinkError> {
        let mut s = guard(&self.shared);
        let Some(latest) = &s.latest else {
            return Err(LinkError::Silent {
                silent_ms: self.epoch.elapsed().as_secs_f64() * 1e3,
            });
        };
        let silent = latest.arrival.elapsed();
        if silent > self.options.silence {
            return Err(LinkError::Silent {
                silent_ms: silent.as_secs_f64() * 1e3,
            });
        }
        // The acknowledged command's round trip widens the window.
        let (arrival, ack_seq) = (latest.arrival, latest.ack_seq);
        if let Some(&(_, sent)) = self.in_flight.iter().find(|(seq, _)| *seq == ack_seq) {
            // A stall longer than the protocol's round trip is no round
            // trip: the window and the holding grace never grow past it.
            let rtt = arrival.saturating_duration_since(sent).min(MAX_ROUND_TRIP);
            if s.round_trip.is_none_or(|r| rtt > r) {
                s.round_trip = Some(rtt);
            }
        }
        // The command a window's periods ago must have been applied by now.
        let window = self.ack_window(s.round_trip);
        if self.in_flight.len() > window {
            let due = self.in_flight[self.in_flight.len() - 1 - window].0;
            if ack_seq < due {
                return Err(LinkError::NotAcknowledged {
                    sent: self.in_flight.back().expect("non-empty").0,
                    acked: ack_seq,
                    periods: window,
                });
            }
        }
        let latest = s.latest.as_ref().expect("checked above");
        Ok(JointState {
            time_s: crate::clock::seconds_at(latest.arrival),
            command_seq: latest.ack_seq,
            positions: latest.positions.clone(),
            status: latest.status,
        })
    }
    fn hold(&mut self) -> Result<(), LinkError> {
        self.in_flight.clear();
        self.send_payload(Payload::Hold).map(|_| ())
    }
    /// Keeps the session alive, and opens a new one while the robot is
    /// silent (it restarted, or never answered).
    fn heartbeat(&mut self) -> Result<(), LinkError> {
        // A session is live from its welcome on: it gets its grace to be
        // heard (the confirm crossing the network, the robot's first state
        // coming back) before a new hello could replace it.
        let silent = {
            let s = guard(&self.shared);
            let heard = s
                .latest
                .as_ref()
                .is_some_and(|l| l.arrival.elapsed() <= self.options.silence);
            let fresh = s
                .established
                .is_some_and(|t| t.elapsed() < SESSION_GRACE.max(self.options.silence));
            !heard && !fresh
        };
        if silent {
            self.hello()?;
        }
        match self.send_payload(Payload::Heartbeat) {
            Err(LinkError::NoSession) if silent => Ok(()),
            other => other.map(|_| ()),
        }
    }
    fn stats(&self) -> LinkStats {
        let s = guard(&self.shared);
        let mut stats = s.stats;
        stats.stray += self.early.stray.load(Ordering::Relaxed);
        stats.malformed += self.early.malformed.load(Ordering::Relaxed);
        stats.round_trip_us = s.round_trip.map_or(0, |r| r.as_micros() as u64);
        stats.ack_window_periods = self.ack_window(s.round_trip) as u64;
        stats
    }
    fn security(&self) -> LinkSecurity {
        match self.options.key {
            Some(_) => LinkSecurity::Authenticated,
            None => LinkSecurity::InsecureNoKey,
        }
    }
    fn describe(&self) -> String {
        format!("udp {}", self.peer)
    }
}

impl Drop for UdpLink {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.receiver.take() {
            let _ = h.join();
        }
    }
}

//! The console side of the UDP robot link.
//!
//! A receiver thread decodes state datagrams and keeps the newest; it counts
//! lost (sequence gaps), out-of-order, late, malformed, stray and
//! unauthenticated datagrams, and notices a controller restart (its state
//! `seq` starting over after silence). `state` reports the link silent once
//! no state arrived for the timeout, and refuses to go on when the robot has
//! not acknowledged the commands of the last few periods.

use std::collections::VecDeque;
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use super::link::{JointState, LinkError, LinkStats, RobotLink, RobotStatus};
use ilc_formats::link::{Datagram, LinkKey, Payload, decode_with, encode_with};

/// A state `seq` this far below the newest is a new stream, not reordering:
/// one stray datagram with a huge `seq` must not silence the link for good.
const RESTART_SEQ_GAP: u64 = 1000;

struct Latest {
    arrival: Instant,
    ack_seq: u64,
    status: RobotStatus,
    positions: Vec<f64>,
}

struct Shared {
    latest: Option<Latest>,
    last_state_seq: Option<u64>,
    /// Smallest (arrival − send) seen, to judge lateness without synced clocks.
    min_delay_ns: Option<i128>,
    stats: LinkStats,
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
    /// HMAC-SHA256 on every datagram, both ways.
    pub key: Option<LinkKey>,
}

pub struct UdpLink {
    socket: UdpSocket,
    peer: SocketAddr,
    options: UdpLinkOptions,
    epoch: Instant,
    seq: u64,
    /// Wire seqs of the commands since the last hold, newest last.
    in_flight: VecDeque<u64>,
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
    receiver: Option<std::thread::JoinHandle<()>>,
}

fn guard(shared: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    shared.lock().unwrap_or_else(|e| e.into_inner())
}

/// The first command seq of this console process: microseconds since the
/// Unix epoch. One command per period never catches up with the clock, so a
/// restarted console continues above every seq it sent before and a robot
/// that ignores older seqs follows it.
fn initial_seq() -> u64 {
    crate::clock::unix_ns_now() / 1000
}

impl UdpLink {
    pub fn connect(peer: &str, local: &str, options: UdpLinkOptions) -> Result<UdpLink, LinkError> {
        let io = |e: std::io::Error| LinkError::Io(e.to_string());
        let peer = peer
            .to_socket_addrs()
            .map_err(io)?
            .next()
            .ok_or_else(|| LinkError::Io(format!("cannot resolve {peer}")))?;
        let socket = UdpSocket::bind(local).map_err(io)?;
        socket.set_read_timeout(Some(Duration::from_millis(20))).map_err(io)?;
        let shared = Arc::new(Mutex::new(Shared {
            latest: None,
            last_state_seq: None,
            min_delay_ns: None,
            stats: LinkStats::default(),
        }));
        let stop = Arc::new(AtomicBool::new(false));
        crate::clock::now_s();
        let epoch = Instant::now();
        let receiver = {
            let socket = socket.try_clone().map_err(io)?;
            let shared = shared.clone();
            let stop = stop.clone();
            let options = options.clone();
            std::thread::Builder::new()
                .name("udp-link-rx".into())
                .spawn(move || receive(socket, peer, options, epoch, shared, stop))
                .map_err(io)?
        };
        let mut link = UdpLink {
            socket,
            peer,
            options,
            epoch,
            seq: initial_seq(),
            in_flight: VecDeque::new(),
            shared,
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
        self.seq += 1;
        let d = Datagram {
            seq: self.seq,
            send_time_ns: self.now_ns(),
            payload,
        };
        self.socket
            .send_to(&encode_with(&d, self.options.key.as_ref()), self.peer)
            .map_err(|e| LinkError::Io(e.to_string()))?;
        Ok(self.seq)
    }

    /// Waits until the robot has answered at least once.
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

    /// The wire seq of the next datagram (for tests of seq continuity).
    pub fn next_seq(&self) -> u64 {
        self.seq + 1
    }
}

fn receive(
    socket: UdpSocket,
    peer: SocketAddr,
    options: UdpLinkOptions,
    epoch: Instant,
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
) {
    let mut buf = [0u8; 4096];
    while !stop.load(Ordering::Relaxed) {
        let Ok((n, from)) = socket.recv_from(&mut buf) else {
            continue;
        };
        let arrival = Instant::now();
        let mut s = guard(&shared);
        if from != peer {
            s.stats.stray += 1;
            continue;
        }
        let decoded = decode_with(&buf[..n], options.key.as_ref());
        match decoded {
            Ok(Datagram {
                seq,
                send_time_ns,
                payload:
                    Payload::State {
                        ack_seq,
                        status,
                        positions,
                    },
            }) if positions.len() == options.joints => {
                s.stats.states_received += 1;
                let silent = s
                    .latest
                    .as_ref()
                    .is_none_or(|l| arrival.duration_since(l.arrival) > options.silence);
                match s.last_state_seq {
                    // Going back after silence, or by far more than any
                    // reordering: the controller restarted (or one wild
                    // datagram went before). Start the stream over.
                    Some(last) if seq <= last && (silent || last - seq > RESTART_SEQ_GAP) => {
                        s.stats.reconnects += 1;
                        s.min_delay_ns = None;
                    }
                    Some(last) if seq <= last => {
                        s.stats.out_of_order += 1;
                        continue;
                    }
                    // A jump this far ahead is a wild datagram, not losses.
                    Some(last) if seq - last > RESTART_SEQ_GAP => {}
                    Some(last) => s.stats.lost += seq - last - 1,
                    None => {}
                }
                s.last_state_seq = Some(seq);
                let delay = (arrival - epoch).as_nanos() as i128 - send_time_ns as i128;
                let min = *s.min_delay_ns.get_or_insert(delay);
                if delay < min {
                    s.min_delay_ns = Some(delay);
                } else if (delay - min) as f64 > 2.0 * options.period_s * 1e9 {
                    s.stats.late += 1;
                }
                s.latest = Some(Latest {
                    arrival,
                    ack_seq,
                    status,
                    positions,
                });
            }
            Ok(Datagram {
                payload: Payload::Heartbeat,
                ..
            }) => s.stats.heartbeats_received += 1,
            Err(ilc_formats::link::DecodeError::Unauthenticated | ilc_formats::link::DecodeError::BadTag) => {
                s.stats.unauthenticated += 1
            }
            _ => s.stats.malformed += 1,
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
        // Wire sequence numbers belong to the link and never repeat, even
        // though each trial numbers its own commands from 1.
        let seq = self.send_payload(Payload::Command {
            positions: positions.to_vec(),
        })?;
        self.in_flight.push_back(seq);
        if self.in_flight.len() > self.options.ack_periods + 1 {
            self.in_flight.pop_front();
        }
        guard(&self.shared).stats.commands_sent += 1;
        Ok(())
    }
    fn state(&mut self) -> Result<JointState, LinkError> {
        let s = guard(&self.shared);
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
        // The command `ack_periods` periods ago must have been applied by now.
        if self.in_flight.len() > self.options.ack_periods {
            let due = self.in_flight[0];
            if latest.ack_seq < due {
                return Err(LinkError::NotAcknowledged {
                    sent: *self.in_flight.back().expect("non-empty"),
                    acked: latest.ack_seq,
                    periods: self.options.ack_periods,
                });
            }
        }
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
    fn heartbeat(&mut self) -> Result<(), LinkError> {
        self.send_payload(Payload::Heartbeat).map(|_| ())
    }
    fn stats(&self) -> LinkStats {
        guard(&self.shared).stats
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

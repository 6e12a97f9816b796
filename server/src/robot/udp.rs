//! The console side of the UDP robot link.
//!
//! A receiver thread decodes state datagrams and keeps the newest; it counts
//! lost (sequence gaps), out-of-order, late and malformed datagrams. `state`
//! reports the link silent once no state arrived for the timeout, so a trial
//! aborts within a few periods of a dead link.

use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::link::{JointState, LinkError, LinkStats, RobotLink};
use super::protocol::{Datagram, Payload, decode, encode};

struct Shared {
    latest: Option<(Instant, u64, Vec<f64>)>,
    last_state_seq: Option<u64>,
    /// Smallest (arrival − send) seen, to judge lateness without synced clocks.
    min_delay_ns: Option<i128>,
    stats: LinkStats,
}

pub struct UdpLink {
    socket: UdpSocket,
    peer: SocketAddr,
    joints: usize,
    period_s: f64,
    silence: Duration,
    epoch: Instant,
    seq: u64,
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
    receiver: Option<std::thread::JoinHandle<()>>,
}

impl UdpLink {
    pub fn connect(
        peer: &str,
        local: &str,
        joints: usize,
        period_s: f64,
        silence: Duration,
    ) -> Result<UdpLink, LinkError> {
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
            std::thread::Builder::new()
                .name("udp-link-rx".into())
                .spawn(move || receive(socket, peer, joints, period_s, epoch, shared, stop))
                .map_err(io)?
        };
        let mut link = UdpLink {
            socket,
            peer,
            joints,
            period_s,
            silence,
            epoch,
            seq: 0,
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

    fn send_payload(&mut self, seq: u64, payload: Payload) -> Result<(), LinkError> {
        let d = Datagram {
            seq,
            send_time_ns: self.now_ns(),
            payload,
        };
        self.socket
            .send_to(&encode(&d), self.peer)
            .map_err(|e| LinkError::Io(e.to_string()))?;
        Ok(())
    }

    /// Tells the robot we are here; also what the console sends while idle.
    pub fn heartbeat(&mut self) -> Result<(), LinkError> {
        self.seq += 1;
        self.send_payload(self.seq, Payload::Heartbeat)
    }

    /// Waits until the robot has answered at least once.
    pub fn wait_connected(&mut self, timeout: Duration) -> Result<(), LinkError> {
        let start = Instant::now();
        while start.elapsed() < timeout {
            if self.shared.lock().expect("link lock").latest.is_some() {
                return Ok(());
            }
            self.heartbeat()?;
            std::thread::sleep(Duration::from_millis(20));
        }
        Err(LinkError::Silent {
            silent_ms: timeout.as_secs_f64() * 1e3,
        })
    }
}

fn receive(
    socket: UdpSocket,
    peer: SocketAddr,
    joints: usize,
    period_s: f64,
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
        let mut s = shared.lock().expect("link lock");
        if from != peer {
            s.stats.malformed += 1;
            continue;
        }
        match decode(&buf[..n]) {
            Ok(Datagram {
                seq,
                send_time_ns,
                payload: Payload::State { ack_seq, positions, .. },
            }) if positions.len() == joints => {
                s.stats.states_received += 1;
                match s.last_state_seq {
                    Some(last) if seq <= last => {
                        s.stats.out_of_order += 1;
                        continue;
                    }
                    Some(last) => s.stats.lost += seq - last - 1,
                    None => {}
                }
                s.last_state_seq = Some(seq);
                let delay = (arrival - epoch).as_nanos() as i128 - send_time_ns as i128;
                let min = *s.min_delay_ns.get_or_insert(delay);
                if delay < min {
                    s.min_delay_ns = Some(delay);
                } else if (delay - min) as f64 > 2.0 * period_s * 1e9 {
                    s.stats.late += 1;
                }
                s.latest = Some((arrival, ack_seq, positions));
            }
            Ok(Datagram {
                payload: Payload::Heartbeat,
                ..
            }) => s.stats.heartbeats_received += 1,
            _ => s.stats.malformed += 1,
        }
    }
}

impl RobotLink for UdpLink {
    fn joint_count(&self) -> usize {
        self.joints
    }
    fn period_s(&self) -> f64 {
        self.period_s
    }
    fn send(&mut self, seq: u64, positions: &[f64]) -> Result<(), LinkError> {
        if positions.len() != self.joints {
            return Err(LinkError::JointCount {
                expected: self.joints,
                got: positions.len(),
            });
        }
        // Wire sequence numbers belong to the link and never repeat, even
        // though each trial numbers its own commands from 1.
        let _ = seq;
        self.seq += 1;
        self.send_payload(
            self.seq,
            Payload::Command {
                positions: positions.to_vec(),
            },
        )?;
        self.shared.lock().expect("link lock").stats.commands_sent += 1;
        Ok(())
    }
    fn state(&mut self) -> Result<JointState, LinkError> {
        let s = self.shared.lock().expect("link lock");
        let Some((arrival, ack, positions)) = &s.latest else {
            return Err(LinkError::Silent {
                silent_ms: self.epoch.elapsed().as_secs_f64() * 1e3,
            });
        };
        let silent = arrival.elapsed();
        if silent > self.silence {
            return Err(LinkError::Silent {
                silent_ms: silent.as_secs_f64() * 1e3,
            });
        }
        Ok(JointState {
            time_s: crate::clock::seconds_at(*arrival),
            command_seq: *ack,
            positions: positions.clone(),
        })
    }
    fn hold(&mut self) -> Result<(), LinkError> {
        self.seq += 1;
        self.send_payload(self.seq, Payload::Hold)
    }
    fn stats(&self) -> LinkStats {
        self.shared.lock().expect("link lock").stats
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

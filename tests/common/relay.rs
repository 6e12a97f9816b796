//! A UDP relay between the console and a robot that delays every datagram
//! by a fixed time each way and drops a seeded share of them: a slow
//! network (Wi-Fi, a VPN) on loopback.

use std::collections::VecDeque;
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

pub struct Relay {
    /// Where the console sends: the relay's console-facing socket.
    pub front: SocketAddr,
    stop: Arc<AtomicBool>,
    pub forwarded: Arc<AtomicU64>,
    pub dropped: Arc<AtomicU64>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Relay {
    /// Relays to `robot` with `delay` each way, losing `loss` (0 to 1) of
    /// the datagrams in each direction, drawn from `seed`.
    pub fn start(robot: SocketAddr, delay: Duration, loss: f64, seed: u64) -> Relay {
        let front = UdpSocket::bind("127.0.0.1:0").unwrap();
        let back = UdpSocket::bind("127.0.0.1:0").unwrap();
        front.set_nonblocking(true).unwrap();
        back.set_nonblocking(true).unwrap();
        let addr = front.local_addr().unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let (forwarded, dropped) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
        let thread = {
            let (stop, forwarded, dropped) = (stop.clone(), forwarded.clone(), dropped.clone());
            std::thread::spawn(move || {
                let mut rng = seed.max(1);
                let mut lose = move || {
                    // xorshift64*: seeded, so a run repeats exactly.
                    rng ^= rng >> 12;
                    rng ^= rng << 25;
                    rng ^= rng >> 27;
                    (rng.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64 <= loss
                };
                let mut console: Option<SocketAddr> = None;
                // (due, to the robot?, bytes), in arrival order: the delay is fixed.
                let mut queue: VecDeque<(Instant, bool, Vec<u8>)> = VecDeque::new();
                let mut buf = [0u8; 65536];
                while !stop.load(Ordering::Relaxed) {
                    while let Ok((n, from)) = front.recv_from(&mut buf) {
                        console = Some(from);
                        if lose() {
                            dropped.fetch_add(1, Ordering::Relaxed);
                        } else {
                            queue.push_back((Instant::now() + delay, true, buf[..n].to_vec()));
                        }
                    }
                    while let Ok((n, _)) = back.recv_from(&mut buf) {
                        if lose() {
                            dropped.fetch_add(1, Ordering::Relaxed);
                        } else {
                            queue.push_back((Instant::now() + delay, false, buf[..n].to_vec()));
                        }
                    }
                    while queue.front().is_some_and(|(due, _, _)| *due <= Instant::now()) {
                        let (_, to_robot, bytes) = queue.pop_front().unwrap();
                        let sent = match (to_robot, console) {
                            (true, _) => back.send_to(&bytes, robot),
                            (false, Some(c)) => front.send_to(&bytes, c),
                            (false, None) => continue,
                        };
                        if sent.is_ok() {
                            forwarded.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    std::thread::sleep(Duration::from_micros(200));
                }
            })
        };
        Relay {
            front: addr,
            stop,
            forwarded,
            dropped,
            thread: Some(thread),
        }
    }
}

//! Junk on every UDP socket of the chain during trials: unkeyed random
//! datagrams from an unrelated socket at robot-sim's link port (20,000 a
//! second, the rate that used to queue the console's commands behind it),
//! at its NatNet command port, at the console's link socket and at the
//! console's NatNet data socket (5,000 a second each). The trials complete
//! with the one session opened at connect and mocap on every frame.

use crate::common;

use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use common::humanoid;
use common::server::*;
use ilc_console::cli::hardware::safety_limits;
use ilc_console::clock::Pacing;
use ilc_console::control::Hardware;
use ilc_console::mocap::natnet::{NatNetClient, NatNetConfig};
use ilc_console::robot::{SafeLink, UdpLink, UdpLinkOptions};

use crate::robot_sim::{LINK_KEY, call, free_udp_port, plan_and_approve, short_task, start_robot_sim, wait_trials};

/// Sends random datagrams to `targets`, each at its rate per second, until stopped.
struct Junk {
    stop: Arc<AtomicBool>,
    sent: Arc<AtomicU64>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Junk {
    fn start(targets: Vec<(SocketAddr, u64)>, seed: u64) -> Junk {
        let (stop, sent) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicU64::new(0)));
        let thread = {
            let (stop, sent) = (stop.clone(), sent.clone());
            std::thread::spawn(move || {
                let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
                let mut rng = ilc_core::random::Rng::new(seed);
                let mut buf = [0u8; 1400];
                let start = Instant::now();
                let mut done = vec![0u64; targets.len()];
                while !stop.load(Ordering::Relaxed) {
                    let elapsed = start.elapsed().as_secs_f64();
                    for (i, (to, rate)) in targets.iter().enumerate() {
                        while (done[i] as f64) < elapsed * *rate as f64 {
                            let len = 1 + (rng.next_u64() % buf.len() as u64) as usize;
                            for b in &mut buf[..len] {
                                *b = rng.next_u64() as u8;
                            }
                            // Some start like a link datagram, to get past the magic.
                            if rng.next_u64().is_multiple_of(4) && len >= 4 {
                                buf[..4].copy_from_slice(ilc_formats::link::MAGIC);
                            }
                            let _ = socket.send_to(&buf[..len], to);
                            done[i] += 1;
                            sent.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
            })
        };
        Junk {
            stop,
            sent,
            thread: Some(thread),
        }
    }
}

impl Drop for Junk {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn trials_complete_with_junk_on_every_socket_of_the_chain() {
    let (link_port, natnet_port, console_link_port) = (free_udp_port(), free_udp_port(), free_udp_port());
    let _sim = start_robot_sim(link_port, natnet_port, "4.1");
    let robot = humanoid();
    let options = UdpLinkOptions {
        joints: 15,
        period_s: 1.0 / 120.0,
        // Twelve periods: the console, robot-sim, the junk and the test share two cores.
        silence: Duration::from_millis(100),
        ack_periods: 12,
        key: ilc_formats::link::LinkKey::from_hex(LINK_KEY),
    };
    let mut udp = UdpLink::connect(
        &format!("127.0.0.1:{link_port}"),
        &format!("127.0.0.1:{console_link_port}"),
        options,
    )
    .unwrap();
    udp.wait_connected(Duration::from_secs(10)).expect("robot-sim answers");
    let config = NatNetConfig {
        rate_hz: 100.0,
        ..NatNetConfig::rigid_body("127.0.0.1", natnet_port, 1)
    };
    let mocap = NatNetClient::connect(&config).unwrap();
    let natnet_data = SocketAddr::from(([127, 0, 0, 1], mocap.data_address().port()));
    let hardware = Hardware {
        link: Box::new(SafeLink::new(udp, safety_limits(&robot))),
        mocap: Box::new(mocap),
        pacing: Pacing::Realtime,
    };
    let dir = tempfile::tempdir().unwrap();
    let console = console_with(dir.path(), hardware);
    let base = spawn(console.clone()).await;
    let http = reqwest::Client::new();
    call(&http, &base, "POST", "/api/control/take", None).await;
    let (s, session) = call(&http, &base, "POST", "/api/sessions", Some(short_task())).await;
    assert_eq!(s, 201, "{session}");
    let id = session["id"].as_u64().unwrap();

    let local = |port: u16| SocketAddr::from(([127, 0, 0, 1], port));
    let junk = Junk::start(
        vec![
            (local(link_port), 20_000),
            (local(natnet_port), 5_000),
            (local(console_link_port), 5_000),
            (natnet_data, 5_000),
        ],
        33,
    );
    for trial in 1..=2 {
        plan_and_approve(&http, &base, id, trial).await;
        let trials = wait_trials(&http, &base, id, trial as usize).await;
        let t = &trials[trial as usize - 1];
        assert_eq!(t["outcome"], "completed", "trial {trial} under junk: {t}");
    }
    let sent = junk.sent.load(Ordering::Relaxed);
    drop(junk);
    assert!(sent > 20_000, "the junk was sent: {sent} datagrams");
    let (_, status) = call(&http, &base, "GET", "/api/status", None).await;
    let hw = &status["hardware"];
    let stats = &hw["link_stats"];
    assert_eq!(stats["sessions"], 1, "one handshake for the whole run: {stats}");
    let refused: u64 = ["stray", "malformed", "unauthenticated"]
        .iter()
        .map(|k| stats[*k].as_u64().unwrap_or(0))
        .sum();
    assert!(
        refused > 1_000,
        "the console's link saw the junk and refused it: {stats}"
    );
    let frames = hw["last_mocap_frames"].as_u64().unwrap();
    let invalid = hw["last_mocap_invalid"].as_u64().unwrap();
    assert!(frames > 200, "mocap kept streaming: {hw}");
    assert!(
        (invalid as f64) < 0.02 * frames as f64,
        "junk at the NatNet socket cost no frames: {invalid} of {frames} invalid"
    );
}

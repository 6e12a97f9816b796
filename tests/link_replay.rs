//! Replays through an on-path relay on loopback. The relay sits between the
//! console and a `robot-sim` process (both with the link key), forwards every
//! datagram and keeps a copy; the test then sends those copies again, from
//! the relay's own addresses (the ones each end takes for the other), in both
//! directions, during a trial, after a restart of the robot and after a
//! restart of the console. Every replay is refused and counted on the side
//! that received it, and every trial completes as if nothing happened.

use std::io::BufRead;
use std::net::{SocketAddr, UdpSocket};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::common::server::*;
use crate::common::*;
use crate::robot_sim::{LINK_KEY, Sim, call, free_udp_port, plan_and_approve, short_task, udp_options, wait_trials};
use ilc_console::cli::hardware::safety_limits;
use ilc_console::clock::Pacing;
use ilc_console::console::Console;
use ilc_console::control::Hardware;
use ilc_console::mocap::natnet::{NatNetClient, NatNetConfig};
use ilc_console::robot::{SafeLink, UdpLink};
use serde_json::Value;

/// Datagram types (byte 4 of the header).
const HELLO: u8 = 5;
const WELCOME: u8 = 6;
const CONFIRM: u8 = 7;

#[derive(Default)]
struct Captured {
    to_robot: Vec<Vec<u8>>,
    to_console: Vec<Vec<u8>>,
}

struct Relay {
    /// The address the console takes for the robot.
    front: UdpSocket,
    /// The address the robot takes for the console.
    back: UdpSocket,
    robot: SocketAddr,
    console: Arc<Mutex<Option<SocketAddr>>>,
    captured: Arc<Mutex<Captured>>,
    stop: Arc<AtomicBool>,
}

impl Relay {
    fn start(robot: SocketAddr) -> Relay {
        let front = UdpSocket::bind("127.0.0.1:0").unwrap();
        let back = UdpSocket::bind("127.0.0.1:0").unwrap();
        for s in [&front, &back] {
            s.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
        }
        let relay = Relay {
            front,
            back,
            robot,
            console: Arc::default(),
            captured: Arc::default(),
            stop: Arc::default(),
        };
        // Console → robot.
        {
            let (rx, tx) = (relay.front.try_clone().unwrap(), relay.back.try_clone().unwrap());
            let (console, captured, stop) = (relay.console.clone(), relay.captured.clone(), relay.stop.clone());
            std::thread::spawn(move || {
                let mut buf = [0u8; 4096];
                while !stop.load(Ordering::Relaxed) {
                    if let Ok((n, from)) = rx.recv_from(&mut buf) {
                        *console.lock().unwrap() = Some(from);
                        captured.lock().unwrap().to_robot.push(buf[..n].to_vec());
                        let _ = tx.send_to(&buf[..n], robot);
                    }
                }
            });
        }
        // Robot → console.
        {
            let (rx, tx) = (relay.back.try_clone().unwrap(), relay.front.try_clone().unwrap());
            let (console, captured, stop) = (relay.console.clone(), relay.captured.clone(), relay.stop.clone());
            std::thread::spawn(move || {
                let mut buf = [0u8; 4096];
                while !stop.load(Ordering::Relaxed) {
                    if let Ok((n, _)) = rx.recv_from(&mut buf) {
                        captured.lock().unwrap().to_console.push(buf[..n].to_vec());
                        if let Some(c) = *console.lock().unwrap() {
                            let _ = tx.send_to(&buf[..n], c);
                        }
                    }
                }
            });
        }
        relay
    }
    fn front_addr(&self) -> String {
        self.front.local_addr().unwrap().to_string()
    }
    /// Copies of everything forwarded so far.
    fn snapshot(&self) -> (Vec<Vec<u8>>, Vec<Vec<u8>>) {
        let c = self.captured.lock().unwrap();
        (c.to_robot.clone(), c.to_console.clone())
    }
    /// Sends `to_robot` to the robot from the console's apparent address and
    /// `to_console` to the console from the robot's, from a thread of its
    /// own, paced so that no socket buffer overflows (a flood the kernel
    /// drops would prove nothing about the receivers).
    fn replay(&self, to_robot: &[Vec<u8>], to_console: &[Vec<u8>]) {
        let console = self.console.lock().unwrap().expect("the console spoke");
        let (front, back, robot) = (
            self.front.try_clone().unwrap(),
            self.back.try_clone().unwrap(),
            self.robot,
        );
        let (to_robot, to_console) = (to_robot.to_vec(), to_console.to_vec());
        std::thread::spawn(move || {
            for (i, d) in to_robot.iter().enumerate() {
                back.send_to(d, robot).unwrap();
                if i % 8 == 7 {
                    std::thread::sleep(Duration::from_millis(4));
                }
            }
            for (i, d) in to_console.iter().enumerate() {
                front.send_to(d, console).unwrap();
                if i % 8 == 7 {
                    std::thread::sleep(Duration::from_millis(2));
                }
            }
        });
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// robot-sim with the key, its printed link counters kept as they come.
fn robot_sim(link: u16, natnet: u16) -> (Sim, Arc<Mutex<Value>>) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_ilc-console"))
        .current_dir(repo())
        .args(["robot-sim", "--bind", &format!("127.0.0.1:{link}")])
        .args(["--natnet", &format!("127.0.0.1:{natnet}"), "--link-key", LINK_KEY])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let counts = Arc::new(Mutex::new(Value::Null));
    let stdout = child.stdout.take().unwrap();
    let c = counts.clone();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stdout).lines().map_while(Result::ok) {
            if let Ok(v) = serde_json::from_str::<Value>(&line)
                && v.get("robot_link").is_some()
            {
                *c.lock().unwrap() = v["robot_link"].clone();
            }
        }
    });
    (Sim(child), counts)
}

fn console_over(relay: &Relay, natnet: u16, dir: &std::path::Path) -> Arc<Console> {
    let robot = humanoid();
    let mut udp = UdpLink::connect(&relay.front_addr(), "127.0.0.1:0", udp_options(15, 100)).unwrap();
    udp.wait_connected(Duration::from_secs(10))
        .expect("robot-sim answers through the relay");
    let config = NatNetConfig {
        rate_hz: 100.0,
        ..NatNetConfig::rigid_body("127.0.0.1", natnet, 1)
    };
    let hardware = Hardware {
        link: Box::new(SafeLink::new(udp, safety_limits(&robot))),
        mocap: Box::new(NatNetClient::connect(&config).unwrap()),
        pacing: Pacing::Realtime,
    };
    console_with(dir, hardware)
}

fn kind_count(datagrams: &[Vec<u8>], kind: u8) -> u64 {
    datagrams.iter().filter(|d| d.get(4) == Some(&kind)).count() as u64
}

fn n(v: &Value, key: &str) -> u64 {
    v[key].as_u64().unwrap_or(0)
}

async fn link_stats(http: &reqwest::Client, base: &str) -> Value {
    call(http, base, "GET", "/api/status", None).await.1["hardware"]["link_stats"].clone()
}

/// Waits (with a deadline) until `f` holds for robot-sim's counters.
async fn robot_counts_until(counts: &Arc<Mutex<Value>>, what: &str, f: impl Fn(&Value) -> bool) -> Value {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let c = counts.lock().unwrap().clone();
        if f(&c) {
            return c;
        }
        assert!(Instant::now() < deadline, "robot-sim's counters: {what}: {c}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

async fn console_stats_until(http: &reqwest::Client, base: &str, what: &str, f: impl Fn(&Value) -> bool) -> Value {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let s = link_stats(http, base).await;
        if f(&s) {
            return s;
        }
        assert!(Instant::now() < deadline, "the console's counters: {what}: {s}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// Runs trial `trial` of session `id`, calling `during` once it executes.
async fn trial_with(http: &reqwest::Client, base: &str, id: u64, trial: u64, during: impl FnOnce()) -> Value {
    plan_and_approve(http, base, id, trial).await;
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let (_, st) = call(http, base, "GET", &format!("/api/sessions/{id}"), None).await;
        if st["state"] == "executing" {
            break;
        }
        assert!(Instant::now() < deadline, "trial {trial} did not start: {st}");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    during();
    let trials = wait_trials(http, base, id, trial as usize).await;
    let t = trials[trial as usize - 1].clone();
    assert_eq!(t["outcome"], "completed", "trial {trial}: {t}");
    t
}

async fn new_session(http: &reqwest::Client, base: &str) -> u64 {
    call(http, base, "POST", "/api/control/take", None).await;
    let (s, session) = call(http, base, "POST", "/api/sessions", Some(short_task())).await;
    assert_eq!(s, 201, "{session}");
    session["id"].as_u64().unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replays_in_both_directions_are_refused_across_restarts_of_either_end() {
    let (link_port, natnet_port) = (free_udp_port(), free_udp_port());
    let robot_addr: SocketAddr = format!("127.0.0.1:{link_port}").parse().unwrap();
    let (sim, counts) = robot_sim(link_port, natnet_port);
    let relay = Relay::start(robot_addr);
    let dir = tempfile::tempdir().unwrap();
    let console = console_over(&relay, natnet_port, dir.path());
    let base = spawn(console.clone()).await;
    let http = reqwest::Client::new();
    let id = new_session(&http, &base).await;
    let first = trial_with(&http, &base, id, 1, || {}).await;
    let samples = first["samples"].as_u64().unwrap();

    // 1. Inside the session, during trial 2: everything captured so far,
    //    both ways, from the addresses each end trusts.
    let (to_robot, to_console) = relay.snapshot();
    let before_console = link_stats(&http, &base).await;
    let before_robot = counts.lock().unwrap().clone();
    let second = trial_with(&http, &base, id, 2, || relay.replay(&to_robot, &to_console)).await;
    assert_eq!(second["samples"].as_u64().unwrap(), samples, "{second}");
    // Replayed states and heartbeats: refused as replays; the old welcome
    // and the welcomes robot-sim sent to the replayed hellos: foreign.
    let hellos = kind_count(&to_robot, HELLO);
    let expect_replayed = n(&before_console, "replayed") + to_console.len() as u64 - kind_count(&to_console, WELCOME);
    let console_after = console_stats_until(&http, &base, "replays refused", |s| {
        n(s, "replayed") >= expect_replayed
            && n(s, "foreign_session")
                >= n(&before_console, "foreign_session") + kind_count(&to_console, WELCOME) + hellos
    })
    .await;
    assert_eq!(n(&console_after, "replayed"), expect_replayed, "{console_after}");
    assert_eq!(n(&console_after, "sessions"), 1, "{console_after}");
    let robot_after = robot_counts_until(&counts, "replays refused", |c| {
        n(c, "replayed") >= n(&before_robot, "replayed") + to_robot.len() as u64 - hellos
    })
    .await;
    assert_eq!(
        n(&robot_after, "replayed"),
        n(&before_robot, "replayed") + to_robot.len() as u64 - hellos,
        "{robot_after}"
    );
    assert_eq!(
        n(&robot_after, "sessions"),
        1,
        "a replayed hello opened nothing: {robot_after}"
    );

    // 2. The robot restarts: a new session, and the first run's datagrams
    //    are foreign to both ends.
    drop(sim);
    let (sim, counts) = robot_sim(link_port, natnet_port);
    console_stats_until(&http, &base, "a second session", |s| n(s, "sessions") == 2).await;
    robot_counts_until(&counts, "the new session", |c| n(c, "sessions") == 1).await;
    let before_console = link_stats(&http, &base).await;
    let third = trial_with(&http, &base, id, 3, || relay.replay(&to_robot, &to_console)).await;
    assert_eq!(third["samples"].as_u64().unwrap(), samples, "{third}");
    let old_session_datagrams = to_robot.len() as u64 - hellos;
    robot_counts_until(&counts, "the old robot's session is foreign", |c| {
        n(c, "foreign_session") >= old_session_datagrams && n(c, "replayed") == 0 && n(c, "sessions") == 1
    })
    .await;
    let console_after = console_stats_until(&http, &base, "the old robot's states are foreign", |s| {
        n(s, "foreign_session") >= n(&before_console, "foreign_session") + to_console.len() as u64 + hellos
    })
    .await;
    assert_eq!(
        n(&console_after, "replayed"),
        n(&before_console, "replayed"),
        "{console_after}"
    );
    assert_eq!(n(&console_after, "sessions"), 2, "{console_after}");

    // 3. The console restarts: its old sessions' commands are foreign to the
    //    robot, and the stream is not redirected to where replays come from.
    console.shutdown(Duration::from_secs(10));
    drop(console);
    let (to_robot, to_console) = relay.snapshot();
    let dir2 = tempfile::tempdir().unwrap();
    let console = console_over(&relay, natnet_port, dir2.path());
    let base = spawn(console.clone()).await;
    let id = new_session(&http, &base).await;
    robot_counts_until(&counts, "the restarted console's session", |c| n(c, "sessions") == 2).await;
    let before_robot = counts.lock().unwrap().clone();
    let fourth = trial_with(&http, &base, id, 1, || relay.replay(&to_robot, &to_console)).await;
    assert_eq!(fourth["samples"].as_u64().unwrap(), samples, "{fourth}");
    let hellos = kind_count(&to_robot, HELLO);
    // Foreign, except the old console's confirm of its session with this
    // robot run: a replayed confirm, refused as such.
    let refused = |c: &Value| n(c, "foreign_session") + n(c, "replayed");
    let robot_after = robot_counts_until(&counts, "the old consoles' datagrams are refused", |c| {
        refused(c) >= refused(&before_robot) + to_robot.len() as u64 - hellos
    })
    .await;
    let replayed_confirms = n(&robot_after, "replayed") - n(&before_robot, "replayed");
    assert!(
        (1..=kind_count(&to_robot, CONFIRM)).contains(&replayed_confirms),
        "{replayed_confirms} replayed confirms: {robot_after}"
    );
    assert_eq!(n(&robot_after, "sessions"), 2, "{robot_after}");
    let console_after = link_stats(&http, &base).await;
    assert_eq!(n(&console_after, "sessions"), 1, "{console_after}");
    assert_eq!(n(&console_after, "replayed"), 0, "{console_after}");
    console.shutdown(Duration::from_secs(10));
    drop(sim);
}

//! The whole chain over real sockets: `ilc-console robot-sim` as its own
//! process (UDP robot link + NatNet mocap), the console's UDP and NatNet
//! clients, and trials driven through the HTTP API; then the link dies mid-trial.

use crate::common;

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::server::*;
use common::*;
use ilc_console::cli::hardware::safety_limits;
use ilc_console::clock::Pacing;
use ilc_console::control::Hardware;
use ilc_console::mocap::MocapSource;
use ilc_console::mocap::natnet::{NatNetClient, NatNetConfig};
use ilc_console::robot::{RobotLink, SafeLink, UdpLink, UdpLinkOptions};
use serde_json::{Value, json};

pub(crate) fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

pub(crate) struct Sim(pub(crate) Child);
impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

pub(crate) fn start_robot_sim(link: u16, natnet: u16, version: &str) -> Sim {
    start_robot_sim_with(link, natnet, version, &[])
}

/// The link key the tests' robot-sim and consoles share unless a test says otherwise.
pub(crate) const LINK_KEY: &str = "a1b2c3d4e5f60718293a4b5c6d7e8f90";

pub(crate) fn start_robot_sim_with(link: u16, natnet: u16, version: &str, extra: &[&str]) -> Sim {
    let keyed = extra.iter().any(|a| *a == "--link-key" || *a == "--insecure-no-key");
    let default_key: &[&str] = if keyed { &[] } else { &["--link-key", LINK_KEY] };
    let child = Command::new(env!("CARGO_BIN_EXE_ilc-console"))
        .current_dir(repo())
        .args([
            "robot-sim",
            "--bind",
            &format!("127.0.0.1:{link}"),
            "--natnet",
            &format!("127.0.0.1:{natnet}"),
            "--natnet-version",
            version,
        ])
        .args(extra)
        .args(default_key)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    Sim(child)
}

fn connect(link: u16, natnet: u16) -> Hardware {
    // Twelve periods: the console, robot-sim and the test share two cores.
    connect_to(&format!("127.0.0.1:{link}"), natnet, udp_options(15, 100))
}

/// The UDP link to `link` (a robot-sim, or a relay in front of one) with
/// `options`, once it answers, and NatNet from robot-sim's `natnet` port.
pub(crate) fn connect_to(link: &str, natnet: u16, options: UdpLinkOptions) -> Hardware {
    let robot = humanoid();
    let mut udp = UdpLink::connect(link, "127.0.0.1:0", options).unwrap();
    udp.wait_connected(Duration::from_secs(10)).expect("robot-sim answers");
    let config = NatNetConfig {
        rate_hz: 100.0,
        ..NatNetConfig::rigid_body("127.0.0.1", natnet, 1)
    };
    let mocap = NatNetClient::connect(&config).unwrap();
    Hardware {
        link: Box::new(SafeLink::new(udp, safety_limits(&robot))),
        mocap: Box::new(mocap),
        pacing: Pacing::Realtime,
    }
}

/// A 2.5 s custom task near the glass task's start, sent as timed poses.
pub(crate) fn short_task() -> Value {
    let robot = humanoid();
    let glass = robot.glass.as_ref().unwrap();
    let q = glass.orientation.coords;
    let points: Vec<[f64; 8]> = (0..=10)
        .map(|i| {
            let t = i as f64 * 0.25;
            let s = ilc_core::tasks::minimum_jerk(t / 2.5);
            let p = glass.start_m + (glass.end_m - glass.start_m) * 0.3 * s;
            [t, p.x, p.y, p.z, q.x, q.y, q.z, q.w]
        })
        .collect();
    json!({"task": "custom", "points": points, "law": "secant"})
}

pub(crate) async fn call(
    http: &reqwest::Client,
    base: &str,
    method: &str,
    path: &str,
    body: Option<Value>,
) -> (u16, Value) {
    common::request(http, &format!("{base}{path}"), method, OPERATOR, body).await
}

/// Plans trial `trial` and approves exactly that plan.
pub(crate) async fn plan_and_approve(http: &reqwest::Client, base: &str, id: u64, trial: u64) {
    let (s, p) = call(http, base, "POST", &format!("/api/sessions/{id}/plan"), None).await;
    assert_eq!(s, 200, "{p}");
    assert_eq!(p["trial"], trial, "{p}");
    let approval = json!({"plan_id": p["plan_id"]});
    let (s, v) = call(
        http,
        base,
        "POST",
        &format!("/api/sessions/{id}/approve"),
        Some(approval),
    )
    .await;
    assert_eq!(s, 202, "{v}");
}

pub(crate) async fn wait_trials(http: &reqwest::Client, base: &str, id: u64, n: usize) -> Vec<Value> {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let (_, st) = call(http, base, "GET", &format!("/api/sessions/{id}"), None).await;
        let trials = st["trials"].as_array().cloned().unwrap_or_default();
        if trials.len() >= n && st["state"] != "executing" {
            return trials;
        }
        assert!(Instant::now() < deadline, "trial {n} did not finish: {st}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn learning_over_udp_and_natnet_against_a_robot_sim_process_and_surviving_its_death() {
    let (link_port, natnet_port) = (free_udp_port(), free_udp_port());
    let sim = start_robot_sim(link_port, natnet_port, "4.1");
    let hardware = connect(link_port, natnet_port);
    assert!(
        hardware.mocap.describe().contains("natnet 4.1"),
        "{}",
        hardware.mocap.describe()
    );
    let dir = tempfile::tempdir().unwrap();
    let console = console_with(dir.path(), hardware);
    let base = spawn(console.clone()).await;
    let http = reqwest::Client::new();
    call(&http, &base, "POST", "/api/control/take", None).await;
    let (s, session) = call(&http, &base, "POST", "/api/sessions", Some(short_task())).await;
    assert_eq!(s, 201, "{session}");
    let id = session["id"].as_u64().unwrap();

    for trial in 1..=2 {
        plan_and_approve(&http, &base, id, trial as u64).await;
        let trials = wait_trials(&http, &base, id, trial).await;
        let t = &trials[trial - 1];
        assert_eq!(t["outcome"], "completed", "{t}");
        assert_eq!(t["learned_from"], true, "{t}");
        assert!(t["mocap_gap_fraction"].as_f64().unwrap() < 0.05, "{t}");
    }
    let trials = wait_trials(&http, &base, id, 2).await;
    let (e1, e2) = (
        trials[0]["e_norm"].as_f64().unwrap(),
        trials[1]["e_norm"].as_f64().unwrap(),
    );
    assert!(e1 > 1e-3 && e2 < e1 / 10.0, "learning over the wire: {e1:e} -> {e2:e}");
    let (_, status) = call(&http, &base, "GET", "/api/status", None).await;
    let hw = &status["hardware"];
    assert!(hw["link"].as_str().unwrap().starts_with("udp"));
    assert!(hw["link_stats"]["states_received"].as_u64().unwrap() > 500, "{hw}");
    assert!(hw["link_stats"]["commands_sent"].as_u64().unwrap() > 500, "{hw}");
    assert!(hw["jitter_p99_ms"].as_f64().unwrap() < 8.3, "{hw}");

    // Kill the robot mid-trial: the trial aborts within a few periods, its
    // samples are kept, and the session stays usable.
    plan_and_approve(&http, &base, id, 3).await;
    tokio::time::sleep(Duration::from_millis(2500)).await; // into the trial itself, past the approach
    drop(sim);
    let killed_at = Instant::now();
    let trials = wait_trials(&http, &base, id, 3).await;
    let t = &trials[2];
    assert_eq!(t["outcome"], "aborted", "{t}");
    assert!(t["abort_reason"].as_str().unwrap().contains("silent"), "{t}");
    assert!(killed_at.elapsed() < Duration::from_secs(5));
    let (_, st) = call(&http, &base, "GET", &format!("/api/sessions/{id}"), None).await;
    assert_eq!(st["state"], "ready");
    let (s, data) = call(&http, &base, "GET", &format!("/api/sessions/{id}/trials/3"), None).await;
    assert_eq!(s, 200);
    assert_eq!(
        data["data"]["times_s"].as_array().unwrap().len() as u64,
        t["samples"].as_u64().unwrap()
    );
    // Between trials the status bar sees the link dead...
    let status_until = |what: &'static str, f: fn(&Value) -> bool| {
        let (http, base) = (http.clone(), base.clone());
        async move {
            let deadline = Instant::now() + Duration::from_secs(30);
            loop {
                let (_, st) = call(&http, &base, "GET", "/api/status", None).await;
                if f(&st["hardware"]) {
                    return st;
                }
                assert!(Instant::now() < deadline, "{what}: {st}");
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        }
    };
    status_until("the link reported dead", |hw| hw["link_alive"] == false).await;
    // ...until the controller comes back (a reboot: its seq starts over).
    let _sim = start_robot_sim(link_port, natnet_port, "4.1");
    let st = status_until("the link alive again", |hw| {
        hw["link_alive"] == true && hw["link_stats"]["sessions"].as_u64().unwrap() >= 2
    })
    .await;
    assert_eq!(st["hardware"]["robot_status"], "holding", "{st}");
    // The next plan is still the one after trial 2 (the aborted trial taught
    // nothing), and it runs on the restarted controller.
    let (s, p) = call(&http, &base, "POST", &format!("/api/sessions/{id}/plan"), None).await;
    assert_eq!(s, 200);
    assert_eq!(p["trial"], 4);
    let approval = json!({"plan_id": p["plan_id"]});
    let (s, v) = call(
        &http,
        &base,
        "POST",
        &format!("/api/sessions/{id}/approve"),
        Some(approval),
    )
    .await;
    assert_eq!(s, 202, "{v}");
    let trials = wait_trials(&http, &base, id, 4).await;
    assert_eq!(trials[3]["outcome"], "completed", "{}", trials[3]);
    assert_eq!(trials[3]["learned_from"], true, "{}", trials[3]);
}

pub(crate) fn udp_options(joints: usize, silence_ms: u64) -> UdpLinkOptions {
    UdpLinkOptions {
        joints,
        period_s: 1.0 / 120.0,
        silence: Duration::from_millis(silence_ms),
        // Generous on a shared 2-core machine; the product's default is 6.
        ack_periods: 24,
        key: ilc_formats::link::LinkKey::from_hex(LINK_KEY),
    }
}

/// The UDP link to a robot-sim on `port` with `joints` joints, once it answers.
fn robot_sim_link(port: u16, joints: usize) -> UdpLink {
    let mut udp = UdpLink::connect(&format!("127.0.0.1:{port}"), "127.0.0.1:0", udp_options(joints, 100)).unwrap();
    udp.wait_connected(Duration::from_secs(10)).expect("robot-sim answers");
    udp
}

/// Polls until 20 tool poses arrived (within 10 s), keeping the simulated
/// robot's link alive while frames flow.
fn wait_for_poses(udp: &mut UdpLink, mocap: &mut NatNetClient, what: &str) {
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut poses = 0;
    while poses < 20 {
        assert!(Instant::now() < deadline, "{poses} frames in 10 s ({what})");
        udp.heartbeat().unwrap();
        poses += mocap.poll().unwrap().iter().filter(|f| f.pose.is_some()).count();
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn the_udp_link_counts_garbage_and_reports_silence() {
    // A fake robot that answers with garbage, a wrong joint count, a gap, a
    // replay and then a valid state, so every counter moves.
    use ilc_console::robot::fresh_nonce;
    use ilc_formats::link::{Payload, Received, Responder, RobotStatus};
    let robot = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = robot.local_addr().unwrap().port();
    let options = udp_options(3, 50);
    let mut session = Responder::new(options.key.clone(), &fresh_nonce());
    let mut link = UdpLink::connect(&format!("127.0.0.1:{port}"), "127.0.0.1:0", options).unwrap();
    let mut buf = [0u8; 1024];
    let clock = Instant::now();
    let console_addr = loop {
        let (n, from) = robot.recv_from(&mut buf).unwrap();
        match session.open(&buf[..n], from, clock.elapsed().as_nanos() as u64) {
            Ok(Received::Hello { reply }) => {
                robot.send_to(&reply, from).unwrap();
            }
            Ok(Received::Datagram { new_session: true, .. }) => break from,
            other => panic!("{other:?}"),
        }
    };
    assert!(matches!(
        link.state(),
        Err(ilc_console::robot::LinkError::Silent { .. })
    ));
    let mut state = |n: usize| {
        let payload = Payload::State {
            ack_seq: 0,
            status: RobotStatus::Tracking,
            positions: vec![0.1; n],
        };
        session.seal(payload, clock.elapsed().as_nanos() as u64).unwrap().1
    };
    let (wrong_count, first, lost_a, lost_b, after_gap) = (state(5), state(3), state(3), state(3), state(3));
    robot.send_to(b"garbage", console_addr).unwrap();
    robot.send_to(&wrong_count, console_addr).unwrap();
    robot.send_to(&first, console_addr).unwrap();
    robot.send_to(&after_gap, console_addr).unwrap(); // two lost in between
    robot.send_to(&lost_b, console_addr).unwrap(); // too late: refused as a replay
    robot.send_to(&first, console_addr).unwrap(); // a replay
    drop(lost_a);
    link.wait_connected(Duration::from_secs(2)).unwrap();
    let deadline = Instant::now() + Duration::from_secs(2);
    while link.stats().replayed < 2 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(5));
    }
    let stats = link.stats();
    assert_eq!(stats.malformed, 2, "{stats:?}");
    assert_eq!(stats.lost, 2, "{stats:?}");
    assert_eq!(stats.replayed, 2, "{stats:?}");
    assert_eq!(stats.states_received, 2, "{stats:?}");
    assert_eq!(link.state().unwrap().positions, vec![0.1; 3]);
    std::thread::sleep(Duration::from_millis(80));
    assert!(
        matches!(link.state(), Err(ilc_console::robot::LinkError::Silent { .. })),
        "silent after the timeout"
    );
}

#[test]
fn robot_sim_with_a_link_key_answers_only_authenticated_datagrams() {
    use ilc_formats::link::LinkKey;
    let key_hex = "0f1e2d3c4b5a69788796a5b4c3d2e1f0";
    let (link_port, natnet_port) = (free_udp_port(), free_udp_port());
    let _sim = start_robot_sim_with(link_port, natnet_port, "4.1", &["--link-key", key_hex]);
    let addr = format!("127.0.0.1:{link_port}");
    // With the key: states arrive, tagged.
    let keyed = UdpLinkOptions {
        key: LinkKey::from_hex(key_hex),
        ..udp_options(15, 100)
    };
    let mut link = UdpLink::connect(&addr, "127.0.0.1:0", keyed).unwrap();
    link.wait_connected(Duration::from_secs(10))
        .expect("robot-sim answers a keyed console");
    assert_eq!(link.stats().unauthenticated, 0);
    // Without it: robot-sim ignores the console, which hears nothing.
    let unkeyed = UdpLinkOptions {
        key: None,
        ..udp_options(15, 100)
    };
    let mut plain = UdpLink::connect(&addr, "127.0.0.1:0", unkeyed).unwrap();
    assert!(plain.wait_connected(Duration::from_millis(500)).is_err());
    assert!(link.state().is_ok(), "the keyed console is still served");
}

#[test]
fn natnet_multicast_works_on_the_loopback_interface_alone() {
    // robot-sim streams to a multicast group from a socket bound to
    // 127.0.0.1 (so IP_MULTICAST_IF is loopback and the TTL 0: nothing
    // leaves the host); the console joins the group on 127.0.0.1 only.
    let (link, natnet, data) = (free_udp_port(), free_udp_port(), free_udp_port());
    let group = "239.255.42.99";
    let _sim = start_robot_sim_with(link, natnet, "4.1", &["--natnet-multicast", &format!("{group}:{data}")]);
    let mut udp = robot_sim_link(link, 15);
    let config = NatNetConfig {
        multicast_group: Some(group.into()),
        multicast_interface: Some("127.0.0.1".into()),
        data_port: data,
        rate_hz: 100.0,
        ..NatNetConfig::rigid_body("127.0.0.1", natnet, 1)
    };
    let mut mocap = NatNetClient::connect(&config).unwrap();
    assert!(
        mocap
            .describe()
            .contains(&format!("multicast {group}:{data} on 127.0.0.1"))
    );
    wait_for_poses(&mut udp, &mut mocap, "multicast");

    // The sender's interface option, read back: loopback.
    let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    ilc_console::socket_options::set_multicast_interface(&s, std::net::Ipv4Addr::LOCALHOST).unwrap();
    let mut addr = libc::in_addr { s_addr: 0 };
    let mut len = std::mem::size_of::<libc::in_addr>() as libc::socklen_t;
    // SAFETY: a valid socket, and a buffer of the size passed.
    let rc = unsafe {
        use std::os::fd::AsRawFd;
        libc::getsockopt(
            s.as_raw_fd(),
            libc::IPPROTO_IP,
            libc::IP_MULTICAST_IF,
            (&mut addr as *mut libc::in_addr).cast(),
            &mut len,
        )
    };
    assert_eq!(rc, 0);
    assert_eq!(
        std::net::Ipv4Addr::from(addr.s_addr.to_ne_bytes()),
        std::net::Ipv4Addr::LOCALHOST
    );
}

#[test]
fn robot_sim_serves_the_version_the_console_forces_and_its_rigid_body_by_name() {
    for (serves, forced) in [("4.1", "3.1"), ("3.1", "4.1")] {
        let (link, natnet) = (free_udp_port(), free_udp_port());
        let _sim = start_robot_sim_with(link, natnet, serves, &["--natnet-rigid-body", "pen"]);
        let mut udp = robot_sim_link(link, 15);
        let config = NatNetConfig {
            version: Some(forced.into()),
            rigid_body: Some("pen".into()),
            rigid_body_id: None,
            rate_hz: 100.0,
            ..NatNetConfig::rigid_body("127.0.0.1", natnet, 0)
        };
        let mut mocap = NatNetClient::connect(&config).unwrap();
        assert!(
            mocap.describe().contains(&format!("natnet {forced}")),
            "{}",
            mocap.describe()
        );
        wait_for_poses(&mut udp, &mut mocap, &format!("{serves} → {forced}"));
        let counters = mocap.counters();
        assert_eq!(counters.malformed, 0, "every frame decoded in the forced layout");
        assert_eq!(counters.model_definitions, 1);
    }
}

/// Moves robot-sim's arm to `target` over `seconds` as a teach pendant
/// would (straight in joint space, one command per period), then holds.
fn jog(udp: &mut UdpLink, from: &[f64], target: &[f64], seconds: f64, seq: &mut u64) {
    use ilc_console::clock::{Pacer, RealTime};
    let periods = (seconds * 120.0) as usize;
    let mut pacer = RealTime::new();
    for k in 1..=periods {
        let s = k as f64 / periods as f64;
        let q: Vec<f64> = from.iter().zip(target).map(|(a, b)| a + (b - a) * s).collect();
        pacer.wait_period(1.0 / 120.0);
        *seq += 1;
        udp.send(*seq, &q).unwrap();
    }
    // Settle on the target, then hold still.
    for _ in 0..30 {
        pacer.wait_period(1.0 / 120.0);
        *seq += 1;
        udp.send(*seq, target).unwrap();
    }
    udp.hold().unwrap();
    let deadline = Instant::now() + Duration::from_secs(5);
    while udp.state().unwrap().status != ilc_console::robot::RobotStatus::Holding {
        assert!(Instant::now() < deadline, "robot-sim did not report holding");
        udp.heartbeat().unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn registration_recovers_a_hidden_y_up_mocap_world_and_tool_offset_from_held_poses() {
    use ilc_console::clock::RealTime;
    use ilc_console::mocap::{Offset, UpAxis};
    use ilc_console::registration::{CaptureSettings, capture_held_pose, solve};
    use ilc_core::kinematics::pose_error;
    // robot-sim streams Motive-style: a Y-up world 1.5 m in front of and
    // rotated about the robot, and the rigid body 4 cm off the tool. Its
    // robot is built exactly to the model (no geometry, offset, sensor or
    // compliance errors): otherwise the model's own errors, which the hand–eye
    // problem cannot tell from the registration, would blur what is tested.
    let dir = tempfile::tempdir().unwrap();
    let mut config = std::fs::read_to_string(repo().join("config/humanoid.toml")).unwrap();
    for key in [
        "link_length_error_m",
        "axis_misalignment_rad",
        "joint_offset_rad",
        "pot_gain_error",
        "pot_bias_rad",
        "body_compliance_rad_per_nm",
        "arm_compliance_rad_per_nm",
    ] {
        let start = config.find(&format!("\n{key} = ")).expect(key) + 1;
        let end = start + config[start..].find('\n').unwrap();
        config.replace_range(start..end, &format!("{key} = 0.0"));
    }
    let urdf = repo().join("assets/humanoid/humanoid.urdf");
    config = config.replace(
        "\"../assets/humanoid/humanoid.urdf\"",
        &format!("{:?}", urdf.display().to_string()),
    );
    let exact = dir.path().join("exact.toml");
    std::fs::write(&exact, config).unwrap();
    let (link, natnet) = (free_udp_port(), free_udp_port());
    let world = Offset {
        xyz: [1.5, -0.3, 0.2],
        rpy: [0.0, 0.0, 2.0],
    };
    let body = Offset {
        xyz: [0.0, 0.04, -0.02],
        rpy: [0.3, 0.0, 0.0],
    };
    let six = |o: &Offset| {
        format!(
            "{},{},{},{},{},{}",
            o.xyz[0], o.xyz[1], o.xyz[2], o.rpy[0], o.rpy[1], o.rpy[2]
        )
    };
    let _sim = start_robot_sim_with(
        link,
        natnet,
        "4.1",
        &[
            "--config",
            exact.to_str().unwrap(),
            "--natnet-up-axis",
            "y",
            "--natnet-base-from-world",
            &six(&world),
            "--natnet-body-from-tool",
            &six(&body),
        ],
    );
    let robot = humanoid();
    let dof = robot.model.dof();
    let mut udp = robot_sim_link(link, dof);
    // The console is told nothing about the world: identity registration.
    let mut mocap = NatNetClient::connect(&NatNetConfig {
        rate_hz: 120.0,
        ..NatNetConfig::rigid_body("127.0.0.1", natnet, 1)
    })
    .unwrap();
    let start = udp.state().unwrap().positions;
    let (lo, hi) = (robot.model.lower_limits(), robot.model.upper_limits());
    // Six held poses that turn the tool far about different axes.
    let mut targets = Vec::new();
    for k in 0..6usize {
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        let mut q = start.clone();
        for (j, qj) in q.iter_mut().enumerate() {
            let delta = if (j + k) % 3 == 0 { 0.7 * sign } else { -0.3 * sign };
            *qj = (*qj + delta).clamp(lo[j] + 0.05, hi[j] - 0.05);
        }
        targets.push(q);
    }
    let mut seq = 1u64 << 40;
    let mut from = start;
    let mut poses = Vec::new();
    for target in &targets {
        jog(&mut udp, &from, target, 0.7, &mut seq);
        let mut pacer = RealTime::new();
        let settings = CaptureSettings::default();
        let pose = capture_held_pose(&mut udp, &mut mocap, &mut pacer, &robot.model, &settings, &|| false).unwrap();
        poses.push(pose);
        from = target.clone();
    }
    let report = solve(&poses, UpAxis::Y).unwrap();
    let hidden = NatNetConfig {
        base_from_world: world.clone(),
        up_axis: UpAxis::Y,
        ..NatNetConfig::rigid_body("", 0, 1)
    }
    .placement()
    .registration();
    let found = NatNetConfig {
        base_from_world: Offset {
            xyz: report.base_from_world.xyz,
            rpy: report.base_from_world.rpy,
        },
        up_axis: UpAxis::Y,
        ..NatNetConfig::rigid_body("", 0, 1)
    }
    .placement()
    .registration();
    let e = pose_error(&hidden, &found);
    assert!(
        e.fixed_rows::<3>(0).norm() < 0.002 && e.fixed_rows::<3>(3).norm() < 0.1f64.to_radians(),
        "base_from_world off by {e:?}: {report:?}"
    );
    let found_body = Offset {
        xyz: report.body_from_tool.xyz,
        rpy: report.body_from_tool.rpy,
    }
    .pose();
    let eb = pose_error(&body.pose(), &found_body);
    assert!(
        eb.fixed_rows::<3>(0).norm() < 0.002 && eb.fixed_rows::<3>(3).norm() < 0.1f64.to_radians(),
        "body_from_tool off by {eb:?}: {report:?}"
    );
    assert_eq!(report.poses, 6);
    assert!(report.rms_position_m < 0.001, "{report:?}");
    assert!(report.toml.contains("up_axis = \"y\"") && report.toml.contains("[server.mocap.base_from_world]"));
    eprintln!(
        "registration: rms {:.4} m, {:.3}°, condition {:.1e}; world off {:.4} m",
        report.rms_position_m,
        report.rms_rotation_deg,
        report.condition,
        e.fixed_rows::<3>(0).norm()
    );
}

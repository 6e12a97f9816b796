//! `ilc-console link-check` (docs/safety.md §4): robot-sim meets R1–R3; a
//! controller that starts moving once the console falls silent fails R3,
//! named, and the command exits non-zero.

use std::net::UdpSocket;
use std::path::Path;
use std::process::Output;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use crate::common::*;
use crate::robot_sim::{LINK_KEY, free_udp_port, start_robot_sim};
use ilc_console::robot::fresh_nonce;
use ilc_formats::link::{LinkKey, Payload, Received, Responder, RobotStatus};
use serde_json::Value;

/// The humanoid's config with a UDP link to `port`.
fn config(dir: &Path, port: u16) -> std::path::PathBuf {
    let urdf = repo().join("assets/humanoid/humanoid.urdf");
    let text = std::fs::read_to_string(repo().join("config/humanoid.toml"))
        .unwrap()
        .replace("../assets/humanoid/humanoid.urdf", urdf.to_str().unwrap());
    let text = format!(
        "{text}\n[server.robot_link]\nkind = \"udp\"\naddress = \"127.0.0.1:{port}\"\nlocal = \"127.0.0.1:0\"\nkey_hex = \"{LINK_KEY}\"\n"
    );
    write_temp(dir, "udp.toml", &text)
}

fn link_check(config: &Path) -> (Output, Vec<Value>) {
    link_check_with(config, &[])
}

fn link_check_with(config: &Path, extra: &[&str]) -> (Output, Vec<Value>) {
    let out = console_cli()
        .args(["link-check", "--json", "--config"])
        .arg(config)
        .args(extra)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let findings = stdout
        .lines()
        .find_map(|l| serde_json::from_str::<Value>(l).ok())
        .and_then(|v| v["findings"].as_array().cloned())
        .unwrap_or_default();
    (out, findings)
}

fn verdict<'a>(findings: &'a [Value], requirement: &str) -> &'a Value {
    findings
        .iter()
        .find(|f| f["requirement"] == requirement)
        .unwrap_or_else(|| panic!("{requirement} missing: {findings:?}"))
}

#[test]
fn robot_sim_meets_every_requirement_link_check_observes() {
    let (port, natnet) = (free_udp_port(), free_udp_port());
    let _sim = start_robot_sim(port, natnet, "4.1");
    let dir = tempfile::tempdir().unwrap();
    let (out, findings) = link_check(&config(dir.path(), port));
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(findings.len(), 3, "{findings:?}");
    for r in ["state_stream", "hold_on_command", "hold_on_silence"] {
        assert_eq!(verdict(&findings, r)["passed"], true, "{:?}", verdict(&findings, r));
    }
    // Tracking in place: the hold and the watchdog stop a tracking robot.
    let (out, findings) = link_check_with(&config(dir.path(), port), &["--track-in-place"]);
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    for r in ["state_stream", "hold_on_command", "hold_on_silence"] {
        let f = verdict(&findings, r);
        assert_eq!(f["passed"], true, "{f}");
    }
    assert!(
        verdict(&findings, "hold_on_silence")["detail"]
            .as_str()
            .unwrap()
            .starts_with("tracked in place")
    );
}

/// How a fake controller misbehaves.
#[derive(Clone, Copy, PartialEq)]
enum Fault {
    /// Starts drifting (and says it tracks) once the console is silent 100 ms.
    RunsAway,
    /// Applies commands and holds when told, but has no silence watchdog.
    NoWatchdog,
}

/// A controller that answers the protocol, holds when told, and fails as `fault` says.
fn faulty_controller(stop: Arc<AtomicBool>, fault: Fault) -> u16 {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    socket.set_nonblocking(true).unwrap();
    let port = socket.local_addr().unwrap().port();
    std::thread::spawn(move || {
        let clock = Instant::now();
        let mut session = Responder::new(LinkKey::from_hex(LINK_KEY), &fresh_nonce());
        let mut q = vec![0.0; 15];
        let mut heard = Instant::now();
        let (mut tracking, mut ack) = (false, 0);
        let mut buf = [0u8; 4096];
        while !stop.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_micros(8333));
            while let Ok((n, from)) = socket.recv_from(&mut buf) {
                match session.open(&buf[..n], from, clock.elapsed().as_nanos() as u64) {
                    Ok(Received::Hello { reply }) => {
                        let _ = socket.send_to(&reply, from);
                    }
                    Ok(Received::Datagram { datagram, .. }) => {
                        heard = Instant::now();
                        match datagram.payload {
                            Payload::Command { positions } => {
                                (tracking, ack, q) = (true, datagram.seq, positions);
                            }
                            Payload::Hold => tracking = false,
                            _ => {}
                        }
                    }
                    Err(_) => {}
                }
            }
            let silent = heard.elapsed() > Duration::from_millis(100);
            match fault {
                Fault::RunsAway if silent => {
                    q[0] += 0.001;
                    tracking = true;
                }
                // Without a watchdog it keeps tracking its last command.
                Fault::NoWatchdog | Fault::RunsAway => {}
            }
            let payload = Payload::State {
                ack_seq: ack,
                status: if tracking {
                    RobotStatus::Tracking
                } else {
                    RobotStatus::Holding
                },
                positions: q.clone(),
            };
            if let Some((to, bytes)) = session.seal(payload, clock.elapsed().as_nanos() as u64) {
                let _ = socket.send_to(&bytes, to);
            }
        }
    });
    port
}

#[test]
fn a_controller_that_moves_after_silence_fails_r3_by_name() {
    let stop = Arc::new(AtomicBool::new(false));
    let port = faulty_controller(stop.clone(), Fault::RunsAway);
    let dir = tempfile::tempdir().unwrap();
    let (out, findings) = link_check(&config(dir.path(), port));
    stop.store(true, Ordering::Relaxed);
    assert!(!out.status.success());
    assert_eq!(verdict(&findings, "state_stream")["passed"], true, "{findings:?}");
    assert_eq!(verdict(&findings, "hold_on_command")["passed"], true, "{findings:?}");
    let r3 = verdict(&findings, "hold_on_silence");
    assert_eq!(r3["passed"], false, "{r3}");
    assert!(r3["detail"].as_str().unwrap().contains("not holding"), "{r3}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("R3"), "the failure names the requirement: {stderr}");
}

#[test]
fn a_controller_without_a_silence_watchdog_fails_r3_when_it_tracks_in_place() {
    let stop = Arc::new(AtomicBool::new(false));
    let port = faulty_controller(stop.clone(), Fault::NoWatchdog);
    let dir = tempfile::tempdir().unwrap();
    // Heartbeats and a hold only: a holding robot holds; nothing is proven.
    let (out, findings) = link_check(&config(dir.path(), port));
    assert!(out.status.success(), "{findings:?}");
    let r3 = verdict(&findings, "hold_on_silence");
    assert!(r3["detail"].as_str().unwrap().contains("not exercised"), "{r3}");
    // Tracking in place, then silent: it keeps saying it tracks.
    let (out, findings) = link_check_with(&config(dir.path(), port), &["--track-in-place"]);
    stop.store(true, Ordering::Relaxed);
    assert!(!out.status.success());
    assert_eq!(verdict(&findings, "hold_on_command")["passed"], true, "{findings:?}");
    let r3 = verdict(&findings, "hold_on_silence");
    assert_eq!(r3["passed"], false, "{r3}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("R3"));
}

#[test]
fn link_check_refuses_while_a_console_runs_on_the_configs_data_folder() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let config = config(dir.path(), free_udp_port());
    let text = std::fs::read_to_string(&config).unwrap();
    std::fs::write(
        &config,
        format!("{text}\n[server]\ndata_dir = {:?}\n", data.to_str().unwrap()),
    )
    .unwrap();
    let console = crate::common::process::serve(crate::common::process::serve_command(
        &data,
        "link-check-operator-token",
    ));
    let (out, _) = link_check(&config);
    assert!(!out.status.success(), "link-check must refuse beside a running console");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!(
            "a console (pid {}) is running on this config's data folder",
            console.child.id()
        )),
        "{stderr}"
    );
}

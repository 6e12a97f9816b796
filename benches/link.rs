//! Real-time figures of the robot link and the telemetry fan-out.
//!
//! `cargo bench --bench link` prints:
//! 1. command-period jitter streaming 1200 commands (10 s at 120 Hz) over
//!    loopback UDP to the simulated robot speaking the robot-link protocol;
//! 2. a 120 Hz glass trial on the console while 50 WebSocket viewers watch:
//!    missed command periods, jitter, and messages each viewer received.
//!
//! Timings depend on the machine and its load; they are measured, not asserted.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use futures_util::StreamExt;
use ilc_console::access::{Principal, Role, TokenStore};
use ilc_console::cli::hardware::safety_limits;
use ilc_console::clock::Pacing;
use ilc_console::clock::{Pacer, RealTime};
use ilc_console::config::{load_robot, load_simulation};
use ilc_console::console::{Console, ConsoleOptions};
use ilc_console::control::Hardware;
use ilc_console::http::{AppState, app};
use ilc_console::robot::{RobotLink, SafeLink, UdpLink, UdpLinkOptions};
use ilc_console::sim::remote::serve_robot;
use ilc_console::sim::{Scenario, simulate};

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn udp_jitter(config: &Path) {
    let robot = load_robot(config).unwrap();
    let sim = load_simulation(config).unwrap();
    let (link, mocap) = simulate(&robot.model, &sim, Scenario::Identified, 1, 1.0 / 120.0);
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = stop.clone();
    // The authenticated path, as on a real robot.
    let key = ilc_formats::link::LinkKey::from_hex("00112233445566778899aabbccddeeff");
    let robot_key = key.clone();
    let server = std::thread::spawn(move || {
        serve_robot(link, mocap, &format!("127.0.0.1:{port}"), None, robot_key, &|| {
            s2.load(Ordering::Relaxed)
        })
        .unwrap()
    });
    let options = UdpLinkOptions {
        joints: robot.model.dof(),
        period_s: 1.0 / 120.0,
        silence: Duration::from_millis(50),
        ack_periods: 6,
        key,
    };
    let mut udp = UdpLink::connect(&format!("127.0.0.1:{port}"), "127.0.0.1:0", options).unwrap();
    udp.wait_connected(Duration::from_secs(5)).unwrap();
    let q = robot.model.reference().to_vec();
    let mut pacer = RealTime::new();
    let mut silent = 0;
    for i in 0..1200u64 {
        pacer.wait_period(1.0 / 120.0);
        udp.send(i + 1, &q).unwrap();
        if udp.state().is_err() {
            silent += 1;
        }
    }
    let mut j: Vec<f64> = pacer.jitter_s().iter().map(|x| x.abs() * 1e3).collect();
    let missed = pacer.jitter_s().iter().filter(|&&x| x > 1.0 / 120.0).count();
    let stats = udp.stats();
    stop.store(true, Ordering::Relaxed);
    server.join().unwrap();
    println!(
        "udp link, 1200 commands at 120 Hz on loopback: jitter p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms; missed periods {missed}; states received {}, lost {}, replayed {}, late {}; silent reads {silent}",
        percentile(&mut j.clone(), 0.5),
        percentile(&mut j.clone(), 0.99),
        percentile(&mut j, 1.0),
        stats.states_received,
        stats.lost,
        stats.replayed,
        stats.late
    );
}

fn fan_out(config: &Path) {
    let robot = load_robot(config).unwrap();
    let mut sim = load_simulation(config).unwrap();
    sim.payload_kg = 0.45;
    let (link, mocap) = simulate(&robot.model, &sim, Scenario::Identified, 1, 1.0 / 120.0);
    let hardware = Hardware {
        link: Box::new(SafeLink::new(link, safety_limits(&robot))),
        mocap: Box::new(mocap),
        pacing: Pacing::Realtime,
    };
    let mut tokens = TokenStore::default();
    tokens.add_token(
        "op",
        Principal {
            name: "op".into(),
            role: Role::Operator,
        },
    );
    tokens.add_token(
        "view",
        Principal {
            name: "view".into(),
            role: Role::Viewer,
        },
    );
    let dir = tempfile::tempdir().unwrap();
    let mut options = ConsoleOptions::new(robot, dir.path().into(), tokens);
    options.realtime.lock_memory = false;
    let console = Console::new(options, hardware).unwrap();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let c = console.clone();
        tokio::spawn(async move { axum::serve(listener, app(AppState::new(c))).await.unwrap() });
        let received = Arc::new(AtomicUsize::new(0));
        let mut viewers = Vec::new();
        for _ in 0..50 {
            let (ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/api/ws?token=view")).await.unwrap();
            let r = received.clone();
            viewers.push(tokio::spawn(async move {
                let (_, mut rx) = ws.split();
                while let Some(Ok(m)) = rx.next().await {
                    r.fetch_add(1, Ordering::Relaxed);
                    if m.to_text().map(|t| t.contains("trial_completed")).unwrap_or(false) {
                        return;
                    }
                }
            }));
        }
        let op = Principal { name: "op".into(), role: Role::Operator };
        console.access.take_control(&op, None).unwrap();
        let session = console.create_session(&op, serde_json::from_value(serde_json::json!({"task": "glass"})).unwrap()).unwrap();
        let c = console.clone();
        let op2 = op.clone();
        let preview = tokio::task::spawn_blocking(move || c.plan(&op2, session.id).unwrap()).await.unwrap();
        let started = Instant::now();
        console.approve(&op, session.id, Some(&preview.plan_id), false).unwrap();
        for v in viewers {
            v.await.unwrap();
        }
        let c = console.clone();
        tokio::task::spawn_blocking(move || c.wait_idle()).await.unwrap();
        let status = console.control.status();
        let trial = &console.sessions.trials(session.id).unwrap()[0];
        println!(
            "fan-out: 50 WebSocket viewers during a {:.1} s 120 Hz trial ({} samples): missed command periods {}, jitter p50 {:.3} ms, p99 {:.3} ms; {} messages delivered ({} per viewer); trial {}",
            started.elapsed().as_secs_f64(),
            trial.samples,
            status.missed_periods,
            status.jitter_p50_ms.unwrap_or(f64::NAN),
            status.jitter_p99_ms.unwrap_or(f64::NAN),
            received.load(Ordering::Relaxed),
            received.load(Ordering::Relaxed) / 50,
            trial.outcome.as_str()
        );
    });
}

fn main() {
    // `cargo bench` passes `--bench`; any other filter argument is ignored.
    let config = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/humanoid.toml"));
    udp_jitter(config);
    fan_out(config);
}

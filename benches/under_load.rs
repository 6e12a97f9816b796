//! The console under load, on the default simulated robot in real time:
//!
//! 1. **E-stop under load.** A writing-task trial runs while 50 WebSocket
//!    viewers watch, two other sessions plan long tasks over and over,
//!    4096² plots render and status is polled; `POST /api/estop` is timed
//!    over HTTP (p50, p99, worst) and the control thread's hold is timed
//!    from the request's arrival (`estop_to_hold_ms`).
//! 2. **Jitter under CPU load.** Four CPU-bound processes compete for the
//!    two cores while a 120 Hz glass trial runs, with the control thread on
//!    SCHED_FIFO (as `serve` runs it) and, for comparison, without.
//!
//! 3. **Viewers.** 50 and 300 WebSocket viewers (six viewer tokens, each
//!    within the per-caller socket bound), each reading every message,
//!    during one 120 Hz writing trial, without and with the four CPU hogs:
//!    jitter p99 and missed periods from `/api/status`, messages per viewer.
//!
//! 4. **E-stop under the load mix.** A 600 s trial recorded beforehand (72,001
//!    samples); then, while a writing trial runs: 8 clients downloading its
//!    `data.csv` and its trial JSON back to back, 8 rendering its plots, 16
//!    bundle downloads that never read, 2000 WebSocket connections attempted
//!    from one viewer token, and an audit flood of viewer POSTs. The e-stop
//!    is timed on its own listener and on the main one.
//!
//! 5. **Remote watchers.** 50 Foxglove clients (every channel) and 50
//!    console viewers over TLS, with one Foxglove client that never reads,
//!    during one 120 Hz writing trial: missed periods, each watcher's lag;
//!    then e-stops over fresh TLS connections, against the same with
//!    nobody watching.
//!
//! 6. **E-stop under a connection flood.** `ilc-console serve` as its own
//!    process under an open-file limit of 1,024 (soft and hard), with 2,000
//!    idle and 200 slow-loris connections on each listener, reconnecting
//!    whenever the console closes them: writing trials started and stopped
//!    2.5 s in, the stop timed on both listeners, and the hold.
//!
//! `cargo bench --bench under_load` (`ILC_BENCH=jitter|estop|viewers|mix|remote|flood` runs one part).

use std::path::Path;
use std::process::{Child, Command};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use futures_util::StreamExt;
use ilc_console::access::{Principal, Role, TokenStore};
use ilc_console::cli::hardware::safety_limits;
use ilc_console::clock::Pacing;
use ilc_console::config::{load_robot, load_simulation};
use ilc_console::console::{Console, ConsoleOptions};
use ilc_console::control::Hardware;
use ilc_console::http::{AppState, app};
use ilc_console::robot::SafeLink;
use ilc_console::sim::{Scenario, simulate};
use serde_json::{Value, json};

const OP: &str = "bench-operator";
/// The served console's operator token (environment tokens have 16 characters at least).
const FLOOD_OP: &str = "bench-flood-operator-token";

#[allow(dead_code)]
#[path = "../tests/common/flood.rs"]
mod flood;
#[allow(dead_code)]
#[path = "../tests/common/process.rs"]
mod process;

/// The console's binary, as the tests' kit starts it.
fn console_cli() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ilc-console"));
    c.current_dir(repo());
    c
}

fn repo() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}
const VIEW: &str = "bench-viewer";
/// Viewer tokens for the viewers bench: 300 sockets in 64 per caller.
const VIEWER_TOKENS: usize = 6;

/// [`percentile`] of a copy; NaN for no values.
fn pct(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        percentile(&mut v.to_vec(), q)
    }
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn console(config: &Path, dir: &Path, realtime: bool, task_payload: f64) -> Arc<Console> {
    console_with(config, dir, realtime, true, task_payload)
}

fn console_with(config: &Path, dir: &Path, realtime: bool, lock_memory: bool, task_payload: f64) -> Arc<Console> {
    console_paced(config, dir, realtime, lock_memory, task_payload, Pacing::Realtime)
}

fn console_paced(
    config: &Path,
    dir: &Path,
    realtime: bool,
    lock_memory: bool,
    task_payload: f64,
    pacing: Pacing,
) -> Arc<Console> {
    let robot = load_robot(config).unwrap();
    let mut sim = load_simulation(config).unwrap();
    sim.payload_kg = task_payload;
    let (link, mocap) = simulate(&robot.model, &sim, Scenario::Identified, 1, 1.0 / 120.0);
    let hardware = Hardware {
        link: Box::new(SafeLink::new(link, safety_limits(&robot))),
        mocap: Box::new(mocap),
        pacing,
    };
    let mut tokens = TokenStore::default();
    tokens.add_token(
        OP,
        Principal {
            name: "op".into(),
            role: Role::Operator,
        },
    );
    tokens.add_token(
        VIEW,
        Principal {
            name: "view".into(),
            role: Role::Viewer,
        },
    );
    for k in 0..VIEWER_TOKENS {
        tokens.add_token(
            &format!("{VIEW}-{k}"),
            Principal {
                name: format!("view-{k}"),
                role: Role::Viewer,
            },
        );
    }
    let mut options = ConsoleOptions::new(robot, dir.into(), tokens);
    options.realtime.enabled = realtime;
    options.realtime.lock_memory = lock_memory;
    Console::new(options, hardware).unwrap()
}

async fn call(http: &reqwest::Client, base: &str, method: &str, path: &str, body: Option<Value>) -> (u16, Value) {
    let mut req = http
        .request(method.parse().unwrap(), format!("{base}{path}"))
        .bearer_auth(OP);
    if let Some(b) = body {
        req = req.json(&b);
    }
    let resp = req.send().await.unwrap();
    let s = resp.status().as_u16();
    (s, resp.json().await.unwrap_or(Value::Null))
}

/// `POST /api/estop` over a plain blocking socket on a thread of its own, so
/// that the time measured is the server's and not the load generator's
/// scheduling: connect, send, and read the status line.
fn estop_raw(addr: &str) -> (u16, f64) {
    request_raw(addr, "POST /api/estop")
}

fn request_raw(addr: &str, line: &str) -> (u16, f64) {
    request_raw_as(addr, line, OP)
}

fn request_raw_as(addr: &str, line: &str, token: &str) -> (u16, f64) {
    use std::io::{Read, Write};
    let (addr, line, token) = (addr.to_string(), line.to_string(), token.to_string());
    std::thread::spawn(move || {
        let t = Instant::now();
        let mut s = std::net::TcpStream::connect(&addr).unwrap();
        s.set_nodelay(true).unwrap();
        write!(
            s,
            "{line} HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {token}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
        )
        .unwrap();
        let mut buf = [0u8; 12];
        s.read_exact(&mut buf).unwrap();
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let status = std::str::from_utf8(&buf[9..12]).unwrap().parse().unwrap();
        (status, ms)
    })
    .join()
    .unwrap()
}

async fn wait_state(http: &reqwest::Client, base: &str, id: u64, state: &str) {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let (_, v) = call(http, base, "GET", &format!("/api/sessions/{id}"), None).await;
        if v["state"] == state {
            return;
        }
        assert!(Instant::now() < deadline, "session {id} never reached {state}: {v}");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

fn estop_under_load(config: &Path) {
    let dir = tempfile::tempdir().unwrap();
    let console = console(config, dir.path(), true, 0.0);
    let base = serve(&console);
    let rt = client_runtime();
    rt.block_on(async {
        let http = reqwest::Client::new();
        call(&http, &base, "POST", "/api/control/take", None).await;
        let mut ids = Vec::new();
        for task in ["lemniscate", "lemniscate", "lemniscate"] {
            let (_, s) = call(&http, &base, "POST", "/api/sessions", Some(json!({"task": task}))).await;
            ids.push(s["id"].as_u64().unwrap());
        }
        let stop = Arc::new(AtomicBool::new(false));
        let load_ops = Arc::new(AtomicUsize::new(0));
        // 50 viewers.
        let ws_url = format!("{}/api/ws?token={VIEW}", base.replace("http://", "ws://"));
        let mut load = Vec::new();
        for _ in 0..50 {
            let (mut ws, _) = tokio_tungstenite::connect_async(ws_url.clone()).await.unwrap();
            let stop = stop.clone();
            load.push(tokio::spawn(async move {
                while !stop.load(Ordering::Relaxed) {
                    if tokio::time::timeout(Duration::from_millis(200), ws.next()).await.is_ok_and(|m| m.is_none()) {
                        return;
                    }
                }
            }));
        }
        // Long plans in two other sessions, back to back (plan, reject, plan...).
        for &id in &ids[1..] {
            let (http, base, stop, n) = (http.clone(), base.clone(), stop.clone(), load_ops.clone());
            load.push(tokio::spawn(async move {
                while !stop.load(Ordering::Relaxed) {
                    call(&http, &base, "POST", &format!("/api/sessions/{id}/plan"), None).await;
                    call(&http, &base, "POST", &format!("/api/sessions/{id}/reject"), None).await;
                    n.fetch_add(1, Ordering::Relaxed);
                }
            }));
        }
        // 4096² plots back to back from four clients, and ten status pollers
        // at 10 Hz each (a room of browsers).
        for k in 0..14 {
            let (http, base, stop, n) = (http.clone(), base.clone(), stop.clone(), load_ops.clone());
            load.push(tokio::spawn(async move {
                while !stop.load(Ordering::Relaxed) {
                    let path = if k < 4 {
                        "/api/sessions/1/plots/joints.png?width=4096&height=4096&dpi=600"
                    } else {
                        "/api/status"
                    };
                    let _ = http.get(format!("{base}{path}")).bearer_auth(VIEW).send().await;
                    n.fetch_add(1, Ordering::Relaxed);
                    if k >= 4 {
                        tokio::time::sleep(Duration::from_millis(100)).await;
                    }
                }
            }));
        }
        let id = ids[0];
        let mut http_ms = Vec::new();
        let mut hold_ms = Vec::new();
        let mut latched_ms = Vec::new();
        let mut idle_hold_ms = Vec::new();
        for _round in 0..8 {
            let (s, plan) = call(&http, &base, "POST", &format!("/api/sessions/{id}/plan"), None).await;
            assert_eq!(s, 200, "{plan}");
            let (s, v) = call(
                &http,
                &base,
                "POST",
                &format!("/api/sessions/{id}/approve"),
                Some(json!({"plan_id": plan["plan_id"]})),
            )
            .await;
            assert_eq!(s, 202, "{v}");
            // Past the approach, into the trial itself.
            tokio::time::sleep(Duration::from_millis(2500)).await;
            let addr = base.trim_start_matches("http://").to_string();
            let (s, ms) = tokio::task::spawn_blocking(move || estop_raw(&addr)).await.unwrap();
            http_ms.push(ms);
            assert_eq!(s, 200);
            wait_state(&http, &base, id, "ready").await;
            // From the request's arrival to the hold the trial loop sent.
            let (_, st) = call(&http, &base, "GET", "/api/status", None).await;
            if let Some(h) = st["estop_to_hold_ms"].as_f64() {
                hold_ms.push(h);
            }
            // More e-stops while latched: the same path, under the same load,
            // and the idle control thread holds at each.
            for _ in 0..20 {
                let addr = base.trim_start_matches("http://").to_string();
                let (_, ms) = tokio::task::spawn_blocking(move || estop_raw(&addr)).await.unwrap();
                latched_ms.push(ms);
            }
            let (_, st) = call(&http, &base, "GET", "/api/status", None).await;
            if let Some(h) = st["estop_to_hold_ms"].as_f64() {
                idle_hold_ms.push(h);
            }
            let (_, trials) = call(&http, &base, "GET", &format!("/api/sessions/{id}/trials"), None).await;
            let last = trials.as_array().unwrap().last().unwrap().clone();
            assert_eq!(last["abort_reason"], "emergency stop", "{last}");
            assert_eq!(call(&http, &base, "POST", "/api/estop/reset", None).await.0, 200);
        }
        stop.store(true, Ordering::Relaxed);
        for l in load {
            let _ = l.await;
        }
        let mut all: Vec<f64> = http_ms.iter().chain(&latched_ms).copied().collect();
        println!(
            "e-stop under load (trial running, 50 viewers, 2 sessions planning the writing task back to back, 4 clients rendering 4096² plots back to back, 10 status pollers at 10 Hz; {} load requests): HTTP answer p50 {:.2} ms, p99 {:.2} ms, worst {:.2} ms over {} requests; during a trial: worst {:.2} ms; request to hold sent, during a trial: mean {:.2} ms, worst {:.2} ms over {} trials; idle: worst {:.3} ms (period 8.33 ms)",
            load_ops.load(Ordering::Relaxed),
            percentile(&mut all.clone(), 0.5),
            percentile(&mut all.clone(), 0.99),
            percentile(&mut all, 1.0),
            http_ms.len() + latched_ms.len(),
            percentile(&mut http_ms.clone(), 1.0),
            hold_ms.iter().sum::<f64>() / hold_ms.len().max(1) as f64,
            hold_ms.iter().cloned().fold(0.0, f64::max),
            hold_ms.len(),
            idle_hold_ms.iter().cloned().fold(0.0, f64::max),
        );
    });
}

/// Serves `console` as `serve` does (see [`serve_with_estop`]); its base URL.
fn serve(console: &Arc<Console>) -> String {
    serve_with_estop(console).0
}

/// The clients' runtime: two workers, beside the server's.
fn client_runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}

/// `n` CPU-bound processes, killed on drop.
struct Hogs(Vec<Child>);

impl Hogs {
    fn start(n: usize) -> Hogs {
        Hogs(
            (0..n)
                .map(|_| Command::new("sh").args(["-c", "while :; do :; done"]).spawn().unwrap())
                .collect(),
        )
    }
}

impl Drop for Hogs {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn jitter_under_cpu_load(config: &Path, realtime: bool, lock_memory: bool) {
    let dir = tempfile::tempdir().unwrap();
    let console = console_with(config, dir.path(), realtime, lock_memory, 0.45);
    let mut worst = 0.0f64;
    let _hogs = Hogs::start(4);
    let op = Principal {
        name: "op".into(),
        role: Role::Operator,
    };
    console.access.take_control(&op, None).unwrap();
    let session = console
        .create_session(&op, serde_json::from_value(json!({"task": "glass"})).unwrap())
        .unwrap();
    let mut p99 = Vec::new();
    let mut missed = 0;
    for _ in 0..3 {
        let preview = console.plan(&op, session.id).unwrap();
        console.approve(&op, session.id, Some(&preview.plan_id), false).unwrap();
        assert!(console.wait_idle());
        let st = console.control.status();
        p99.push(st.jitter_p99_ms.unwrap());
        worst = worst.max(st.jitter_max_ms.unwrap_or(0.0));
        missed += st.trial_missed_periods.unwrap_or(0);
    }
    let st = console.control.status();
    println!(
        "jitter with 4 CPU-bound processes, 3 glass trials at 120 Hz, control thread {} ({}): period jitter p99 per trial {:?} ms, worst {worst:.3} ms; missed periods {missed}",
        if realtime {
            "on SCHED_FIFO"
        } else {
            "on the normal scheduler"
        },
        st.realtime
            .fallback_reason
            .as_deref()
            .unwrap_or(&st.realtime.scheduling),
        p99.iter().map(|v| (v * 1000.0).round() / 1000.0).collect::<Vec<_>>()
    );
}

fn main() {
    let config = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/humanoid.toml"));
    // `ILC_BENCH=jitter` or `estop` runs one part.
    let part = std::env::var("ILC_BENCH").unwrap_or_default();
    if part.is_empty() || part == "jitter" {
        // mlockall is for the whole process and stays: the unlocked runs go first.
        jitter_under_cpu_load(config, true, false);
        jitter_under_cpu_load(config, false, false);
        jitter_under_cpu_load(config, true, true);
    }
    if part.is_empty() || part == "estop" {
        estop_under_load(config);
    }
    if part.is_empty() || part == "mix" {
        estop_under_the_load_mix(config);
    }
    if part.is_empty() || part == "remote" {
        // The same e-stop with nobody watching, then with 50 + 50 watchers.
        remote_watchers(config, 0, 0);
        remote_watchers(config, 50, 50);
    }
    if part.is_empty() || part == "flood" {
        estop_under_a_flood();
    }
    if part.is_empty() || part == "viewers" {
        for hogs in [false, true] {
            for n in [50, 300] {
                viewers(config, n, hogs);
            }
        }
    }
}

/// One writing trial at 120 Hz with `n` WebSocket viewers reading every
/// message (and with four CPU hogs if `hogs`), the control thread on
/// SCHED_FIFO where permitted.
fn viewers(config: &Path, n: usize, hogs: bool) {
    let dir = tempfile::tempdir().unwrap();
    let console = console(config, dir.path(), true, 0.05);
    let _hogs = Hogs::start(if hogs { 4 } else { 0 });
    let base = serve(&console);
    let rt = client_runtime();
    rt.block_on(async {
        let http = reqwest::Client::new();
        call(&http, &base, "POST", "/api/control/take", None).await;
        let (_, s) = call(&http, &base, "POST", "/api/sessions", Some(json!({"task": "lemniscate"}))).await;
        let id = s["id"].as_u64().unwrap();
        let ws = base.replace("http://", "ws://");
        let done = Arc::new(AtomicBool::new(false));
        let mut clients = Vec::new();
        for k in 0..n {
            let url = format!("{ws}/api/ws?token={VIEW}-{}", k % VIEWER_TOKENS);
            let (mut socket, _) = tokio_tungstenite::connect_async(url).await.unwrap();
            let done = done.clone();
            clients.push(tokio::spawn(async move {
                let mut messages = 0usize;
                while !done.load(Ordering::Relaxed) {
                    match tokio::time::timeout(Duration::from_millis(200), socket.next()).await {
                        Ok(Some(Ok(_))) => messages += 1,
                        Ok(_) => break,
                        Err(_) => {}
                    }
                }
                messages
            }));
        }
        let (_, preview) = call(&http, &base, "POST", &format!("/api/sessions/{id}/plan"), None).await;
        let plan = preview["plan_id"].clone();
        let steal_before = steal_ms();
        call(&http, &base, "POST", &format!("/api/sessions/{id}/approve"), Some(json!({"plan_id": plan}))).await;
        wait_state(&http, &base, id, "executing").await;
        wait_state(&http, &base, id, "ready").await;
        let steal = steal_ms() - steal_before;
        tokio::time::sleep(Duration::from_millis(500)).await;
        done.store(true, Ordering::Relaxed);
        let mut counts = Vec::new();
        for c in clients {
            counts.push(c.await.unwrap());
        }
        let (_, st) = call(&http, &base, "GET", "/api/status", None).await;
        let h = &st["hardware"];
        println!(
            "{n} viewers{}, one writing trial at 120 Hz, control thread {}: jitter p99 {:.3} ms, worst {:.3} ms, missed periods {}; messages per viewer {}–{}; the host took {steal:.0} ms of CPU (steal) during the trial",
            if hogs { " and 4 CPU-bound processes" } else { "" },
            h["realtime"]["scheduling"].as_str().unwrap_or("?"),
            h["jitter_p99_ms"].as_f64().unwrap_or(f64::NAN),
            h["jitter_max_ms"].as_f64().unwrap_or(f64::NAN),
            h["trial_missed_periods"],
            counts.iter().min().unwrap(),
            counts.iter().max().unwrap(),
        );
    });
}

/// CPU time the hypervisor took from this VM so far (`steal` in
/// `/proc/stat`, all CPUs), in ms; 0 where there is none to read.
fn steal_ms() -> f64 {
    let stat = std::fs::read_to_string("/proc/stat").unwrap_or_default();
    let ticks: f64 = stat
        .lines()
        .next()
        .and_then(|l| l.split_whitespace().nth(8))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.0);
    // USER_HZ is 100 on Linux.
    ticks * 10.0
}

/// Serves `console` as `serve` does: the main listener on a multi-thread
/// runtime of its own (one worker per core), so the load and the timing
/// clients run on another, and the e-stop's own listener on its thread;
/// both addresses.
fn serve_with_estop(console: &Arc<Console>) -> (String, String) {
    let estop = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let estop_addr = estop.local_addr().unwrap();
    let state = AppState {
        estop_port: Some(estop_addr.port()),
        ..AppState::new(console.clone())
    };
    ilc_console::http::estop::spawn(
        estop,
        state.clone(),
        None,
        ilc_console::listeners::Connections::new("estop", 128),
        ilc_console::listeners::ConnectionLimits::default(),
    )
    .unwrap();
    let (addr_tx, addr_rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let server_rt = tokio::runtime::Builder::new_multi_thread()
            .enable_all()
            .build()
            .unwrap();
        server_rt.block_on(async move {
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
            addr_tx.send(listener.local_addr().unwrap()).unwrap();
            axum::serve(listener, app(state)).await.unwrap()
        })
    });
    (format!("http://{}", addr_rx.recv().unwrap()), estop_addr.to_string())
}

/// A 600 s custom task near the glass task's start: 61 poses 10 s apart.
fn long_task(config: &Path) -> Value {
    let robot = load_robot(config).unwrap();
    let glass = robot.glass.as_ref().unwrap();
    let q = glass.orientation.coords;
    let points: Vec<[f64; 8]> = (0..=60)
        .map(|i| {
            let phase = i as f64 / 60.0 * std::f64::consts::TAU;
            let p = glass.start_m + (glass.end_m - glass.start_m) * 0.2 * (0.5 - 0.5 * phase.cos());
            [i as f64 * 10.0, p.x, p.y, p.z, q.x, q.y, q.z, q.w]
        })
        .collect();
    json!({"task": "custom", "points": points, "law": "secant"})
}

fn estop_under_the_load_mix(config: &Path) {
    let dir = tempfile::tempdir().unwrap();
    // The 600 s trial, recorded at full speed by a console without pacing.
    {
        let fast = console_paced(config, dir.path(), false, false, 0.0, Pacing::Fast);
        let op = Principal {
            name: "op".into(),
            role: Role::Operator,
        };
        fast.access.take_control(&op, None).unwrap();
        let session = fast
            .create_session(&op, serde_json::from_value(long_task(config)).unwrap())
            .unwrap();
        let preview = fast.plan(&op, session.id).unwrap();
        fast.approve(&op, session.id, Some(&preview.plan_id), false).unwrap();
        assert!(fast.wait_idle());
        let t = fast.sessions.trials(session.id).unwrap()[0].clone();
        assert_eq!(t.samples, 72_001, "{t:?}");
        fast.shutdown(Duration::from_secs(30));
    }
    let console = console(config, dir.path(), true, 0.0);
    let (base, estop_addr) = serve_with_estop(&console);
    let rt = client_runtime();
    rt.block_on(async {
        let http = reqwest::Client::new();
        call(&http, &base, "POST", "/api/control/take", None).await;
        let (_, s) = call(&http, &base, "POST", "/api/sessions", Some(json!({"task": "lemniscate"}))).await;
        let id = s["id"].as_u64().unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let (bytes, refused) = (Arc::new(AtomicUsize::new(0)), Arc::new(AtomicUsize::new(0)));
        let mut load = Vec::new();
        // 2000 WebSocket connections from one viewer token: what is accepted stays open.
        let ws_url = format!("{}/api/ws?token={VIEW}", base.replace("http://", "ws://"));
        let mut sockets = Vec::new();
        for _ in 0..2000 {
            match tokio_tungstenite::connect_async(ws_url.clone()).await {
                Ok((ws, _)) => sockets.push(ws),
                Err(_) => {
                    refused.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
        let ws_accepted = sockets.len();
        for mut ws in sockets {
            let stop = stop.clone();
            load.push(tokio::spawn(async move {
                while !stop.load(Ordering::Relaxed) {
                    if tokio::time::timeout(Duration::from_millis(200), ws.next()).await.is_ok_and(|m| m.is_none()) {
                        return;
                    }
                }
            }));
        }
        // 16 bundle downloads that never read their body.
        let addr = base.trim_start_matches("http://").to_string();
        let mut stalled = Vec::new();
        for _ in 0..16 {
            use std::io::Write;
            let mut s = std::net::TcpStream::connect(&addr).unwrap();
            write!(
                s,
                "GET /api/sessions/1/bundle.zip HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {VIEW}\r\n\r\n"
            )
            .unwrap();
            stalled.push(s);
        }
        // 8 clients downloading the long trial's CSV and JSON back to back;
        // 8 rendering its plots; 4 flooding the audit log with viewer POSTs.
        // Six viewer tokens: the per-caller bounds admit more than one's share.
        for k in 0..20 {
            let (http, base, stop, bytes) = (http.clone(), base.clone(), stop.clone(), bytes.clone());
            let token = format!("{VIEW}-{}", k % VIEWER_TOKENS);
            load.push(tokio::spawn(async move {
                let mut i = 0usize;
                while !stop.load(Ordering::Relaxed) {
                    i += 1;
                    let r = if k < 8 {
                        let path = if i.is_multiple_of(2) { "trials/1/data.csv" } else { "trials/1" };
                        http.get(format!("{base}/api/sessions/1/{path}")).bearer_auth(&token).send().await
                    } else if k < 16 {
                        let kind = ["joints", "errors", "path", "convergence"][k % 4];
                        http.get(format!("{base}/api/sessions/1/plots/{kind}.png?width=2048&height=1536"))
                            .bearer_auth(&token)
                            .send()
                            .await
                    } else {
                        http.post(format!("{base}/api/sessions/1/approve")).bearer_auth(&token).send().await
                    };
                    if let Ok(mut r) = r {
                        while let Ok(Some(chunk)) = r.chunk().await {
                            bytes.fetch_add(chunk.len(), Ordering::Relaxed);
                        }
                    }
                }
            }));
        }
        tokio::time::sleep(Duration::from_secs(2)).await;
        let (mut own, mut main, mut hold_ms) = (Vec::new(), Vec::new(), Vec::new());
        for _round in 0..6 {
            let (s, plan) = call(&http, &base, "POST", &format!("/api/sessions/{id}/plan"), None).await;
            assert_eq!(s, 200, "{plan}");
            let approval = Some(json!({"plan_id": plan["plan_id"]}));
            let (s, v) = call(&http, &base, "POST", &format!("/api/sessions/{id}/approve"), approval).await;
            assert_eq!(s, 202, "{v}");
            tokio::time::sleep(Duration::from_millis(2500)).await;
            let a = estop_addr.clone();
            let (s, ms) = tokio::task::spawn_blocking(move || estop_raw(&a)).await.unwrap();
            assert_eq!(s, 200);
            own.push(ms);
            wait_state(&http, &base, id, "ready").await;
            let (_, st) = call(&http, &base, "GET", "/api/status", None).await;
            if let Some(h) = st["estop_to_hold_ms"].as_f64() {
                hold_ms.push(h);
            }
            for k in 0..40u32 {
                let a = if k.is_multiple_of(2) { estop_addr.clone() } else { addr.clone() };
                let (_, ms) = tokio::task::spawn_blocking(move || estop_raw(&a)).await.unwrap();
                if k.is_multiple_of(2) { own.push(ms) } else { main.push(ms) }
            }
            let a = estop_addr.clone();
            let (s, _) = tokio::task::spawn_blocking(move || request_raw(&a, "POST /api/estop/reset")).await.unwrap();
            assert_eq!(s, 200);
        }
        stop.store(true, Ordering::Relaxed);
        drop(stalled);
        for l in load {
            let _ = l.await;
        }
        let (_, st) = call(&http, &base, "GET", "/api/status", None).await;
        println!(
            "e-stop under the load mix (a writing trial running; 8 clients downloading a 600 s trial's data.csv and JSON back to back, 8 rendering its plots, 16 bundle downloads never read, 2000 WebSocket connections attempted ({ws_accepted} accepted, {} refused), 4 clients flooding the audit log; {:.0} MB served, {} audit rows dropped): own listener p50 {:.2} ms, p99 {:.2} ms, worst {:.2} ms over {}; main listener p50 {:.2} ms, p99 {:.2} ms, worst {:.2} ms over {}; request to hold during a trial: mean {:.2} ms, worst {:.2} ms over {} trials (period 8.33 ms)",
            refused.load(Ordering::Relaxed),
            bytes.load(Ordering::Relaxed) as f64 / 1e6,
            st["audit_dropped"],
            percentile(&mut own.clone(), 0.5),
            percentile(&mut own.clone(), 0.99),
            percentile(&mut own.clone(), 1.0),
            own.len(),
            percentile(&mut main.clone(), 0.5),
            percentile(&mut main.clone(), 0.99),
            percentile(&mut main.clone(), 1.0),
            main.len(),
            hold_ms.iter().sum::<f64>() / hold_ms.len().max(1) as f64,
            hold_ms.iter().cloned().fold(0.0, f64::max),
            hold_ms.len(),
        );
    });
}

/// A client TLS config trusting `cert_pem` only.
#[allow(deprecated)] // ring's provider, the console's own
fn trusting(cert_pem: &str) -> Arc<rustls::ClientConfig> {
    use rustls::pki_types::{CertificateDer, pem::PemObject};
    let mut roots = rustls::RootCertStore::empty();
    for c in CertificateDer::pem_slice_iter(cert_pem.as_bytes()) {
        roots.add(c.unwrap()).unwrap();
    }
    Arc::new(
        rustls::ClientConfig::builder_with_provider(Arc::new(rustls::crypto::ring::default_provider()))
            .with_safe_default_protocol_versions()
            .unwrap()
            .with_root_certificates(roots)
            .with_no_client_auth(),
    )
}

/// `POST /api/estop` over a fresh TLS connection on a thread of its own:
/// connect, handshake, send, read the status line (what a browser that
/// lost its connection pays).
fn estop_tls(addr: &str, tls: Arc<rustls::ClientConfig>) -> (u16, f64) {
    use std::io::{Read, Write};
    let addr = addr.to_string();
    std::thread::spawn(move || {
        let t = Instant::now();
        let tcp = std::net::TcpStream::connect(&addr).unwrap();
        tcp.set_nodelay(true).unwrap();
        let conn = rustls::ClientConnection::new(tls, "localhost".try_into().unwrap()).unwrap();
        let mut s = rustls::StreamOwned::new(conn, tcp);
        write!(
            s,
            "POST /api/estop HTTP/1.1\r\nHost: localhost\r\nAuthorization: Bearer {OP}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
        )
        .unwrap();
        let mut buf = [0u8; 12];
        s.read_exact(&mut buf).unwrap();
        let ms = t.elapsed().as_secs_f64() * 1e3;
        (std::str::from_utf8(&buf[9..12]).unwrap().parse().unwrap(), ms)
    })
    .join()
    .unwrap()
}

/// Serves `console` over TLS as `serve` does (main listener on its own
/// runtime, the e-stop's on its thread); both `host:port`s.
fn serve_tls(console: &Arc<Console>, cert_pem: &str, key_pem: &str) -> (String, String) {
    let (cert, key) = (cert_pem.as_bytes().to_vec(), key_pem.as_bytes().to_vec());
    let tls = std::thread::spawn(move || {
        tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap()
            .block_on(axum_server::tls_rustls::RustlsConfig::from_pem(cert, key))
            .unwrap()
    })
    .join()
    .unwrap();
    let estop = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let estop_addr = estop.local_addr().unwrap();
    let state = AppState {
        estop_port: Some(estop_addr.port()),
        tls: true,
        ..AppState::new(console.clone())
    };
    ilc_console::http::estop::spawn(
        estop,
        state.clone(),
        Some(tls.clone()),
        ilc_console::listeners::Connections::new("estop", 128),
        ilc_console::listeners::ConnectionLimits::default(),
    )
    .unwrap();
    let main = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = main.local_addr().unwrap();
    std::thread::spawn(move || {
        tokio::runtime::Builder::new_multi_thread()
            .enable_all()
            .build()
            .unwrap()
            .block_on(async move {
                axum_server::from_tcp_rustls(main, tls)
                    .unwrap()
                    .serve(app(state).into_make_service_with_connect_info::<std::net::SocketAddr>())
                    .await
                    .unwrap()
            })
    });
    (addr.to_string(), estop_addr.to_string())
}

type Wss = tokio_tungstenite::WebSocketStream<tokio_rustls::client::TlsStream<tokio::net::TcpStream>>;

async fn wss(addr: &str, path: &str, tls: &Arc<rustls::ClientConfig>, protocol: Option<&str>) -> Wss {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    let tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
    let stream = tokio_rustls::TlsConnector::from(tls.clone())
        .connect("localhost".try_into().unwrap(), tcp)
        .await
        .unwrap();
    let mut req = format!("wss://localhost{path}").into_client_request().unwrap();
    if let Some(p) = protocol {
        req.headers_mut().insert("sec-websocket-protocol", p.parse().unwrap());
    }
    tokio_tungstenite::client_async(req, stream).await.unwrap().0
}

/// One watcher's tally: messages, and its lag behind the trial (ms).
#[derive(Default)]
struct Watched {
    messages: usize,
    lag_ms: Vec<f64>,
    skipped_notes: usize,
}

/// 50 Foxglove clients (every channel) and 50 console viewers over TLS
/// during one 120 Hz writing trial, plus one Foxglove client that never
/// reads; then e-stops over TLS with them all still connected, against the
/// same console with nobody watching.
fn remote_watchers(config: &Path, foxglove_clients: usize, viewers: usize) {
    use futures_util::SinkExt;
    use tokio_tungstenite::tungstenite::Message;
    let dir = tempfile::tempdir().unwrap();
    let console = console(config, dir.path(), true, 0.05);
    let cert = ilc_console::tls::self_signed(&["localhost".into(), "127.0.0.1".into()]).unwrap();
    let tls = trusting(&cert.cert_pem);
    let (addr, estop_addr) = serve_tls(&console, &cert.cert_pem, &cert.key_pem);
    let rt = client_runtime();
    rt.block_on(async {
        let http = reqwest::Client::builder()
            .use_preconfigured_tls((*tls).clone())
            .build()
            .unwrap();
        let base = format!("https://localhost:{}", addr.rsplit(':').next().unwrap());
        call(&http, &base, "POST", "/api/control/take", None).await;
        let (_, s) = call(&http, &base, "POST", "/api/sessions", Some(json!({"task": "lemniscate"}))).await;
        let id = s["id"].as_u64().unwrap();
        let done = Arc::new(AtomicBool::new(false));
        let mut fox = Vec::new();
        for _ in 0..foxglove_clients {
            let (_, t) = call(&http, &base, "POST", "/api/ws-ticket", None).await;
            let path = format!("/foxglove?ticket={}", t["ticket"].as_str().unwrap());
            let mut ws = wss(&addr, &path, &tls, Some("foxglove.websocket.v1")).await;
            let subs: Vec<Value> = (1..=10).map(|c| json!({"id": c, "channelId": c})).collect();
            ws.send(Message::Text(json!({"op": "subscribe", "subscriptions": subs}).to_string().into()))
                .await
                .unwrap();
            let done = done.clone();
            fox.push(tokio::spawn(async move {
                let mut w = Watched::default();
                while !done.load(Ordering::Relaxed) {
                    match tokio::time::timeout(Duration::from_millis(200), ws.next()).await {
                        Ok(Some(Ok(Message::Binary(b)))) => {
                            w.messages += 1;
                            let log_ns = u64::from_le_bytes(b[5..13].try_into().unwrap());
                            let now = std::time::SystemTime::now()
                                .duration_since(std::time::UNIX_EPOCH)
                                .unwrap()
                                .as_nanos() as u64;
                            w.lag_ms.push(now.saturating_sub(log_ns) as f64 / 1e6);
                        }
                        Ok(Some(Ok(Message::Text(t)))) if t.contains("skipped") => w.skipped_notes += 1,
                        Ok(Some(Ok(_))) => {}
                        Ok(_) => break,
                        Err(_) => {}
                    }
                }
                w
            }));
        }
        // One that subscribes to everything and never reads.
        let (_, t) = call(&http, &base, "POST", "/api/ws-ticket", None).await;
        let mut stalled = wss(
            &addr,
            &format!("/foxglove?ticket={}", t["ticket"].as_str().unwrap()),
            &tls,
            Some("foxglove.websocket.v1"),
        )
        .await;
        let subs: Vec<Value> = (1..=10).map(|c| json!({"id": c, "channelId": c})).collect();
        stalled
            .send(Message::Text(json!({"op": "subscribe", "subscriptions": subs}).to_string().into()))
            .await
            .unwrap();
        let mut views = Vec::new();
        for k in 0..viewers {
            let mut ws = wss(&addr, &format!("/api/ws?token={VIEW}-{}", k % VIEWER_TOKENS), &tls, None).await;
            let done = done.clone();
            views.push(tokio::spawn(async move {
                let mut w = Watched::default();
                // Lag: how far each live sample of the writing trial (the
                // first trial seen) arrives behind its first sample's pace.
                let mut first: Option<(Instant, f64, u64)> = None;
                while !done.load(Ordering::Relaxed) {
                    match tokio::time::timeout(Duration::from_millis(200), ws.next()).await {
                        Ok(Some(Ok(Message::Text(t)))) => {
                            w.messages += 1;
                            let Ok(e) = serde_json::from_str::<Value>(&t) else { continue };
                            if e["type"] == "lagged" {
                                w.skipped_notes += 1;
                            }
                            if e["type"] != "sample" {
                                continue;
                            }
                            // The sample's place in the trial at 120 Hz (no period was missed).
                            let (ts, trial) = (e["index"].as_f64().unwrap() / 120.0, e["trial"].as_u64().unwrap_or(0));
                            let (t0, ts0, first_trial) = *first.get_or_insert((Instant::now(), ts, trial));
                            if trial == first_trial {
                                w.lag_ms.push((t0.elapsed().as_secs_f64() - (ts - ts0)) * 1e3);
                            }
                        }
                        Ok(Some(Ok(_))) => {}
                        Ok(_) => break,
                        Err(_) => {}
                    }
                }
                // Relative to the least delayed sample: the delay each adds.
                let least = w.lag_ms.iter().copied().fold(f64::INFINITY, f64::min);
                for l in &mut w.lag_ms {
                    *l -= least;
                }
                w
            }));
        }
        let (_, preview) = call(&http, &base, "POST", &format!("/api/sessions/{id}/plan"), None).await;
        call(&http, &base, "POST", &format!("/api/sessions/{id}/approve"), Some(json!({"plan_id": preview["plan_id"]}))).await;
        wait_state(&http, &base, id, "executing").await;
        wait_state(&http, &base, id, "ready").await;
        let (_, st) = call(&http, &base, "GET", "/api/status", None).await;
        let h = st["hardware"].clone();
        // E-stops over TLS with everyone still connected: a trial, 2.5 s in.
        let mut estop_ms = Vec::new();
        for _ in 0..6 {
            let (_, preview) = call(&http, &base, "POST", &format!("/api/sessions/{id}/plan"), None).await;
            call(&http, &base, "POST", &format!("/api/sessions/{id}/approve"), Some(json!({"plan_id": preview["plan_id"]}))).await;
            tokio::time::sleep(Duration::from_millis(2500)).await;
            for _ in 0..10 {
                let (a, t) = (estop_addr.clone(), tls.clone());
                let (s, ms) = tokio::task::spawn_blocking(move || estop_tls(&a, t)).await.unwrap();
                assert_eq!(s, 200);
                estop_ms.push(ms);
            }
            wait_state(&http, &base, id, "ready").await;
            assert_eq!(call(&http, &base, "POST", "/api/estop/reset", None).await.0, 200);
        }
        done.store(true, Ordering::Relaxed);
        let summary = |ws: Vec<Watched>| {
            let per_p99: Vec<f64> = ws.iter().map(|w| pct(&w.lag_ms, 0.99)).collect();
            let counts: Vec<usize> = ws.iter().map(|w| w.messages).collect();
            let skipped = ws.iter().filter(|w| w.skipped_notes > 0).count();
            (per_p99, counts, skipped)
        };
        let mut f = Vec::new();
        for c in fox {
            f.push(c.await.unwrap());
        }
        let mut v = Vec::new();
        for c in views {
            v.push(c.await.unwrap());
        }
        let (fp99, fcounts, fskipped) = summary(f);
        let (vp99, vcounts, vskipped) = summary(v);
        println!(
            "{foxglove_clients} Foxglove clients (every channel) + {viewers} console viewers over TLS + 1 Foxglove client that never reads, one writing trial at 120 Hz, control thread {}: jitter p99 {:.3} ms, worst {:.3} ms, missed periods {}; Foxglove lag behind the sample (p99 per client) median {:.1} ms, worst {:.1} ms, {}–{} messages each, {fskipped} told they skipped; viewer lag behind the trial's 120 Hz pace, beyond its least delayed sample (p99 per viewer) median {:.1} ms, worst {:.1} ms, {}–{} messages each, {vskipped} told they lagged; e-stop over a fresh TLS connection to its listener during a trial: p50 {:.2} ms, p99 {:.2} ms, worst {:.2} ms over {}",
            h["realtime"]["scheduling"].as_str().unwrap_or("?"),
            h["jitter_p99_ms"].as_f64().unwrap_or(f64::NAN),
            h["jitter_max_ms"].as_f64().unwrap_or(f64::NAN),
            h["trial_missed_periods"],
            pct(&fp99, 0.5),
            pct(&fp99, 1.0),
            fcounts.iter().min().copied().unwrap_or(0),
            fcounts.iter().max().copied().unwrap_or(0),
            pct(&vp99, 0.5),
            pct(&vp99, 1.0),
            vcounts.iter().min().copied().unwrap_or(0),
            vcounts.iter().max().copied().unwrap_or(0),
            percentile(&mut estop_ms.clone(), 0.5),
            percentile(&mut estop_ms.clone(), 0.99),
            percentile(&mut estop_ms.clone(), 1.0),
            estop_ms.len(),
        );
        drop(stalled);
    });
}

/// Part 6: the e-stop with both listeners flooded (see the file's head).
fn estop_under_a_flood() {
    const IDLE: usize = 2000;
    const SLOW: usize = 200;
    const ROUNDS: usize = 6;
    let own = process::raise_own_open_files();
    assert!(
        own as usize > 2 * (IDLE + SLOW) + 512,
        "the bench needs more descriptors: {own}"
    );
    let dir = tempfile::tempdir().unwrap();
    let mut command = process::serve_command(dir.path(), FLOOD_OP);
    process::limit_open_files(&mut command, 1024);
    let served = process::serve(command);
    let (base, estop_url) = (served.base.clone(), served.estop.clone());
    let (main_addr, estop_addr) = (flood::host_port(&base), flood::host_port(&estop_url));
    let rt = client_runtime();
    rt.block_on(async {
        let http = reqwest::Client::new();
        let call = |method: &'static str, path: String, body: Option<Value>| {
            let (http, base) = (http.clone(), base.clone());
            async move {
                let mut req = http.request(method.parse().unwrap(), format!("{base}{path}")).bearer_auth(FLOOD_OP);
                if let Some(b) = body {
                    req = req.json(&b);
                }
                let resp = req.send().await.unwrap();
                let s = resp.status().as_u16();
                (s, resp.json::<Value>().await.unwrap_or(Value::Null))
            }
        };
        assert_eq!(call("POST", "/api/control/take".into(), None).await.0, 200);
        let (s, session) = call("POST", "/api/sessions".into(), Some(json!({"task": "lemniscate"}))).await;
        assert_eq!(s, 201, "{session}");
        let id = session["id"].as_u64().unwrap();
        // The flood, from a runtime of its own.
        let flood_rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .unwrap();
        let stop_flood = Arc::new(AtomicBool::new(false));
        for addr in [main_addr.clone(), estop_addr.clone()] {
            for _ in 0..IDLE {
                flood_rt.spawn(flood::idle(addr.clone(), stop_flood.clone()));
            }
            for _ in 0..SLOW {
                flood_rt.spawn(flood::slow_loris(addr.clone(), stop_flood.clone()));
            }
        }
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let (_, st) = call("GET", "/api/status".into(), None).await;
            let full = st["connections"]["listeners"].as_array().is_some_and(|ls| {
                ls.iter().all(|l| {
                    l["open"].as_u64() >= Some(l["cap"].as_u64().unwrap_or(0) * 9 / 10)
                        && l["accepted"].as_u64() >= Some((IDLE + SLOW) as u64)
                })
            });
            if full {
                break;
            }
            assert!(Instant::now() < deadline, "the flood did not fill the listeners: {st}");
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
        let (mut own, mut main, mut hold_ms) = (Vec::new(), Vec::new(), Vec::new());
        for round in 0..ROUNDS {
            let (s, plan) = call("POST", format!("/api/sessions/{id}/plan"), None).await;
            assert_eq!(s, 200, "{plan}");
            let (s, v) = call(
                "POST",
                format!("/api/sessions/{id}/approve"),
                Some(json!({"plan_id": plan["plan_id"]})),
            )
            .await;
            assert_eq!(s, 202, "{v}");
            tokio::time::sleep(Duration::from_millis(2500)).await;
            // The trial's stop alternates between the listeners.
            let a = if round % 2 == 0 { estop_addr.clone() } else { main_addr.clone() };
            let (s, ms) = tokio::task::spawn_blocking(move || request_raw_as(&a, "POST /api/estop", FLOOD_OP))
                .await
                .unwrap();
            assert_eq!(s, 200);
            if round % 2 == 0 { own.push(ms) } else { main.push(ms) }
            let deadline = Instant::now() + Duration::from_secs(60);
            loop {
                let (_, v) = call("GET", format!("/api/sessions/{id}"), None).await;
                if v["state"] == "ready" {
                    break;
                }
                assert!(Instant::now() < deadline, "the stopped trial did not end: {v}");
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            let (_, st) = call("GET", "/api/status".into(), None).await;
            if let Some(h) = st["estop_to_hold_ms"].as_f64() {
                hold_ms.push(h);
            }
            for k in 0..20u32 {
                let a = if k.is_multiple_of(2) { estop_addr.clone() } else { main_addr.clone() };
                let (_, ms) = tokio::task::spawn_blocking(move || request_raw_as(&a, "POST /api/estop", FLOOD_OP))
                    .await
                    .unwrap();
                if k.is_multiple_of(2) { own.push(ms) } else { main.push(ms) }
            }
            let a = estop_addr.clone();
            let (s, _) = tokio::task::spawn_blocking(move || request_raw_as(&a, "POST /api/estop/reset", FLOOD_OP))
                .await
                .unwrap();
            assert_eq!(s, 200);
        }
        let (_, st) = call("GET", "/api/status".into(), None).await;
        let counts: Vec<String> = st["connections"]["listeners"]
            .as_array()
            .unwrap()
            .iter()
            .map(|l| format!("{}: shed {}, head timeouts {}", l["listener"], l["shed"], l["head_timeouts"]))
            .collect();
        stop_flood.store(true, Ordering::Relaxed);
        flood_rt.shutdown_background();
        println!(
            "e-stop under a connection flood ({IDLE} idle + {SLOW} slow-loris per listener, open-file limit 1024; {}): own listener p50 {:.2} ms, p99 {:.2} ms, worst {:.2} ms over {}; main listener p50 {:.2} ms, p99 {:.2} ms, worst {:.2} ms over {}; request to hold during a trial: mean {:.2} ms, worst {:.2} ms over {} trials (period 8.33 ms)",
            counts.join("; "),
            percentile(&mut own.clone(), 0.5),
            percentile(&mut own.clone(), 0.99),
            percentile(&mut own.clone(), 1.0),
            own.len(),
            percentile(&mut main.clone(), 0.5),
            percentile(&mut main.clone(), 0.99),
            percentile(&mut main.clone(), 1.0),
            main.len(),
            hold_ms.iter().sum::<f64>() / hold_ms.len().max(1) as f64,
            hold_ms.iter().cloned().fold(0.0, f64::max),
            hold_ms.len(),
        );
    });
    drop(served);
}

//! Real faults on a real server process: kill -9 during an approved trial,
//! and SIGTERM during one. The console is `ilc-console serve` as a child
//! process on the default simulated robot in real time; the test talks to
//! it over HTTP and a WebSocket, then restarts it on the same data folder.

use crate::common::{self, repo};

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use futures_util::StreamExt;
use serde_json::{Value, json};

const OPERATOR: &str = "crash-test-operator-token";

struct Server {
    child: Child,
    base: String,
}

/// A failing assertion must not leave a console running (and holding the
/// test's output pipe open).
impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts `ilc-console serve` on an ephemeral port and waits for its address.
fn start(data: &Path) -> Server {
    let mut child = Command::new(env!("CARGO_BIN_EXE_ilc-console"))
        .args(["serve", "--bind", "127.0.0.1:0", "--config"])
        .arg(repo().join("config/humanoid.toml"))
        .arg("--data-dir")
        .arg(data)
        .env("ILC_OPERATOR_TOKEN", OPERATOR)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("the console starts");
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if let Some(("console", base)) = crate::common::process::listening(&line) {
                let _ = tx.send(base);
            }
        }
    });
    let base = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("the console prints its address within 60 s");
    Server { child, base }
}

async fn call(base: &str, method: &str, path: &str, body: Option<Value>) -> (u16, Value) {
    common::request(
        &reqwest::Client::new(),
        &format!("{base}{path}"),
        method,
        OPERATOR,
        body,
    )
    .await
}

/// Commanded samples already on disk in a recording that is still being written.
fn durable_samples(path: &Path) -> usize {
    let Ok(bytes) = std::fs::read(path) else { return 0 };
    let Ok(stream) = mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into()) else {
        return 0;
    };
    stream
        .map_while(Result::ok)
        .filter(|m| m.channel.topic == "/joints/commanded")
        .count()
}

/// Creates a writing-task session and approves trial 1; returns once the
/// trial itself has streamed `samples` samples and, with `recording`, once
/// at least `samples / 2` of them are flushed to that file.
async fn approve_and_run_to(base: &str, samples: u64, recording: Option<&Path>) {
    let url = format!("{}/api/ws?token={OPERATOR}", base.replace("http://", "ws://"));
    let (mut ws, _) = tokio_tungstenite::connect_async(url).await.unwrap();
    assert_eq!(call(base, "POST", "/api/control/take", None).await.0, 200);
    let (s, session) = call(base, "POST", "/api/sessions", Some(json!({"task": "lemniscate"}))).await;
    assert_eq!(s, 201, "{session}");
    let (s, plan) = call(base, "POST", "/api/sessions/1/plan", None).await;
    assert_eq!(s, 200, "{plan}");
    let (s, v) = call(
        base,
        "POST",
        "/api/sessions/1/approve",
        Some(json!({"plan_id": plan["plan_id"]})),
    )
    .await;
    assert_eq!(s, 202, "{v}");
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let msg = tokio::time::timeout_at(deadline.into(), ws.next())
            .await
            .expect("live samples within 60 s")
            .unwrap()
            .unwrap();
        let Ok(text) = msg.to_text() else { continue };
        let Ok(e) = serde_json::from_str::<Value>(text) else {
            continue;
        };
        if e["type"] != "sample" {
            continue;
        }
        if e["index"].as_u64().unwrap() >= samples {
            break;
        }
    }
    // On a loaded machine the recorder may trail the trial: wait until half
    // the samples streamed so far are durable.
    if let Some(p) = recording {
        while (durable_samples(p) as u64) < samples / 2 {
            assert!(Instant::now() < deadline, "the recording was not flushed within 60 s");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
}

/// The kinds of journal entries, in order.
fn kinds(journal: &Value) -> Vec<&str> {
    journal
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["kind"].as_str().unwrap())
        .collect()
}

fn wait_exit(child: &mut Child, within: Duration) -> std::process::ExitStatus {
    let end = Instant::now() + within;
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        assert!(Instant::now() < end, "the console did not exit within {within:?}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Messages per topic as Python's `mcap` reader sees them.
fn python_topic_counts(path: &Path) -> Option<Value> {
    let script = r#"
import json, sys
from mcap.reader import make_reader
counts = {}
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    for schema, channel, message in reader.iter_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
    summary = reader.get_summary()
    print(json.dumps({"counts": counts, "has_summary": summary is not None}))
"#;
    common::python_mcap(script, path)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_mid_trial_leaves_an_interrupted_trial_with_its_approver_and_a_readable_recording() {
    let dir = tempfile::tempdir().unwrap();
    let mut server = start(dir.path());
    // Three seconds into the trial, with a chunk from after 1.5 s on disk.
    let mcap_path = dir.path().join("sessions/000001/trial-001.mcap");
    approve_and_run_to(&server.base, 360, Some(&mcap_path)).await;
    server.child.kill().unwrap(); // SIGKILL: no handler runs
    server.child.wait().unwrap();

    let server = start(dir.path());
    let (s, v) = call(&server.base, "GET", "/api/sessions/1", None).await;
    assert_eq!(s, 200, "{v}");
    assert_eq!(v["state"], "ready", "the session goes on: {v}");
    let t = &v["trials"][0];
    assert_eq!(t["outcome"], "interrupted", "{t}");
    assert_eq!(t["approved_by"], "operator");
    assert_eq!(t["learned_from"], false);
    assert_eq!(t["plan_id"].as_str().unwrap().len(), 64);
    let samples = t["samples"].as_u64().unwrap();
    assert!(
        (120..1201).contains(&samples),
        "samples up to the last flushed second: {samples}; {t}"
    );
    // The recording was repaired: a summary, and every recovered sample.
    let bytes = std::fs::read(&mcap_path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary after recovery");
    assert!(summary.metadata_indexes.iter().any(|m| m.name == "trial"));
    let commanded = mcap::MessageStream::new(&bytes)
        .unwrap()
        .filter(|m| m.as_ref().unwrap().channel.topic == "/joints/commanded")
        .count() as u64;
    assert_eq!(commanded, samples);
    if let Some(py) = python_topic_counts(&mcap_path) {
        assert_eq!(py["has_summary"], true, "{py}");
        assert_eq!(py["counts"]["/joints/commanded"].as_u64(), Some(samples), "{py}");
        assert_eq!(py["counts"]["/joints/measured"].as_u64(), Some(samples), "{py}");
    }
    // The journal says who approved what, and that the trial was interrupted.
    let (_, journal) = call(&server.base, "GET", "/api/journal?session=1", None).await;
    let kinds = kinds(&journal);
    for k in ["session_created", "approved", "trial_started", "trial_interrupted"] {
        assert!(kinds.contains(&k), "{k} missing: {kinds:?}");
    }
    // The tool's poses were streamed into the recording as they arrived:
    // the interrupted trial is aligned from them, sample for sample.
    let interrupted = journal
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["kind"] == "trial_interrupted")
        .unwrap();
    let detail = &interrupted["detail"];
    assert_eq!(detail["poses_recovered"].as_u64(), Some(samples), "{interrupted}");
    let tracked = detail["tracked_mocap_frames_recovered"].as_u64().unwrap();
    // The simulated cameras run at 100 Hz against 120 Hz samples.
    assert!(
        tracked as f64 > 0.7 * samples as f64,
        "{tracked} frames for {samples} samples: {interrupted}"
    );
    let raw_frames = mcap::MessageStream::new(&bytes)
        .unwrap()
        .filter(|m| m.as_ref().unwrap().channel.topic == "/mocap/raw")
        .count() as u64;
    assert_eq!(raw_frames, detail["mocap_frames_recovered"].as_u64().unwrap());
    let (_, data) = call(&server.base, "GET", "/api/sessions/1/trials/1", None).await;
    let gaps = data["data"]["mocap_gap"].as_array().expect("a gap flag per sample");
    assert_eq!(gaps.len() as u64, samples);
    let gap_fraction = gaps.iter().filter(|g| g.as_bool() == Some(true)).count() as f64 / samples as f64;
    assert!(gap_fraction < 0.05, "recovered poses cover the trial: {gap_fraction}");
    let approved = journal
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["kind"] == "approved")
        .unwrap();
    assert_eq!(approved["actor"], "operator");
    assert_eq!(approved["detail"]["plan_id"], t["plan_id"]);
    // A new session gets a new id; the old one keeps its own.
    assert_eq!(call(&server.base, "POST", "/api/control/take", None).await.0, 200);
    let (s, next) = call(&server.base, "POST", "/api/sessions", Some(json!({"task": "glass"}))).await;
    assert_eq!(s, 201);
    assert_eq!(next["id"], 2);
    let (s, p) = call(&server.base, "POST", "/api/sessions/1/plan", None).await;
    assert_eq!(s, 200, "{p}");
    assert_eq!(p["trial"], 2);
    let mut server = server;
    server.child.kill().unwrap();
    server.child.wait().unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn control_changes_and_the_estop_reset_are_on_disk_before_their_answer() {
    let dir = tempfile::tempdir().unwrap();
    let mut server = start(dir.path());
    assert_eq!(call(&server.base, "POST", "/api/control/take", None).await.0, 200);
    // SIGKILL the instant the answer is in: no handler, no flush runs.
    server.child.kill().unwrap();
    server.child.wait().unwrap();
    let mut server = start(dir.path());
    assert_eq!(call(&server.base, "POST", "/api/estop", None).await.0, 200);
    assert_eq!(call(&server.base, "POST", "/api/control/take", None).await.0, 200);
    assert_eq!(call(&server.base, "POST", "/api/estop/reset", None).await.0, 200);
    server.child.kill().unwrap();
    server.child.wait().unwrap();
    let server = start(dir.path());
    let (_, journal) = call(&server.base, "GET", "/api/journal?order=oldest", None).await;
    let kinds = kinds(&journal);
    let taken = kinds.iter().filter(|k| **k == "control_taken").count();
    assert_eq!(taken, 2, "{kinds:?}");
    assert!(kinds.contains(&"emergency_stop_reset"), "{kinds:?}");
    // The e-stop goes ahead of the queue without waiting for the disk; the
    // reset after it waited, and the journal is written in queue order.
    assert!(kinds.contains(&"emergency_stop"), "{kinds:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_mid_trial_holds_the_robot_closes_the_recording_and_exits() {
    let dir = tempfile::tempdir().unwrap();
    let mut server = start(dir.path());
    approve_and_run_to(&server.base, 120, None).await;
    // SAFETY: signalling our own child process.
    assert_eq!(unsafe { libc::kill(server.child.id() as i32, libc::SIGTERM) }, 0);
    let status = wait_exit(&mut server.child, Duration::from_secs(20));
    assert!(status.success(), "clean exit after SIGTERM: {status:?}");

    let mut server = start(dir.path());
    let (_, v) = call(&server.base, "GET", "/api/sessions/1", None).await;
    let t = &v["trials"][0];
    assert_eq!(t["outcome"], "aborted", "stopped, not interrupted: {t}");
    assert_eq!(t["abort_reason"], "the console is shutting down");
    let samples = t["samples"].as_u64().unwrap();
    assert!((120..1201).contains(&samples), "{samples}");
    let mcap_path = dir.path().join("sessions/000001/trial-001.mcap");
    let bytes = std::fs::read(&mcap_path).unwrap();
    assert!(
        mcap::Summary::read(&bytes).unwrap().is_some(),
        "closed with its summary"
    );
    let (_, journal) = call(&server.base, "GET", "/api/journal?order=oldest", None).await;
    let kinds = kinds(&journal);
    assert!(kinds.contains(&"shutdown"), "{kinds:?}");
    let ended = kinds.iter().position(|k| *k == "trial_ended").unwrap();
    let shutdown = kinds.iter().position(|k| *k == "shutdown").unwrap();
    assert!(
        ended < shutdown,
        "the trial was booked before the console stopped: {kinds:?}"
    );
    server.child.kill().unwrap();
    server.child.wait().unwrap();
}

/// Peak resident memory of a process (VmHWM), in MiB.
fn peak_rss_mib(pid: u32) -> f64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let kib: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .unwrap()
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .unwrap();
    kib / 1024.0
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_burst_of_large_plots_keeps_the_server_within_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_ilc-console"))
        .args(["serve", "--bind", "127.0.0.1:0", "--pacing", "fast", "--data-dir"])
        .arg(dir.path())
        .env("ILC_OPERATOR_TOKEN", OPERATOR)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if let Some(("console", base)) = crate::common::process::listening(&line) {
                let _ = tx.send(base);
            }
        }
    });
    let server = Server {
        base: rx.recv_timeout(Duration::from_secs(60)).unwrap(),
        child,
    };
    let base = &server.base;
    call(base, "POST", "/api/control/take", None).await;
    call(base, "POST", "/api/sessions", Some(json!({"task": "glass"}))).await;
    let (_, plan) = call(base, "POST", "/api/sessions/1/plan", None).await;
    call(
        base,
        "POST",
        "/api/sessions/1/approve",
        Some(json!({"plan_id": plan["plan_id"]})),
    )
    .await;
    let deadline = Instant::now() + Duration::from_secs(60);
    while call(base, "GET", "/api/sessions/1", None).await.1["state"] != "ready" {
        assert!(Instant::now() < deadline);
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let before = peak_rss_mib(server.child.id());
    let http = reqwest::Client::new();
    let burst: Vec<_> = (0..16)
        .map(|_| {
            let (http, url) = (
                http.clone(),
                format!("{base}/api/sessions/1/plots/joints.png?width=4096&height=4096&dpi=600"),
            );
            tokio::spawn(async move {
                http.get(url)
                    .bearer_auth(OPERATOR)
                    .send()
                    .await
                    .unwrap()
                    .status()
                    .as_u16()
            })
        })
        .collect();
    let mut statuses = Vec::new();
    for b in burst {
        statuses.push(b.await.unwrap());
    }
    let peak = peak_rss_mib(server.child.id());
    // Either rendered, or refused while busy: never an error, never unbounded.
    assert!(statuses.iter().all(|s| *s == 200 || *s == 503), "{statuses:?}");
    assert!(statuses.contains(&200), "{statuses:?}");
    assert!(
        peak < 1536.0,
        "16 concurrent 4096² plots: peak {peak:.0} MiB (before {before:.0} MiB)"
    );
    eprintln!("plot burst: peak resident {peak:.0} MiB (before {before:.0} MiB), statuses {statuses:?}");
}

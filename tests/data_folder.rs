//! One console per data folder, private even when the folder is old: a
//! second `serve` on a folder in use exits naming the first, which goes on
//! serving; a folder made beforehand with 0755 holds nothing others can
//! read once `serve` has it.

use crate::common;

use std::os::unix::fs::PermissionsExt;
use std::time::{Duration, Instant};

use common::process::{serve, serve_command};

const OPERATOR: &str = "data-folder-operator-token";

fn command(data: &std::path::Path) -> std::process::Command {
    serve_command(data, OPERATOR)
}

#[tokio::test]
async fn a_second_console_on_a_folder_in_use_exits_and_an_old_folder_becomes_private() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    std::fs::create_dir_all(data.join("sessions")).unwrap();
    std::fs::write(data.join("notes.txt"), b"an operator's file").unwrap();
    for (p, mode) in [("", 0o755), ("sessions", 0o755), ("notes.txt", 0o644)] {
        std::fs::set_permissions(data.join(p), std::fs::Permissions::from_mode(mode)).unwrap();
    }
    let first = serve(command(&data));
    // Nothing in the folder is readable by group or others.
    let mut stack = vec![data.clone()];
    let mut seen = 0;
    while let Some(p) = stack.pop() {
        let meta = std::fs::symlink_metadata(&p).unwrap();
        assert_eq!(
            meta.permissions().mode() & 0o077,
            0,
            "{}: {:o}",
            p.display(),
            meta.permissions().mode()
        );
        seen += 1;
        if meta.is_dir() {
            stack.extend(std::fs::read_dir(&p).unwrap().map(|e| e.unwrap().path()));
        }
    }
    assert!(seen >= 4 && data.join("journal.db").exists());

    // A trial on the way in the first console.
    let http = reqwest::Client::new();
    let api = |method: &str, path: &str, body: Option<serde_json::Value>| {
        let mut req = http
            .request(method.parse().unwrap(), format!("{}{path}", first.base))
            .bearer_auth(OPERATOR);
        if let Some(b) = body {
            req = req.json(&b);
        }
        async move {
            let resp = req.send().await.unwrap();
            (
                resp.status().as_u16(),
                resp.json::<serde_json::Value>().await.unwrap_or_default(),
            )
        }
    };
    assert_eq!(api("POST", "/api/control/take", None).await.0, 200);
    let (s, _) = api("POST", "/api/sessions", Some(serde_json::json!({"task": "lemniscate"}))).await;
    assert_eq!(s, 201);
    let (s, plan) = api("POST", "/api/sessions/1/plan", None).await;
    assert_eq!(s, 200, "{plan}");
    let (s, v) = api(
        "POST",
        "/api/sessions/1/approve",
        Some(serde_json::json!({"plan_id": plan["plan_id"]})),
    )
    .await;
    assert_eq!(s, 202, "{v}");

    // The second console exits at once, naming the first, and runs no recovery.
    let started = Instant::now();
    let out = command(&data).output().unwrap();
    assert!(!out.status.success(), "a second console on a folder in use must fail");
    assert!(started.elapsed() < Duration::from_secs(30));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!("in use by another console (pid {})", first.child.id())),
        "{stderr}"
    );
    // The first's trial runs to its end, whole: every sample in its
    // recording, and no `trial_interrupted` in the journal.
    let deadline = Instant::now() + Duration::from_secs(90);
    let trial = loop {
        let (_, st) = api("GET", "/api/sessions/1", None).await;
        if st["state"] != "executing" && st["trials"].as_array().is_some_and(|t| !t.is_empty()) {
            break st["trials"][0].clone();
        }
        assert!(Instant::now() < deadline, "the trial did not end: {st}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert_eq!(trial["outcome"], "completed", "{trial}");
    let bytes = std::fs::read(data.join("sessions/000001/trial-001.mcap")).unwrap();
    let commanded = mcap::MessageStream::new(&bytes)
        .expect("a whole recording")
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "/joints/commanded")
        .count();
    assert_eq!(commanded as u64, trial["samples"].as_u64().unwrap(), "{trial}");
    let (s, journal) = api("GET", "/api/journal", None).await;
    assert_eq!(s, 200);
    let text = journal.to_string();
    assert!(
        text.contains("trial_ended") && !text.contains("trial_interrupted"),
        "{journal}"
    );
    drop(first);
    // Once it is gone, the folder is free again.
    let again = serve(command(&data));
    drop(again);
}

#[test]
fn init_writes_its_files_for_the_owner_only() {
    let dir = tempfile::tempdir().unwrap();
    let out = common::console_cli().arg("init").arg(dir.path()).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // robot.toml is where `key_hex` goes.
    for name in ["robot.toml", "humanoid.urdf"] {
        let mode = std::fs::metadata(dir.path().join(name)).unwrap().permissions().mode();
        assert_eq!(mode & 0o077, 0, "{name}: {mode:o}");
    }
}

//! One console per data folder, private even when the folder is old: a
//! second `serve` on a folder in use exits naming the first, which goes on
//! serving; a folder made beforehand with 0755 holds nothing others can
//! read once `serve` has it.

use crate::common;

use std::os::unix::fs::PermissionsExt;
use std::time::{Duration, Instant};

use common::process::serve;

const OPERATOR: &str = "data-folder-operator-token";

fn command(data: &std::path::Path) -> std::process::Command {
    let mut c = common::console_cli();
    c.args(["serve", "--bind", "127.0.0.1:0", "--config"])
        .arg(common::repo().join("config/humanoid.toml"))
        .arg("--data-dir")
        .arg(data)
        .env("ILC_OPERATOR_TOKEN", OPERATOR)
        .env("RUST_LOG", "error");
    c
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
    // The first goes on serving.
    let resp = reqwest::Client::new()
        .get(format!("{}/api/status", first.base))
        .bearer_auth(OPERATOR)
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status().as_u16(), 200);
    drop(first);
    // Once it is gone, the folder is free again.
    let again = serve(command(&data));
    drop(again);
}

//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use ilc_console::config::{LoadedRobot, load_robot};

pub mod flood;
pub mod process;
pub mod relay;

/// The console's binary, run from the repository root.
pub fn console_cli() -> std::process::Command {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_ilc-console"));
    c.current_dir(repo());
    c
}

/// Runs the console's binary with `args`; panics with its output unless it succeeds.
pub fn console_cli_ok(args: &[&str]) -> std::process::Output {
    succeeded(args, console_cli().args(args).output().unwrap())
}

/// `out` of `ilc-console args`; panics with its output unless it succeeded.
pub fn succeeded(args: &[&str], out: std::process::Output) -> std::process::Output {
    assert!(
        out.status.success(),
        "ilc-console {args:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// One request to a running console with `token`: the status and the body
/// as JSON (`null` when it is not JSON).
pub async fn request(
    http: &reqwest::Client,
    url: &str,
    method: &str,
    token: &str,
    body: Option<serde_json::Value>,
) -> (u16, serde_json::Value) {
    let mut req = http.request(method.parse().unwrap(), url).bearer_auth(token);
    if let Some(b) = body {
        req = req.json(&b);
    }
    let resp = req.send().await.unwrap();
    let status = resp.status().as_u16();
    (status, resp.json().await.unwrap_or(serde_json::Value::Null))
}

/// Runs `script` (which prints one JSON value) with the recording's path as
/// its argument, in the Python that has the `mcap` reader
/// (`tests/run.sh` installs it into `target/test-venv`). `None` when the
/// package is missing and `ILC_REQUIRE_PYTHON_MCAP` is unset.
pub fn python_mcap(script: &str, path: &Path) -> Option<serde_json::Value> {
    let venv = repo().join("target/test-venv/bin/python");
    let python = std::env::var("ILC_TEST_PYTHON")
        .map(PathBuf::from)
        .unwrap_or(if venv.exists() { venv } else { "python3".into() });
    let out = std::process::Command::new(&python)
        .arg("-c")
        .arg(script)
        .arg(path)
        .output()
        .ok()?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("No module named 'mcap'") && std::env::var_os("ILC_REQUIRE_PYTHON_MCAP").is_none(),
            "python's mcap reader failed on {}: {err}",
            path.display()
        );
        eprintln!("note: python's mcap package is missing; checked with the Rust reader only");
        return None;
    }
    Some(serde_json::from_slice(&out.stdout).unwrap())
}

pub fn humanoid() -> LoadedRobot {
    load_robot(&repo().join("config/humanoid.toml")).expect("default robot loads")
}

pub fn write_temp(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

pub mod server {
    //! A console on the simulated robot with known tokens, for API tests.
    use std::path::Path;
    use std::sync::Arc;

    use axum::Router;
    use axum::body::Body;
    use axum::http::{HeaderMap, Request, StatusCode};
    use ilc_console::access::{Principal, Role, TokenStore};
    use ilc_console::cli::hardware::safety_limits;
    use ilc_console::clock::Pacing;
    use ilc_console::config::load_simulation;
    use ilc_console::console::{Console, ConsoleOptions};
    use ilc_console::control::Hardware;
    use ilc_console::http::{AppState, app};
    use ilc_console::robot::SafeLink;
    use ilc_console::sim::{Scenario, simulate};
    use serde_json::Value;
    use tower::ServiceExt;

    pub const OPERATOR: &str = "operator-token";
    pub const OPERATOR_2: &str = "second-operator-token";
    pub const VIEWER: &str = "viewer-token";

    pub fn tokens() -> TokenStore {
        let mut t = TokenStore::default();
        t.add_token(
            OPERATOR,
            Principal {
                name: "alice".into(),
                role: Role::Operator,
            },
        );
        t.add_token(
            OPERATOR_2,
            Principal {
                name: "bob".into(),
                role: Role::Operator,
            },
        );
        t.add_token(
            VIEWER,
            Principal {
                name: "victor".into(),
                role: Role::Viewer,
            },
        );
        t
    }

    pub fn sim_hardware(pacing: Pacing) -> Hardware {
        sim_hardware_with(pacing, Scenario::Identified, 1)
    }

    /// The simulated robot of `scenario` with its errors drawn from `seed`.
    pub fn sim_hardware_with(pacing: Pacing, scenario: Scenario, seed: u64) -> Hardware {
        let robot = super::humanoid();
        let mut sim = load_simulation(&robot.path).unwrap();
        sim.payload_kg = robot.config.tasks.glass.as_ref().unwrap().payload_kg;
        let (link, mocap) = simulate(&robot.model, &sim, scenario, seed, 1.0 / 120.0);
        Hardware {
            link: Box::new(SafeLink::new(link, safety_limits(&robot))),
            mocap: Box::new(mocap),
            pacing,
        }
    }

    pub fn console_with(data_dir: &Path, hardware: Hardware) -> Arc<Console> {
        Console::new(options(data_dir), hardware).unwrap()
    }

    /// Options for a test console: real-time scheduling where permitted, but
    /// no memory locking (many consoles share one test process).
    pub fn options(data_dir: &Path) -> ConsoleOptions {
        let mut o = ConsoleOptions::new(super::humanoid(), data_dir.to_path_buf(), tokens());
        o.realtime.lock_memory = false;
        o
    }

    pub fn console(data_dir: &Path) -> Arc<Console> {
        console_with(data_dir, sim_hardware(Pacing::Fast))
    }

    /// One request through `router` with `oneshot`: the status, the headers,
    /// and the body as JSON (a JSON string of the text when it is not JSON,
    /// so a failing assertion shows what came back).
    pub async fn send(router: &Router, req: Request<Body>) -> (StatusCode, HeaderMap, Value) {
        let resp = router.clone().oneshot(req).await.unwrap();
        let status = resp.status();
        let headers = resp.headers().clone();
        let bytes = axum::body::to_bytes(resp.into_body(), 1 << 26).await.unwrap();
        let body =
            serde_json::from_slice(&bytes).unwrap_or_else(|_| Value::String(String::from_utf8_lossy(&bytes).into()));
        (status, headers, body)
    }

    /// A request with an optional bearer token and an optional raw JSON body
    /// (raw, so that malformed bodies can be sent).
    pub async fn call_raw(
        router: &Router,
        method: &str,
        uri: &str,
        token: Option<&str>,
        body: Option<&str>,
    ) -> (StatusCode, Value) {
        let mut req = Request::builder().method(method).uri(uri);
        if let Some(t) = token {
            req = req.header("authorization", format!("Bearer {t}"));
        }
        let req = match body {
            Some(b) => req
                .header("content-type", "application/json")
                .body(Body::from(b.to_string()))
                .unwrap(),
            None => req.body(Body::empty()).unwrap(),
        };
        let (status, _, v) = send(router, req).await;
        (status, v)
    }

    /// [`call_raw`] with a JSON value for the body.
    pub async fn call(
        router: &Router,
        method: &str,
        uri: &str,
        token: Option<&str>,
        body: Option<Value>,
    ) -> (StatusCode, Value) {
        call_raw(router, method, uri, token, body.map(|b| b.to_string()).as_deref()).await
    }

    /// Serves `console` on 127.0.0.1:0 and returns its base URL.
    pub async fn spawn(console: Arc<Console>) -> String {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        tokio::spawn(async move { axum::serve(listener, app(AppState::new(console))).await.unwrap() });
        format!("http://{addr}")
    }
}

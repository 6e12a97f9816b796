//! HTTPS in the process, on a real server: a certificate made by
//! `ilc-console cert`, both listeners over TLS, a Foxglove protocol client
//! (a small one, following the spec) receiving a live trial over `wss`,
//! refused without a ticket or with a spent one, and the certificate
//! swapped by SIGHUP during that trial: the trial completes, new
//! connections see the new certificate.

use std::io::{BufRead, BufReader};
use std::path::Path;

use crate::common::repo;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use rustls::pki_types::{CertificateDer, ServerName, pem::PemObject};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

const OPERATOR: &str = "tls-test-operator-token";

fn cli(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_ilc-console"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// `ilc-console cert` into `dir`; the fingerprint it printed.
fn make_cert(dir: &Path) -> String {
    let out = cli(&[
        "cert",
        "--out",
        dir.to_str().unwrap(),
        "--host",
        "localhost,127.0.0.1",
        "--force",
    ]);
    out.lines()
        .find_map(|l| l.strip_prefix("SHA-256 fingerprint: "))
        .expect("the fingerprint is printed")
        .to_string()
}

#[allow(deprecated)] // ring's provider: the one the console uses
fn client_config(cert_pem: &Path) -> rustls::ClientConfig {
    let mut roots = rustls::RootCertStore::empty();
    for c in CertificateDer::pem_file_iter(cert_pem).unwrap() {
        roots.add(c.unwrap()).unwrap();
    }
    rustls::ClientConfig::builder_with_provider(Arc::new(rustls::crypto::ring::default_provider()))
        .with_safe_default_protocol_versions()
        .unwrap()
        .with_root_certificates(roots)
        .with_no_client_auth()
}

struct Server {
    child: Child,
    base: String,
    estop: String,
    lines: std::sync::mpsc::Receiver<String>,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start(dir: &Path, tls: &Path) -> Server {
    let config = std::fs::read_to_string(repo().join("config/humanoid.toml"))
        .unwrap()
        .replace(
            "urdf = \"../assets/humanoid/humanoid.urdf\"",
            &format!("urdf = {:?}", repo().join("assets/humanoid/humanoid.urdf")),
        );
    let config = format!(
        "{config}\n[server.tls]\ncert = {:?}\nkey = {:?}\n",
        tls.join("cert.pem"),
        tls.join("key.pem")
    );
    let path = dir.join("robot.toml");
    std::fs::write(&path, config).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_ilc-console"))
        .args(["serve", "--bind", "127.0.0.1:0", "--config"])
        .arg(&path)
        .arg("--data-dir")
        .arg(dir.join("data"))
        .env("ILC_OPERATOR_TOKEN", OPERATOR)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, lines) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let (mut base, mut estop) = (None, None);
    let deadline = Instant::now() + Duration::from_secs(60);
    while base.is_none() || estop.is_none() {
        let line = lines
            .recv_timeout(deadline.saturating_duration_since(Instant::now()))
            .expect("the console prints both addresses within 60 s");
        match crate::common::process::listening(&line) {
            Some(("console", b)) => base = Some(b.replace("127.0.0.1", "localhost")),
            Some((_, e)) => estop = Some(e.replace("127.0.0.1", "localhost")),
            None => {}
        }
    }
    Server {
        child,
        base: base.unwrap(),
        estop: estop.unwrap(),
        lines,
    }
}

impl Server {
    /// Waits for a line of the console's output starting with `prefix`.
    fn line(&self, prefix: &str, within: Duration) -> String {
        let deadline = Instant::now() + within;
        loop {
            let line = self
                .lines
                .recv_timeout(deadline.saturating_duration_since(Instant::now()))
                .unwrap_or_else(|_| panic!("no line `{prefix}…` within {within:?}"));
            if let Some(rest) = line.strip_prefix(prefix) {
                return rest.to_string();
            }
        }
    }
}

async fn call(http: &reqwest::Client, url: &str, method: &str, body: Option<Value>) -> (u16, Value) {
    crate::common::request(http, url, method, OPERATOR, body).await
}

type Wss = tokio_tungstenite::WebSocketStream<tokio_rustls::client::TlsStream<tokio::net::TcpStream>>;

/// A TLS connection to the console trusting only `config`'s roots.
async fn tls_connect(
    base: &str,
    config: &rustls::ClientConfig,
) -> std::io::Result<tokio_rustls::client::TlsStream<tokio::net::TcpStream>> {
    let port = base.rsplit(':').next().unwrap().split('/').next().unwrap();
    let tcp = tokio::net::TcpStream::connect(format!("127.0.0.1:{port}")).await?;
    tokio_rustls::TlsConnector::from(Arc::new(config.clone()))
        .connect(ServerName::try_from("localhost").unwrap().to_owned(), tcp)
        .await
}

/// Opens `/foxglove` over wss; the HTTP status when the upgrade is refused.
async fn foxglove(base: &str, config: &rustls::ClientConfig, query: &str) -> Result<Wss, u16> {
    let tls = tls_connect(base, config).await.unwrap();
    let mut req = format!("{}/foxglove{query}", base.replace("https://", "wss://"))
        .into_client_request()
        .unwrap();
    req.headers_mut()
        .insert("sec-websocket-protocol", "foxglove.websocket.v1".parse().unwrap());
    match tokio_tungstenite::client_async(req, tls).await {
        Ok((ws, resp)) => {
            assert_eq!(resp.headers()["sec-websocket-protocol"], "foxglove.websocket.v1");
            Ok(ws)
        }
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => Err(r.status().as_u16()),
        Err(e) => panic!("{e}"),
    }
}

async fn next_text(ws: &mut Wss) -> Value {
    loop {
        let m = tokio::time::timeout(Duration::from_secs(30), ws.next())
            .await
            .expect("a message within 30 s")
            .unwrap()
            .unwrap();
        if let Message::Text(t) = m {
            return serde_json::from_str(&t).unwrap();
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn https_foxglove_over_tls_and_a_certificate_swapped_by_sighup_mid_trial() {
    let dir = tempfile::tempdir().unwrap();
    let tls = dir.path().join("tls");
    let first = make_cert(&tls);
    let old_trust = client_config(&tls.join("cert.pem"));
    let server = start(dir.path(), &tls);
    assert!(server.base.starts_with("https://") && server.estop.starts_with("https://"));
    let http = reqwest::Client::builder()
        .use_preconfigured_tls(old_trust.clone())
        .build()
        .unwrap();

    // HTTPS with HSTS; the e-stop listener speaks TLS too.
    let resp = http
        .get(format!("{}/api/status", server.base))
        .bearer_auth(OPERATOR)
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), 200);
    assert!(
        resp.headers()["strict-transport-security"]
            .to_str()
            .unwrap()
            .starts_with("max-age=")
    );
    // A handshake begun and never finished, and one finished but never
    // followed by a request: the console closes both (5 s each, checked
    // at the end of the test).
    let port = server
        .base
        .rsplit(':')
        .next()
        .unwrap()
        .trim_end_matches('/')
        .to_string();
    let half_handshake = tokio::spawn(async move {
        use tokio::io::{AsyncReadExt, AsyncWriteExt};
        let opened = Instant::now();
        let mut tcp = tokio::net::TcpStream::connect(format!("127.0.0.1:{port}"))
            .await
            .unwrap();
        tcp.write_all(&[0x16, 0x03, 0x01, 0x02, 0x00]).await.unwrap();
        let mut b = [0u8; 64];
        while matches!(tcp.read(&mut b).await, Ok(n) if n > 0) {}
        opened.elapsed()
    });
    let silent_after_handshake = {
        let (base, trust) = (server.base.clone(), old_trust.clone());
        tokio::spawn(async move {
            use tokio::io::AsyncReadExt;
            let opened = Instant::now();
            let mut tls = tls_connect(&base, &trust).await.unwrap();
            let mut b = [0u8; 64];
            while matches!(tls.read(&mut b).await, Ok(n) if n > 0) {}
            opened.elapsed()
        })
    };
    let (status, body) = call(&http, &server.estop, "POST", None).await;
    assert_eq!((status, body["estop_latched"].as_bool()), (200, Some(true)), "{body}");
    assert_eq!(
        call(&http, &format!("{}/api/control/take", server.base), "POST", None)
            .await
            .0,
        200
    );
    assert_eq!(
        call(&http, &format!("{}/api/estop/reset", server.base), "POST", None)
            .await
            .0,
        200
    );

    // Foxglove: refused without a ticket and with a spent one.
    assert_eq!(foxglove(&server.base, &old_trust, "").await.err(), Some(401));
    let (_, t) = call(&http, &format!("{}/api/ws-ticket", server.base), "POST", None).await;
    let ticket = t["ticket"].as_str().unwrap().to_string();
    let mut fox = foxglove(&server.base, &old_trust, &format!("?ticket={ticket}"))
        .await
        .unwrap();
    assert_eq!(
        foxglove(&server.base, &old_trust, &format!("?ticket={ticket}"))
            .await
            .err(),
        Some(401),
        "a spent ticket is refused"
    );
    let info = next_text(&mut fox).await;
    assert_eq!(
        (info["op"].as_str(), info["capabilities"].as_array().map(Vec::len)),
        (Some("serverInfo"), Some(0))
    );
    let adv = next_text(&mut fox).await;
    assert_eq!(adv["op"], "advertise");
    let ids: std::collections::HashMap<String, u64> = adv["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            assert_eq!(
                (c["encoding"].as_str(), c["schemaEncoding"].as_str()),
                (Some("json"), Some("jsonschema"))
            );
            (c["topic"].as_str().unwrap().to_string(), c["id"].as_u64().unwrap())
        })
        .collect();
    for topic in [
        "/robot_description",
        "/tf",
        "/tool/measured",
        "/tool/reference",
        "/tool/desired",
        "/joints/commanded",
        "/joints/measured",
        "/trial/metrics",
        "/log",
    ] {
        assert!(ids.contains_key(topic), "{topic} advertised: {adv}");
    }
    // Subscription ids of our own choosing (100 + n), one per channel.
    let wanted = [
        "/robot_description",
        "/tf",
        "/tool/measured",
        "/tool/reference",
        "/trial/metrics",
        "/log",
    ];
    let subs: Vec<Value> = wanted
        .iter()
        .enumerate()
        .map(|(n, t)| json!({"id": 100 + n, "channelId": ids[*t]}))
        .collect();
    fox.send(Message::Text(
        json!({"op": "subscribe", "subscriptions": subs}).to_string().into(),
    ))
    .await
    .unwrap();
    // Publishing is refused with an error status; the connection stays.
    fox.send(Message::Text(
        json!({"op": "advertise", "channels": []}).to_string().into(),
    ))
    .await
    .unwrap();

    // A trial, approved over HTTPS.
    let api = |p: &str| format!("{}{p}", server.base);
    let (s, session) = call(&http, &api("/api/sessions"), "POST", Some(json!({"task": "glass"}))).await;
    assert_eq!(s, 201, "{session}");
    let (s, plan) = call(&http, &api("/api/sessions/1/plan"), "POST", None).await;
    assert_eq!(s, 200, "{plan}");
    let (s, v) = call(
        &http,
        &api("/api/sessions/1/approve"),
        "POST",
        Some(json!({"plan_id": plan["plan_id"]})),
    )
    .await;
    assert_eq!(s, 202, "{v}");

    let mut by_topic: std::collections::HashMap<u64, Vec<(Instant, Value)>> = Default::default();
    let mut refused_publish = false;
    let mut swapped = None;
    let deadline = Instant::now() + Duration::from_secs(120);
    let metrics_sub = 100 + wanted.iter().position(|t| *t == "/trial/metrics").unwrap() as u64;
    loop {
        let m = tokio::time::timeout_at(deadline.into(), fox.next())
            .await
            .expect("the trial ends within 120 s")
            .unwrap()
            .unwrap();
        match m {
            Message::Binary(b) => {
                assert_eq!(b[0], 1, "Message Data");
                let sub = u32::from_le_bytes(b[1..5].try_into().unwrap()) as u64;
                let v: Value = serde_json::from_slice(&b[13..]).unwrap();
                by_topic.entry(sub).or_default().push((Instant::now(), v));
                let tf = by_topic.get(&101).map_or(0, Vec::len);
                // Mid-trial: a new certificate on disk, then SIGHUP.
                if swapped.is_none() && tf == 200 {
                    let second = make_cert(&tls);
                    assert_ne!(second, first);
                    unsafe { libc::kill(server.child.id() as i32, libc::SIGHUP) };
                    let said = server.line(
                        "SIGHUP: certificate reloaded; SHA-256 fingerprint: ",
                        Duration::from_secs(20),
                    );
                    assert_eq!(said, second);
                    swapped = Some(second);
                }
                if sub == metrics_sub {
                    break;
                }
            }
            Message::Text(t) => {
                let v: Value = serde_json::from_str(&t).unwrap();
                if v["op"] == "status" && v["level"] == 2 && v["message"].as_str().unwrap().contains("advertise") {
                    refused_publish = true;
                }
            }
            _ => {}
        }
    }
    assert!(refused_publish, "client publishing is refused with an error status");
    assert!(swapped.is_some(), "the certificate was swapped mid-trial");
    let metrics = &by_topic[&metrics_sub][0].1;
    assert_eq!(
        metrics["outcome"], "completed",
        "the trial completed across the reload: {metrics}"
    );
    assert!(metrics["e_norm"].as_f64().unwrap() > 0.0);
    // The URDF is latched for the new subscriber.
    assert!(by_topic[&100][0].1["data"].as_str().unwrap().contains("<robot"));
    // /tf and the reference at the trial's rate (120 Hz), the measured tool
    // at the mocap's (100 Hz in this config).
    for (sub, hz) in [(101u64, 120.0), (102, 100.0), (103, 120.0)] {
        let got = &by_topic[&sub];
        assert!(got.len() > 240, "sub {sub}: {} messages", got.len());
        let stamps: Vec<f64> = got
            .iter()
            .map(|(_, v)| {
                let t = if sub == 101 {
                    &v["transforms"][0]["timestamp"]
                } else {
                    &v["timestamp"]
                };
                t["sec"].as_f64().unwrap() + t["nsec"].as_f64().unwrap() * 1e-9
            })
            .collect();
        let rate = (stamps.len() - 1) as f64 / (stamps.last().unwrap() - stamps[0]);
        assert!((rate - hz).abs() < 0.1 * hz, "sub {sub}: {rate:.1} Hz, not {hz}");
    }
    let tf = &by_topic[&101][0].1["transforms"];
    assert!(
        tf.as_array().unwrap().len() > 5 && tf[0]["parent_frame_id"].is_string(),
        "{tf}"
    );
    let logs: Vec<String> = by_topic[&105]
        .iter()
        .map(|(_, v)| v["message"].as_str().unwrap().to_string())
        .collect();
    assert!(logs.iter().any(|l| l.contains("approved by operator")), "{logs:?}");

    // The report names who watched live (this Foxglove client, still connected).
    let report = http
        .get(api("/api/sessions/1/report.html"))
        .bearer_auth(OPERATOR)
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        report.contains("<dt>Watched live</dt><dd>operator (Foxglove)"),
        "{}",
        &report[..2000.min(report.len())]
    );

    // New connections see the new certificate; the old one is no longer served.
    let new_trust = client_config(&tls.join("cert.pem"));
    assert!(
        tls_connect(&server.base, &new_trust).await.is_ok(),
        "the new certificate is served"
    );
    assert!(
        tls_connect(&server.base, &old_trust).await.is_err(),
        "the old certificate is gone"
    );
    assert!(
        tls_connect(&server.estop, &new_trust).await.is_ok(),
        "the e-stop listener reloaded too"
    );
    for (what, closed) in [
        ("an unfinished handshake", half_handshake),
        ("a handshake with no request", silent_after_handshake),
    ] {
        let after = tokio::time::timeout(Duration::from_secs(30), closed)
            .await
            .unwrap_or_else(|_| panic!("{what}: still open after 30 s"))
            .unwrap();
        assert!(after < Duration::from_secs(12), "{what}: closed after {after:?}");
    }
}

//! A careless or hostile caller: every bound answers a 4xx naming the field
//! and the bound and stores nothing; tokens stay out of URLs; tickets work
//! once; foreign pages cannot open the WebSocket; a gone operator's control
//! can be taken over; pages carry security headers.

use crate::common;

use std::f64::consts::FRAC_1_SQRT_2;
use std::time::Duration;

use axum::body::Body;
use axum::http::{Request, StatusCode};
use common::server::*;
use ilc_console::console::Console;
use ilc_console::http::{AppState, MAX_BODY_BYTES, app};
use serde_json::{Value, json};
use tower::ServiceExt;

fn router_for(console: std::sync::Arc<Console>) -> axum::Router {
    app(AppState::new(console))
}

/// `n` timed poses near the glass task's start over `duration_s`.
fn custom_points(n: usize, duration_s: f64) -> Vec<[f64; 8]> {
    (0..n)
        .map(|i| {
            let t = duration_s * i as f64 / (n - 1) as f64;
            [t, 0.35, -0.24, 1.10, FRAC_1_SQRT_2, 0.0, FRAC_1_SQRT_2, 0.0]
        })
        .collect()
}

#[tokio::test]
async fn every_bound_is_a_4xx_naming_the_field_and_nothing_is_stored() {
    let dir = tempfile::tempdir().unwrap();
    let router = router_for(console(dir.path()));
    call(&router, "POST", "/api/control/take", Some(OPERATOR), None).await;
    let cases: Vec<(Value, &str)> = vec![
        // The request that used to abort the server on allocation.
        (
            json!({"task": "custom", "points": custom_points(2, 1e8)}),
            "at most 600 s",
        ),
        (
            json!({"task": "custom", "points": custom_points(2, 1e5)}),
            "at most 600 s",
        ),
        (
            json!({"task": "custom", "points": custom_points(100_001, 10.0)}),
            "at most 100000",
        ),
        // The cutoffs that used to panic the filter design.
        (json!({"task": "glass", "filter_cutoff_hz": 1e-12}), "filter_cutoff_hz"),
        (json!({"task": "glass", "filter_cutoff_hz": 1e-300}), "filter_cutoff_hz"),
        (
            json!({"task": "glass", "filter_cutoff_hz": 0.05}),
            "below one cycle per trial",
        ),
        (json!({"task": "glass", "filter_cutoff_hz": 61}), "Nyquist"),
        (json!({"task": "glass", "patience": 0}), "patience"),
        (json!({"task": "glass", "patience": 5000}), "patience"),
        (json!({"task": "glass", "max_trials": 100000}), "max_trials"),
        // Auto-approval bounds that bound nothing, or a misspelt one.
        (
            json!({"task": "glass", "auto_approve": {"max_change_rad": 1e308, "max_speed_rad_s": 3.0}}),
            "auto_approve.max_change_rad",
        ),
        (
            json!({"task": "glass", "auto_approve": {"max_change_rad": 0.5, "max_speed_rad_s": 1e308}}),
            "auto_approve.max_speed_rad_s",
        ),
        (
            json!({"task": "glass", "auto_approve": {"max_change_rad": 0.5, "max_speed_rad_s": 3.0, "max_speeed": 1}}),
            "max_speeed",
        ),
    ];
    for (body, needle) in cases {
        let (s, v) = call(&router, "POST", "/api/sessions", Some(OPERATOR), Some(body.clone())).await;
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{v}");
        let msg = v["error"]["message"].as_str().unwrap();
        assert!(msg.contains(needle), "{needle} not in: {msg}");
    }
    let (_, sessions) = call(&router, "GET", "/api/sessions", Some(OPERATOR), None).await;
    assert_eq!(sessions, json!([]), "nothing was stored");
    // The same cutoffs on PATCH change nothing.
    let (s, v) = call(
        &router,
        "POST",
        "/api/sessions",
        Some(OPERATOR),
        Some(json!({"task": "glass"})),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    for cutoff in [1e-12, 1e-300] {
        let (s, v) = call(
            &router,
            "PATCH",
            "/api/sessions/1/settings",
            Some(OPERATOR),
            Some(json!({"filter_cutoff_hz": cutoff})),
        )
        .await;
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{v}");
    }
    let (_, v) = call(&router, "GET", "/api/sessions/1", Some(OPERATOR), None).await;
    assert_eq!(v["settings"]["filter_cutoff_hz"], 1.0);
    assert_eq!(v["changes"], json!([]));
    // A body over the limit is refused before it is read whole.
    let big = "x".repeat(MAX_BODY_BYTES + 1);
    let req = Request::builder()
        .method("POST")
        .uri("/api/sessions")
        .header("authorization", format!("Bearer {OPERATOR}"))
        .header("content-type", "application/json")
        .body(Body::from(big))
        .unwrap();
    let (s, _, _) = send(&router, req).await;
    assert_eq!(s, StatusCode::PAYLOAD_TOO_LARGE);
    // Plot sizes are bounded too.
    for q in ["width=8192", "height=10", "dpi=5000"] {
        let (s, v) = call(
            &router,
            "GET",
            &format!("/api/sessions/1/plots/convergence.png?{q}"),
            Some(VIEWER),
            None,
        )
        .await;
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{q}: {v}");
    }
}

#[tokio::test]
async fn tokens_stay_out_of_urls_and_websocket_tickets_work_once() {
    let dir = tempfile::tempdir().unwrap();
    let console = console(dir.path());
    let router = router_for(console.clone());
    // REST ignores ?token=.
    let (s, _) = call(&router, "GET", &format!("/api/status?token={VIEWER}"), None, None).await;
    assert_eq!(s, StatusCode::UNAUTHORIZED);
    // Tickets: from an authenticated POST, one connection each.
    let (s, v) = call(&router, "POST", "/api/ws-ticket", Some(VIEWER), None).await;
    assert_eq!(s, StatusCode::OK);
    let ticket = v["ticket"].as_str().unwrap().to_string();
    assert_eq!(v["expires_in_s"], 30);
    let base = spawn(console).await;
    let ws = base.replace("http://", "ws://");
    let (mut socket, _) = tokio_tungstenite::connect_async(format!("{ws}/api/ws?ticket={ticket}"))
        .await
        .unwrap();
    use futures_util::StreamExt;
    let hello = tokio::time::timeout(Duration::from_secs(10), socket.next())
        .await
        .unwrap()
        .unwrap()
        .unwrap();
    assert!(hello.to_text().unwrap().contains("\"victor\""), "{hello:?}");
    let again = tokio_tungstenite::connect_async(format!("{ws}/api/ws?ticket={ticket}")).await;
    assert!(again.is_err(), "a ticket is spent by its first connection");
    // A page from another origin may not open the socket with a user's credentials.
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    let mut req = format!("{ws}/api/ws?token={VIEWER}").into_client_request().unwrap();
    req.headers_mut()
        .insert("origin", "http://evil.example".parse().unwrap());
    let foreign = tokio_tungstenite::connect_async(req).await;
    match foreign {
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => assert_eq!(resp.status(), 403),
        other => panic!("a foreign origin was let in: {other:?}"),
    }
    // The Origin is checked before the ticket is redeemed: a refused page
    // does not spend it.
    let (_, v) = call(&router, "POST", "/api/ws-ticket", Some(VIEWER), None).await;
    let ticket = v["ticket"].as_str().unwrap().to_string();
    let mut req = format!("{ws}/api/ws?ticket={ticket}").into_client_request().unwrap();
    req.headers_mut()
        .insert("origin", "http://evil.example".parse().unwrap());
    assert!(tokio_tungstenite::connect_async(req).await.is_err());
    assert!(
        tokio_tungstenite::connect_async(format!("{ws}/api/ws?ticket={ticket}"))
            .await
            .is_ok(),
        "the refused upgrade left the ticket unspent"
    );
}

#[tokio::test]
async fn one_caller_cannot_open_sockets_without_bound() {
    use ilc_console::access::{Principal, Role};
    use ilc_console::http::ws_limits::MAX_SOCKETS_PER_CALLER;
    let dir = tempfile::tempdir().unwrap();
    let mut options = options(dir.path());
    // A caller of its own: the bound is per name, and other tests open sockets too.
    options.tokens.add_token(
        "socket-hoarder-token",
        Principal {
            name: "socket-hoarder".into(),
            role: Role::Viewer,
        },
    );
    let console = Console::new(options, sim_hardware(ilc_console::clock::Pacing::Fast)).unwrap();
    let ws = spawn(console).await.replace("http://", "ws://");
    let url = format!("{ws}/api/ws?token=socket-hoarder-token");
    let mut open = Vec::new();
    for _ in 0..MAX_SOCKETS_PER_CALLER {
        open.push(tokio_tungstenite::connect_async(&url).await.unwrap().0);
    }
    match tokio_tungstenite::connect_async(&url).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => assert_eq!(resp.status(), 429),
        other => panic!("socket {} was let in: {other:?}", MAX_SOCKETS_PER_CALLER + 1),
    }
    // Closing one gives its place back (once the server has seen it close).
    open.pop().unwrap().close(None).await.unwrap();
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    loop {
        if tokio_tungstenite::connect_async(&url).await.is_ok() {
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "a closed socket's place never came back"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test]
async fn a_gone_holder_is_taken_over_after_the_idle_limit_or_by_force_with_a_reason() {
    let dir = tempfile::tempdir().unwrap();
    let mut options = options(dir.path());
    options.control_idle_takeover = Duration::from_millis(300);
    let console = Console::new(options, sim_hardware(ilc_console::clock::Pacing::Fast)).unwrap();
    let mut events = console.events().subscribe();
    let router = router_for(console.clone());
    assert_eq!(
        call(&router, "POST", "/api/control/take", Some(OPERATOR), None).await.0,
        StatusCode::OK
    );
    // Bob cannot take it while Alice is active...
    let (s, v) = call(&router, "POST", "/api/control/take", Some(OPERATOR_2), None).await;
    assert_eq!(s, StatusCode::CONFLICT, "{v}");
    // ...except by force, which needs a reason.
    let (s, v) = call(
        &router,
        "POST",
        "/api/control/take",
        Some(OPERATOR_2),
        Some(json!({"force": true})),
    )
    .await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{v}");
    let (s, v) = call(
        &router,
        "POST",
        "/api/control/take",
        Some(OPERATOR_2),
        Some(json!({"force": true, "reason": "alice's browser crashed"})),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["taken_from"], "alice");
    // Bob goes idle; after the limit Alice takes it back without force.
    tokio::time::sleep(Duration::from_millis(350)).await;
    let (s, v) = call(&router, "POST", "/api/control/take", Some(OPERATOR), None).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["taken_from"], "bob");
    // Broadcast, and journalled with the reasons.
    let mut seen = Vec::new();
    while let Ok(e) = events.try_recv() {
        seen.push(serde_json::from_str::<Value>(&e.json).unwrap());
    }
    assert!(
        seen.iter()
            .any(|e| e["type"] == "control" && e["taken_from"] == "alice" && e["reason"] == "alice's browser crashed")
    );
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    loop {
        let rows = console.sessions.journal_entries(None, 100).unwrap();
        let takes: Vec<_> = rows.iter().filter(|r| r.kind == "control_taken").collect();
        if takes.len() == 3 {
            // Written on threads of their own: in any order.
            assert!(
                takes
                    .iter()
                    .any(|r| r.actor == "bob" && r.detail["reason"] == "alice's browser crashed")
            );
            assert!(
                takes
                    .iter()
                    .any(|r| r.actor == "alice" && r.detail["taken_from"] == "bob")
            );
            break;
        }
        assert!(std::time::Instant::now() < deadline, "{rows:?}");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

#[tokio::test]
async fn pages_and_api_answers_carry_security_headers() {
    let dir = tempfile::tempdir().unwrap();
    let router = router_for(console(dir.path()));
    for (uri, token) in [
        ("/", None),
        ("/web/js/main.js", None),
        ("/api/status", Some(VIEWER)),
        ("/api/nothing", Some(VIEWER)),
    ] {
        let mut req = Request::builder().uri(uri);
        if let Some(t) = token {
            req = req.header("authorization", format!("Bearer {t}"));
        }
        let (_, h, _) = send(&router, req.body(Body::empty()).unwrap()).await;
        let csp = h["content-security-policy"].to_str().unwrap();
        assert!(
            csp.contains("script-src 'self'") && !csp.contains("unsafe-inline"),
            "{uri}: {csp}"
        );
        assert!(csp.contains("frame-ancestors 'none'"), "{uri}");
        assert_eq!(h["x-content-type-options"], "nosniff", "{uri}");
        assert_eq!(h["referrer-policy"], "no-referrer", "{uri}");
    }
}

#[tokio::test]
async fn every_authenticated_write_is_in_the_audit_log_and_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let console = console(dir.path());
    let router = router_for(console.clone());
    call(&router, "POST", "/api/control/take", Some(OPERATOR), None).await;
    call(
        &router,
        "POST",
        "/api/sessions",
        Some(OPERATOR),
        Some(json!({"task": "glass"})),
    )
    .await;
    let (_, plan) = call(&router, "POST", "/api/sessions/1/plan", Some(OPERATOR), None).await;
    // A refused write is audited with its status too.
    let (s, _) = call(
        &router,
        "POST",
        "/api/sessions/1/approve",
        Some(OPERATOR),
        Some(json!({"plan_id": "nope"})),
    )
    .await;
    assert_eq!(s, StatusCode::CONFLICT);
    call(
        &router,
        "POST",
        "/api/sessions/1/approve",
        Some(OPERATOR),
        Some(json!({"plan_id": plan["plan_id"]})),
    )
    .await;
    assert!(console.wait_idle());
    call(&router, "POST", "/api/estop", Some(VIEWER), None).await;
    // Unauthenticated writes are not anyone's: not audited.
    call(&router, "POST", "/api/estop", None, None).await;
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    let rows = loop {
        let (_, rows) = call(&router, "GET", "/api/journal?kind=audit", Some(VIEWER), None).await;
        if rows.as_array().unwrap().len() >= 6 {
            break rows;
        }
        assert!(std::time::Instant::now() < deadline, "{rows}");
        tokio::time::sleep(Duration::from_millis(10)).await;
    };
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 6, "{rows:?}");
    let line = |r: &Value| {
        format!(
            "{} {} {} {}",
            r["actor"].as_str().unwrap(),
            r["detail"]["method"].as_str().unwrap(),
            r["detail"]["path"].as_str().unwrap(),
            r["detail"]["status"]
        )
    };
    let lines: Vec<String> = rows.iter().map(line).collect();
    for expected in [
        "alice POST /api/control/take 200",
        "alice POST /api/sessions 201",
        "alice POST /api/sessions/1/plan 200",
        "alice POST /api/sessions/1/approve 409",
        "alice POST /api/sessions/1/approve 202",
        "victor POST /api/estop 200",
    ] {
        assert!(lines.iter().any(|l| l == expected), "{expected} missing: {lines:?}");
    }
    assert_eq!(
        rows.iter().filter(|r| r["session"] == 1).count(),
        3,
        "plan and two approvals"
    );
    // The report carries the session's audit log.
    let req = Request::builder()
        .uri("/api/sessions/1/report.html")
        .header("authorization", format!("Bearer {VIEWER}"))
        .body(Body::empty())
        .unwrap();
    let resp = router.clone().oneshot(req).await.unwrap();
    if resp.status() == StatusCode::OK {
        let html = String::from_utf8(axum::body::to_bytes(resp.into_body(), 1 << 26).await.unwrap().to_vec()).unwrap();
        assert!(html.contains("<h2>Audit log</h2>"));
        assert!(html.contains("/api/sessions/1/approve"));
    } else {
        // No graphics adapter on this machine: plots, and so reports, are 503.
        assert_eq!(resp.status(), StatusCode::SERVICE_UNAVAILABLE);
    }
}

/// A viewer flooding writes (refused, to unknown routes, with long paths)
/// cannot flood the audit log: a burst is logged, the rest counted; no row
/// of an unknown route is put on a session; paths are cut short.
#[tokio::test]
async fn an_audit_flood_is_bounded_counted_and_never_pinned_on_a_session() {
    use ilc_console::journal::EntryKind;
    let dir = tempfile::tempdir().unwrap();
    let console = console(dir.path());
    let router = router_for(console.clone());
    let long = "x".repeat(5000);
    for i in 0..600 {
        let uri = format!("/api/sessions/1/no-such-route-{i}/{long}");
        let (s, _) = call(&router, "POST", &uri, Some(VIEWER), None).await;
        assert_eq!(s, StatusCode::NOT_FOUND);
    }
    let (_, status) = call(&router, "GET", "/api/status", Some(VIEWER), None).await;
    let dropped = status["audit_dropped"].as_u64().unwrap();
    assert!(
        dropped >= 600 - 200 - 20,
        "at most a burst is logged: {dropped} dropped"
    );
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    let rows = loop {
        let rows = console.sessions.journal_kind(None, EntryKind::Audit, 10_000).unwrap();
        if rows.len() as u64 + dropped >= 600 {
            break rows;
        }
        assert!(std::time::Instant::now() < deadline, "{} rows", rows.len());
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    assert!(rows.len() <= 220, "{} rows logged", rows.len());
    for r in &rows {
        assert_eq!(r.session, None, "an unknown route was put on session 1: {r:?}");
        assert!(r.detail["path"].as_str().unwrap().chars().count() <= 256);
        assert_eq!(r.detail["truncated"], true);
    }
    assert!(
        console
            .sessions
            .journal_kind(Some(1), EntryKind::Audit, 10)
            .unwrap()
            .is_empty()
    );
    // The API pages newest first, from a cursor.
    let seqs = |v: &serde_json::Value| {
        v.as_array()
            .unwrap()
            .iter()
            .map(|r| r["seq"].as_i64().unwrap())
            .collect::<Vec<_>>()
    };
    let (_, first) = call(&router, "GET", "/api/journal?kind=audit&limit=5", Some(VIEWER), None).await;
    let first = seqs(&first);
    assert_eq!(first.len(), 5);
    assert!(first.windows(2).all(|w| w[0] > w[1]), "newest first: {first:?}");
    assert_eq!(first[0], rows.last().unwrap().seq, "the newest row comes first");
    let uri = format!("/api/journal?kind=audit&limit=5&before={}", first[4]);
    let (_, next) = call(&router, "GET", &uri, Some(VIEWER), None).await;
    let next = seqs(&next);
    assert_eq!(next.len(), 5);
    assert!(next[0] < first[4], "the next page starts before the cursor: {next:?}");
}

/// With `allowed_origins` configured, only those pages may open the socket
/// (behind a proxy the console's own host is not what browsers see).
#[tokio::test]
async fn configured_origins_are_the_only_ones_let_in() {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    let dir = tempfile::tempdir().unwrap();
    let mut options = options(dir.path());
    options.allowed_origins = vec!["https://console.lab.example/".into()];
    let console = Console::new(options, sim_hardware(ilc_console::clock::Pacing::Fast)).unwrap();
    let base = spawn(console).await;
    let ws = base.replace("http://", "ws://");
    let open = |origin: String| {
        let mut req = format!("{ws}/api/ws?token={VIEWER}").into_client_request().unwrap();
        req.headers_mut().insert("origin", origin.parse().unwrap());
        tokio_tungstenite::connect_async(req)
    };
    assert!(
        open("https://Console.Lab.Example".into()).await.is_ok(),
        "the configured origin"
    );
    match open(base.clone()).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => assert_eq!(resp.status(), 403),
        other => panic!("an origin not configured was let in: {other:?}"),
    }
}

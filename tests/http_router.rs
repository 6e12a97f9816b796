//! Router tests with `oneshot`: authentication, roles and input validation.

use crate::common;

use axum::body::Body;
use axum::http::{Request, StatusCode};
use common::server::*;
use ilc_console::http::{AppState, app};
use serde_json::{Value, json};
use tower::ServiceExt;

fn error_message(v: &Value) -> String {
    assert!(v["error"]["code"].is_string(), "error shape: {v}");
    v["error"]["message"].as_str().unwrap().to_string()
}

const PROTECTED: [(&str, &str); 29] = [
    ("GET", "/api/status"),
    ("GET", "/api/robot"),
    ("GET", "/api/tasks"),
    ("POST", "/api/control/take"),
    ("POST", "/api/control/release"),
    ("POST", "/api/estop"),
    ("POST", "/api/estop/reset"),
    ("GET", "/api/sessions"),
    ("POST", "/api/sessions"),
    ("GET", "/api/sessions/1"),
    ("PATCH", "/api/sessions/1/settings"),
    ("POST", "/api/sessions/1/plan"),
    ("GET", "/api/sessions/1/pending"),
    ("POST", "/api/sessions/1/approve"),
    ("POST", "/api/sessions/1/reject"),
    ("POST", "/api/sessions/1/abort"),
    ("GET", "/api/sessions/1/trials"),
    ("GET", "/api/sessions/1/trials/1"),
    ("GET", "/api/sessions/1/trials/1/recording.mcap"),
    ("GET", "/api/sessions/1/trials/1/data.csv"),
    ("GET", "/api/sessions/1/plots/{file}"),
    ("GET", "/api/sessions/1/report.html"),
    ("GET", "/api/sessions/1/bundle.zip"),
    ("POST", "/api/ws-ticket"),
    ("GET", "/api/journal"),
    ("GET", "/api/restore-failures"),
    ("GET", "/api/registration"),
    ("POST", "/api/registration/poses"),
    ("DELETE", "/api/registration/poses"),
];

const OPERATOR_ONLY: [(&str, &str, Option<&str>); 11] = [
    ("POST", "/api/control/take", None),
    ("POST", "/api/control/release", None),
    ("POST", "/api/estop/reset", None),
    ("POST", "/api/sessions", Some(r#"{"task":"glass"}"#)),
    ("PATCH", "/api/sessions/1/settings", Some(r#"{"gamma":0.5}"#)),
    ("POST", "/api/sessions/1/plan", None),
    ("POST", "/api/sessions/1/approve", None),
    ("POST", "/api/sessions/1/reject", None),
    ("POST", "/api/sessions/1/abort", None),
    ("POST", "/api/registration/poses", None),
    ("DELETE", "/api/registration/poses", None),
];

#[tokio::test]
async fn every_protected_endpoint_needs_a_token_and_viewers_cannot_operate() {
    let dir = tempfile::tempdir().unwrap();
    let router = app(AppState::new(console(dir.path())));
    for (m, uri) in PROTECTED {
        let uri = &uri.replace("{file}", "convergence.png");
        for token in [None, Some("wrong-token")] {
            let (status, v) = call_raw(&router, m, uri, token, None).await;
            assert_eq!(status, StatusCode::UNAUTHORIZED, "{m} {uri} with {token:?}");
            error_message(&v);
        }
    }
    // A session so that per-session endpoints exist.
    call_raw(&router, "POST", "/api/control/take", Some(OPERATOR), None).await;
    let (s, _) = call_raw(
        &router,
        "POST",
        "/api/sessions",
        Some(OPERATOR),
        Some(r#"{"task":"glass"}"#),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED);
    for (m, uri, body) in OPERATOR_ONLY {
        let (status, v) = call_raw(&router, m, uri, Some(VIEWER), body).await;
        assert_eq!(status, StatusCode::FORBIDDEN, "viewer {m} {uri}: {v}");
        assert!(error_message(&v).contains("read-only"));
    }
    // Viewers read, and may trigger the emergency stop.
    let (s, v) = call_raw(&router, "GET", "/api/sessions/1", Some(VIEWER), None).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let (s, _) = call_raw(&router, "POST", "/api/estop", Some(VIEWER), None).await;
    assert_eq!(s, StatusCode::OK);
    let (_, v) = call_raw(&router, "GET", "/api/status", Some(VIEWER), None).await;
    assert_eq!(v["estop_latched"], true);
    // The OpenAPI document needs no token and lists every route.
    let (s, doc) = call_raw(&router, "GET", "/api/openapi.json", None, None).await;
    assert_eq!(s, StatusCode::OK);
    for (_, uri) in PROTECTED {
        let templ = uri
            .replace("/1/trials/1", "/{id}/trials/{trial}")
            .replace("/sessions/1", "/sessions/{id}");
        assert!(
            doc["paths"].get(&templ).is_some(),
            "{templ} missing from the OpenAPI document"
        );
    }
}

#[tokio::test]
async fn only_one_operator_holds_control() {
    let dir = tempfile::tempdir().unwrap();
    let router = app(AppState::new(console(dir.path())));
    let (s, _) = call_raw(
        &router,
        "POST",
        "/api/sessions",
        Some(OPERATOR),
        Some(r#"{"task":"glass"}"#),
    )
    .await;
    assert_eq!(s, StatusCode::CONFLICT, "operating without control is refused");
    assert_eq!(
        call_raw(&router, "POST", "/api/control/take", Some(OPERATOR), None)
            .await
            .0,
        StatusCode::OK
    );
    let (s, v) = call_raw(&router, "POST", "/api/control/take", Some(OPERATOR_2), None).await;
    assert_eq!(s, StatusCode::CONFLICT);
    assert!(error_message(&v).contains("alice holds control"));
    assert_eq!(
        call_raw(
            &router,
            "POST",
            "/api/sessions",
            Some(OPERATOR_2),
            Some(r#"{"task":"glass"}"#)
        )
        .await
        .0,
        StatusCode::CONFLICT
    );
    assert_eq!(
        call_raw(&router, "POST", "/api/control/release", Some(OPERATOR), None)
            .await
            .0,
        StatusCode::OK
    );
    assert_eq!(
        call_raw(&router, "POST", "/api/control/take", Some(OPERATOR_2), None)
            .await
            .0,
        StatusCode::OK
    );
    let (_, v) = call_raw(&router, "GET", "/api/status", Some(VIEWER), None).await;
    assert_eq!(v["control_holder"], "bob");
}

#[tokio::test]
async fn bad_input_gets_clear_4xx_and_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let router = app(AppState::new(console(dir.path())));
    call_raw(&router, "POST", "/api/control/take", Some(OPERATOR), None).await;
    let cases: Vec<(&str, &str, &str, StatusCode, &str)> = vec![
        ("POST", "/api/sessions", "{not json", StatusCode::BAD_REQUEST, ""),
        (
            "POST",
            "/api/sessions",
            r#"{"task": 3}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "task",
        ),
        (
            "POST",
            "/api/sessions",
            r#"{"task": "glass", "gamma": 1.5}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "out of range",
        ),
        (
            "POST",
            "/api/sessions",
            r#"{"task": "glass", "gamma": [0.3, 0.3]}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "one gain or six",
        ),
        (
            "POST",
            "/api/sessions",
            r#"{"task": "glass", "gamma": "high"}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "",
        ),
        (
            "POST",
            "/api/sessions",
            r#"{"task": "glass", "law": "magic"}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "law: unknown variant `magic`, expected `paper` or `secant`",
        ),
        (
            "POST",
            "/api/sessions",
            r#"{"task": "dance"}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "task: must be",
        ),
        (
            "POST",
            "/api/sessions",
            r#"{"task": "glass", "filter_cutoff_hz": 90}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "Nyquist",
        ),
        (
            "POST",
            "/api/sessions",
            r#"{"task": "glass", "colour": "red"}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "colour",
        ),
        (
            "POST",
            "/api/sessions",
            r#"{"task": "custom", "points": [[0, 0.45, -0.22, 1.3, 0.7071068, 0, 0.7071068, 0], [0, 0.45, -0.22, 1.3, 0.7071068, 0, 0.7071068, 0]]}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "time must increase",
        ),
        (
            "POST",
            "/api/sessions",
            r#"{"task": "custom", "points": [[0, 3.0, -0.22, 1.3, 0.7071068, 0, 0.7071068, 0], [3, 3.0, -0.22, 1.3, 0.7071068, 0, 0.7071068, 0]]}"#,
            StatusCode::CREATED,
            "",
        ),
    ];
    for (m, uri, body, expected, needle) in cases {
        let (s, v) = call_raw(&router, m, uri, Some(OPERATOR), Some(body)).await;
        assert_eq!(s, expected, "{body}: {v}");
        if s.is_client_error() {
            assert!(error_message(&v).contains(needle), "{body}: {v}");
        }
    }
    // Session 1 exists now (an unreachable custom path); planning it is refused clearly.
    let (s, v) = call_raw(&router, "POST", "/api/sessions/1/plan", Some(OPERATOR), None).await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{v}");
    assert!(error_message(&v).contains("unreachable"));
    // Unknown ids and malformed ids.
    for uri in [
        "/api/sessions/99",
        "/api/sessions/99/pending",
        "/api/sessions/1/trials/5",
        "/api/nothing",
    ] {
        let (s, v) = call_raw(&router, "GET", uri, Some(OPERATOR), None).await;
        assert_eq!(s, StatusCode::NOT_FOUND, "{uri}: {v}");
        error_message(&v);
    }
    let (s, v) = call_raw(&router, "GET", "/api/sessions/abc", Some(OPERATOR), None).await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{v}");
    // A refused settings patch changes nothing.
    let (s, _) = call_raw(
        &router,
        "PATCH",
        "/api/sessions/1/settings",
        Some(OPERATOR),
        Some(r#"{"gamma": 0.5, "law": "magic"}"#),
    )
    .await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY);
    let (_, v) = call_raw(&router, "GET", "/api/sessions/1", Some(OPERATOR), None).await;
    assert_eq!(v["settings"]["gamma"], json!([0.3, 0.3, 0.3, 0.3, 0.3, 0.3]));
    assert_eq!(v["changes"], json!([]));
    // Approving without a plan.
    let (s, v) = call_raw(&router, "POST", "/api/sessions/1/approve", Some(OPERATOR), None).await;
    assert_eq!(s, StatusCode::CONFLICT);
    assert!(error_message(&v).contains("plan first"));
}

#[tokio::test]
async fn registration_poses_are_captured_between_trials_and_solved_once_they_suffice() {
    let dir = tempfile::tempdir().unwrap();
    let router = app(AppState::new(console(dir.path())));
    // Without control: refused, nothing captured.
    let (s, v) = call_raw(&router, "POST", "/api/registration/poses", Some(OPERATOR), None).await;
    assert_eq!(s, StatusCode::CONFLICT, "{v}");
    call_raw(&router, "POST", "/api/control/take", Some(OPERATOR), None).await;
    // The simulated robot holds at its reference pose: one pose captures.
    let (s, v) = call_raw(&router, "POST", "/api/registration/poses", Some(OPERATOR), None).await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    assert_eq!(v["poses"], 1);
    assert!(v["solution"].is_null());
    assert!(v["unsolved"].as_str().unwrap().contains("at least 3 held poses"), "{v}");
    // The same pose three times turns the tool about no axis: no solution, said why.
    for _ in 0..2 {
        call_raw(&router, "POST", "/api/registration/poses", Some(OPERATOR), None).await;
    }
    let (s, v) = call_raw(&router, "GET", "/api/registration", Some(VIEWER), None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(v["poses"], 3);
    assert!(
        v["unsolved"].as_str().is_some_and(|u| u.contains("too few axes")),
        "{v}"
    );
    // Latched e-stop: no capture.
    call_raw(&router, "POST", "/api/estop", Some(VIEWER), None).await;
    let (s, v) = call_raw(&router, "POST", "/api/registration/poses", Some(OPERATOR), None).await;
    assert_eq!(
        (s, v["error"]["code"].as_str()),
        (StatusCode::CONFLICT, Some("estop_latched"))
    );
    let (s, v) = call_raw(&router, "DELETE", "/api/registration/poses", Some(OPERATOR), None).await;
    assert_eq!((s, v["poses"].as_u64()), (StatusCode::OK, Some(0)));
}

/// The front end's modules are all served, with the type a module needs,
/// and the page loads only what is served.
#[tokio::test]
async fn every_front_end_module_is_served_and_the_dispatch_table_matches_the_events() {
    let dir = tempfile::tempdir().unwrap();
    let router = app(AppState::new(console(dir.path())));
    for (file, content_type, text) in ilc_console::http::web::FILES {
        let req = Request::builder()
            .uri(format!("/web/{file}"))
            .body(Body::empty())
            .unwrap();
        let resp = router.clone().oneshot(req).await.unwrap();
        assert_eq!(resp.status(), StatusCode::OK, "{file}");
        assert_eq!(resp.headers()["content-type"], *content_type, "{file}");
        let body = axum::body::to_bytes(resp.into_body(), 1 << 24).await.unwrap();
        assert_eq!(body.len(), text.len(), "{file}");
        // Every relative import of a module resolves to a served file.
        if file.ends_with(".js") && !file.starts_with("vendor/") {
            let base = std::path::Path::new(file).parent().unwrap();
            for line in text.lines().filter(|l| l.starts_with("import ")) {
                let target = line.split('"').nth(1).unwrap();
                let resolved = normalise(&base.join(target));
                assert!(
                    ilc_console::http::web::FILES.iter().any(|f| f.0 == resolved),
                    "{file} imports {target} ({resolved}), which is not served"
                );
            }
        }
    }
    // Every script and style sheet in web/ is served: none is forgotten.
    let mut on_disk = Vec::new();
    let mut dirs = vec![common::repo().join("web")];
    while let Some(dir) = dirs.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                dirs.push(path);
            } else if path.extension().is_some_and(|e| e == "js" || e == "css") {
                on_disk.push(normalise(path.strip_prefix(common::repo().join("web")).unwrap()));
            }
        }
    }
    for file in &on_disk {
        assert!(
            ilc_console::http::web::FILES.iter().any(|f| f.0 == file),
            "web/{file} is not served"
        );
    }
    let req = Request::builder()
        .uri("/web/js/nothing.js")
        .body(Body::empty())
        .unwrap();
    assert_eq!(
        router.clone().oneshot(req).await.unwrap().status(),
        StatusCode::NOT_FOUND
    );
    let index = std::fs::read_to_string(common::repo().join("web/index.html")).unwrap();
    assert!(index.contains(r#"<script type="module" src="/web/js/main.js">"#));

    let events_js = std::fs::read_to_string(common::repo().join("web/js/events.js")).unwrap();
    // The keys of the object that function `name` returns.
    let keys = |name: &str| {
        let body = &events_js[events_js.find(&format!("function {name}(")).unwrap()..];
        let body = &body[body.find("return {").unwrap()..];
        let body = &body[..body.find("\n  };").unwrap()];
        let mut keys: Vec<&str> = body
            .lines()
            .filter_map(|l| l.strip_prefix("    ")?.split_once(':').map(|(k, _)| k))
            .filter(|k| k.chars().all(|c| c.is_ascii_lowercase() || c == '_'))
            .collect();
        keys.sort();
        keys
    };
    let mut types = ilc_console::events::Event::TYPES.to_vec();
    types.sort();
    assert_eq!(
        keys("dispatchTable"),
        types,
        "web/js/events.js handles exactly the server's event types"
    );
    let mut socket = ilc_console::http::SOCKET_MESSAGES.to_vec();
    socket.sort();
    assert_eq!(
        keys("socketTable"),
        socket,
        "web/js/events.js handles the socket's own messages"
    );
}

fn normalise(p: &std::path::Path) -> String {
    let mut parts: Vec<String> = Vec::new();
    for c in p.components() {
        match c {
            std::path::Component::ParentDir => {
                parts.pop();
            }
            std::path::Component::Normal(s) => parts.push(s.to_string_lossy().into()),
            _ => {}
        }
    }
    parts.join("/")
}

/// Each bound is declared once in Rust; the OpenAPI attributes must write
/// the same number (utoipa takes only literals there), and this holds them
/// to it.
#[test]
fn the_documents_bounds_are_the_servers() {
    use ilc_console::calibration::MAX_CALIBRATION_SESSIONS;
    use ilc_console::config::InputLimits;
    use ilc_console::learning::defaults::MAX_SESSION_TRIALS;
    use ilc_console::session::{MAX_COMPARED, MAX_NOTE_CHARS};
    use ilc_console::sweep::{MAX_SEEDS, MAX_SWEEP_TRIALS, MAX_VALUES};
    let doc: Value = serde_json::from_str(ilc_console::http::openapi::json()).unwrap();
    let field = |schema: &str, name: &str| doc["components"]["schemas"][schema]["properties"][name].clone();
    let n = |v: &Value, key: &str| v[key].as_f64().unwrap_or_else(|| panic!("no {key} in {v}"));
    for schema in ["CreateSession", "SettingsPatch"] {
        for name in ["patience", "max_trials"] {
            assert_eq!(
                n(&field(schema, name), "maximum"),
                MAX_SESSION_TRIALS as f64,
                "{schema}.{name}"
            );
            assert_eq!(n(&field(schema, name), "minimum"), 1.0, "{schema}.{name}");
        }
    }
    let points = field("CreateSession", "points");
    assert_eq!(n(&points, "maxItems"), InputLimits::default().max_task_points as f64);
    assert_eq!(n(&points, "minItems"), 2.0);
    for name in ["gammas", "cutoffs_hz"] {
        assert_eq!(n(&field("SweepRequest", name), "maxItems"), MAX_VALUES as f64, "{name}");
    }
    assert_eq!(n(&field("SweepRequest", "gammas")["items"], "maximum"), 1.0);
    assert_eq!(n(&field("SweepRequest", "gammas")["items"], "exclusiveMinimum"), 0.0);
    assert_eq!(n(&field("SweepRequest", "seeds"), "maximum"), MAX_SEEDS as f64);
    for name in ["max_trials", "patience"] {
        assert_eq!(
            n(&field("SweepRequest", name), "maximum"),
            MAX_SWEEP_TRIALS as f64,
            "{name}"
        );
    }
    assert_eq!(n(&field("NoteRequest", "text"), "maxLength"), MAX_NOTE_CHARS as f64);
    assert_eq!(
        n(&field("CalibrateBody", "sessions"), "maxItems"),
        MAX_CALIBRATION_SESSIONS as f64
    );
    let compared = &doc["paths"]["/api/compare"]["get"]["parameters"][0];
    assert_eq!(compared["name"], "sessions");
    assert_eq!(compared["required"], true);
    assert_eq!(compared["schema"]["uniqueItems"], true);
    assert_eq!(n(&compared["schema"], "maxItems"), MAX_COMPARED as f64);
    assert_eq!(
        n(&compared["schema"]["items"], "maximum"),
        ilc_console::http::MAX_SESSION_ID as f64
    );
}

/// A note's pattern admits what the server keeps and refuses what it refuses.
#[test]
fn the_note_pattern_is_the_servers_rule() {
    let doc: Value = serde_json::from_str(ilc_console::http::openapi::json()).unwrap();
    let pattern = doc["components"]["schemas"]["NoteRequest"]["properties"]["text"]["pattern"]
        .as_str()
        .unwrap()
        .to_string();
    for (text, kept) in [
        ("tool slipped\nat 3 s", true),
        ("\ttabbed", true),
        ("   ", false),
        ("", false),
        ("bell\u{7}", false),
        ("c1\u{84}", false),
        ("ë", true),
    ] {
        assert_eq!(ilc_console::session::note_text(text).is_ok(), kept, "{text:?}");
        assert_eq!(
            regex::Regex::new(&pattern).unwrap().is_match(text),
            kept,
            "{text:?} against {pattern}"
        );
    }
}

#[tokio::test]
async fn the_estop_listener_serves_the_same_routes_to_allowed_origins_only() {
    let dir = tempfile::tempdir().unwrap();
    let router = ilc_console::http::estop::router(AppState::new(console(dir.path())));
    let request = |method: &str, path: &str, token: Option<&str>, origin: Option<&str>| {
        let mut r = Request::builder()
            .method(method)
            .uri(path)
            .header("host", "127.0.0.1:9101");
        if let Some(t) = token {
            r = r.header("authorization", format!("Bearer {t}"));
        }
        if let Some(o) = origin {
            r = r.header("origin", o);
        }
        r.body(Body::empty()).unwrap()
    };
    let page = "http://127.0.0.1:8080";
    // The browser's preflight from the console's page: allowed, cached.
    let r = router
        .clone()
        .oneshot(request("OPTIONS", "/api/estop", None, Some(page)))
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::NO_CONTENT);
    assert_eq!(r.headers()["access-control-allow-origin"], page);
    assert_eq!(r.headers()["access-control-max-age"], "7200");
    assert!(
        r.headers()["access-control-allow-headers"]
            .to_str()
            .unwrap()
            .contains("authorization")
    );
    // A stop from any role, from the page or from a script.
    for origin in [Some(page), None] {
        let r = router
            .clone()
            .oneshot(request("POST", "/api/estop", Some(VIEWER), origin))
            .await
            .unwrap();
        assert_eq!(r.status(), StatusCode::OK);
    }
    // Another site's page: refused before anything happens.
    let r = router
        .clone()
        .oneshot(request("POST", "/api/estop", Some(VIEWER), Some("http://evil.example")))
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::FORBIDDEN);
    // No token: 401; the reset is for operators.
    let r = router
        .clone()
        .oneshot(request("POST", "/api/estop", None, None))
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    let r = router
        .clone()
        .oneshot(request("POST", "/api/estop/reset", Some(VIEWER), None))
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::FORBIDDEN);
    // Nothing else is served here.
    let r = router
        .clone()
        .oneshot(request("GET", "/api/status", Some(VIEWER), None))
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::NOT_FOUND);
}

#[test]
fn the_document_is_what_client_generators_accept() {
    let doc: Value = serde_json::from_str(ilc_console::http::openapi::json()).unwrap();
    let text = doc.to_string();
    assert!(!text.contains("prefixItems"), "no tuples");
    let mut ids = std::collections::BTreeSet::new();
    for (path, item) in doc["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            let id = op["operationId"]
                .as_str()
                .unwrap_or_else(|| panic!("{method} {path} has no id"));
            assert!(ids.insert(id.to_string()), "operation id {id} is used twice");
            let tags = op["tags"]
                .as_array()
                .unwrap_or_else(|| panic!("{method} {path} has no tag"));
            assert_eq!(tags.len(), 1, "{method} {path}");
            for (status, resp) in op["responses"].as_object().unwrap() {
                for (media, content) in resp["content"].as_object().into_iter().flatten() {
                    if media.starts_with("image/") || media == "application/zip" || media == "application/octet-stream"
                    {
                        let mut schema = &content["schema"];
                        if let Some(r) = schema["$ref"].as_str() {
                            schema = doc.pointer(r.trim_start_matches('#')).expect("a $ref that resolves");
                        }
                        assert_eq!(schema["type"], "string", "{method} {path} {status} {media}");
                        assert_eq!(schema["format"], "binary", "{method} {path} {status} {media}");
                    }
                }
            }
        }
    }
    assert!(ids.contains("get_session_report") && ids.contains("get_comparison_report"));
    // Optional bodies are optional, with their schema (no `oneOf [T, null]`).
    let take = &doc["paths"]["/api/control/take"]["post"]["requestBody"];
    assert_eq!(take["required"], false, "{take}");
    assert!(
        take["content"]["application/json"]["schema"]["$ref"].is_string(),
        "{take}"
    );
}

#[tokio::test]
async fn an_optional_body_is_absent_or_an_object() {
    let dir = tempfile::tempdir().unwrap();
    let router = app(AppState::new(console(dir.path())));
    let take = |body: Option<&'static str>| {
        let mut r = Request::builder()
            .method("POST")
            .uri("/api/control/take")
            .header("authorization", format!("Bearer {OPERATOR}"));
        if body.is_some() {
            r = r.header("content-type", "application/json");
        }
        r.body(body.map_or(Body::empty(), Body::from)).unwrap()
    };
    for refused in ["null", "[true, \"why\"]", "[null]", "7"] {
        let r = router.clone().oneshot(take(Some(refused))).await.unwrap();
        assert_eq!(r.status(), StatusCode::UNPROCESSABLE_ENTITY, "{refused}");
    }
    for accepted in [None, Some("{}")] {
        let r = router.clone().oneshot(take(accepted)).await.unwrap();
        assert_eq!(r.status(), StatusCode::OK, "{accepted:?}");
    }
}

//! People who sign in (router tests with `oneshot`): the cookie's flags,
//! CSRF and Origin on writes, roles, the throttle, revocation when the
//! person is removed or changes password, the journal naming the person,
//! and a sign-on proxy's header honoured only from a trusted address.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use crate::common;

use axum::Router;
use axum::body::Body;
use axum::extract::ConnectInfo;
use axum::http::{Request, StatusCode};
use common::server::*;
use ilc_console::access::AccessOptions;
use ilc_console::access::AccountStore;
use ilc_console::access::{ProxyAuth, Role, hash_password};
use ilc_console::http::{AppState, app};
use serde_json::{Value, json};

const ADA_PASSWORD: &str = "ada's long password";
const VIC_PASSWORD: &str = "vic's long password";

fn people(dir: &std::path::Path) -> AccountStore {
    let store = AccountStore::open(dir).unwrap();
    store
        .add_user("ada", Role::Operator, &hash_password(ADA_PASSWORD).unwrap())
        .unwrap();
    store
        .add_user("vic", Role::Viewer, &hash_password(VIC_PASSWORD).unwrap())
        .unwrap();
    store
}

struct Req<'a> {
    method: &'a str,
    uri: &'a str,
    cookie: Option<&'a str>,
    csrf: Option<&'a str>,
    origin: Option<&'a str>,
    peer: &'a str,
    headers: Vec<(&'a str, &'a str)>,
    body: Option<Value>,
}

impl<'a> Req<'a> {
    fn new(method: &'a str, uri: &'a str) -> Req<'a> {
        Req {
            method,
            uri,
            cookie: None,
            csrf: None,
            origin: None,
            peer: "127.0.0.1:50000",
            headers: Vec::new(),
            body: None,
        }
    }
    async fn send(self, router: &Router) -> (StatusCode, axum::http::HeaderMap, Value) {
        let mut r = Request::builder()
            .method(self.method)
            .uri(self.uri)
            .header("host", "console.lab:8443");
        if let Some(c) = self.cookie {
            r = r.header("cookie", c);
        }
        if let Some(c) = self.csrf {
            r = r.header("x-csrf-token", c);
        }
        if let Some(o) = self.origin {
            r = r.header("origin", o);
        }
        for (k, v) in &self.headers {
            r = r.header(*k, *v);
        }
        let mut req = match self.body {
            Some(b) => r
                .header("content-type", "application/json")
                .body(Body::from(b.to_string()))
                .unwrap(),
            None => r.body(Body::empty()).unwrap(),
        };
        let peer: SocketAddr = self.peer.parse().unwrap();
        req.extensions_mut().insert(ConnectInfo(peer));
        send(router, req).await
    }
}

const SAME: &str = "https://console.lab:8443";

/// Signs in; the cookie pair (`name=value`) and the CSRF token.
async fn sign_in(router: &Router, name: &str, password: &str) -> (String, String, axum::http::HeaderMap) {
    let mut r = Req::new("POST", "/api/login");
    r.origin = Some(SAME);
    r.body = Some(json!({"name": name, "password": password}));
    let (status, headers, body) = r.send(router).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    let set = headers["set-cookie"].to_str().unwrap().to_string();
    let pair = set.split(';').next().unwrap().to_string();
    (pair, body["csrf_token"].as_str().unwrap().to_string(), headers)
}

/// A WebSocket ticket for `purpose`, asked with a sign-in's cookie and CSRF token.
async fn ws_ticket(router: &Router, cookie: &str, csrf: &str, purpose: &str) -> String {
    let uri = format!("/api/ws-ticket?for={purpose}");
    let mut r = Req::new("POST", &uri);
    r.cookie = Some(cookie);
    r.csrf = Some(csrf);
    r.origin = Some(SAME);
    let (status, _, t) = r.send(router).await;
    assert_eq!(status, StatusCode::OK, "{t}");
    t["ticket"].as_str().unwrap().to_string()
}

#[tokio::test]
async fn a_person_signs_in_and_writes_only_with_the_csrf_token_from_this_console_s_page() {
    let dir = tempfile::tempdir().unwrap();
    let _store = people(dir.path());
    let console = console(dir.path());
    let plain = app(AppState::new(console.clone()));
    let tls = app(AppState {
        tls: true,
        ..AppState::new(console.clone())
    });

    // The cookie's flags: HttpOnly, SameSite=Strict, Path=/, a lifetime;
    // under TLS also Secure and the __Host- prefix, and HSTS on answers.
    let (_, _, h) = sign_in(&plain, "ada", ADA_PASSWORD).await;
    let set = h["set-cookie"].to_str().unwrap();
    for flag in ["HttpOnly", "SameSite=Strict", "Path=/", "Max-Age=43200"] {
        assert!(set.contains(flag), "{set}");
    }
    assert!(set.starts_with("ilc_session=") && !set.contains("Secure"), "{set}");
    let (cookie, csrf, h) = sign_in(&tls, "ada", ADA_PASSWORD).await;
    let set = h["set-cookie"].to_str().unwrap();
    assert!(
        set.starts_with("__Host-ilc_session=") && set.contains("; Secure"),
        "{set}"
    );
    assert!(h["strict-transport-security"].to_str().unwrap().contains("max-age="));

    // Reading with the cookie alone.
    let mut r = Req::new("GET", "/api/status");
    r.cookie = Some(&cookie);
    let (status, _, body) = r.send(&tls).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert_eq!(body["caller"]["name"], "ada");
    let mut r = Req::new("GET", "/api/me");
    r.cookie = Some(&cookie);
    let (_, _, me) = r.send(&tls).await;
    assert_eq!(
        (me["via"].as_str(), me["csrf_token"].as_str()),
        (Some("sign_in"), Some(csrf.as_str()))
    );

    // A write: refused without the CSRF token, with a wrong one, from a
    // foreign page, and without any Origin; accepted with all of them.
    for (csrf, origin) in [
        (None, Some(SAME)),
        (Some("wrong"), Some(SAME)),
        (Some(csrf.as_str()), Some("https://evil.example")),
        (Some(csrf.as_str()), None),
    ] {
        let mut r = Req::new("POST", "/api/control/take");
        r.cookie = Some(&cookie);
        r.csrf = csrf;
        r.origin = origin;
        let (status, _, body) = r.send(&tls).await;
        assert_eq!(status, StatusCode::FORBIDDEN, "csrf {csrf:?} origin {origin:?}: {body}");
    }
    let mut r = Req::new("POST", "/api/control/take");
    r.cookie = Some(&cookie);
    r.csrf = Some(&csrf);
    r.origin = Some(SAME);
    let (status, _, body) = r.send(&tls).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert_eq!(body["control_holder"], "ada");

    // A viewer may read and press the e-stop, never take control.
    let (vcookie, vcsrf, _) = sign_in(&tls, "vic", VIC_PASSWORD).await;
    let mut r = Req::new("POST", "/api/control/take");
    r.cookie = Some(&vcookie);
    r.csrf = Some(&vcsrf);
    r.origin = Some(SAME);
    let (status, _, _) = r.send(&tls).await;
    assert_eq!(status, StatusCode::FORBIDDEN);

    // Signing out ends it; the cookie is cleared.
    let mut r = Req::new("POST", "/api/logout");
    r.cookie = Some(&cookie);
    r.origin = Some(SAME);
    let (status, h, _) = r.send(&tls).await;
    assert_eq!(status, StatusCode::NO_CONTENT);
    assert!(h["set-cookie"].to_str().unwrap().contains("Max-Age=0"));
    let mut r = Req::new("GET", "/api/status");
    r.cookie = Some(&cookie);
    assert_eq!(r.send(&tls).await.0, StatusCode::UNAUTHORIZED);

    // The journal names the person: the takeover, the sign-ins, the sign-out.
    let has = |kind: &str, actor: &str| {
        console
            .sessions
            .journal_entries(None, 1000)
            .unwrap()
            .iter()
            .any(|e| e.kind == kind && e.actor == actor)
    };
    eventually(Duration::from_secs(5), "the sign-out is journalled", async || {
        has("signed_out", "ada")
    })
    .await;
    assert!(has("control_taken", "ada") && has("signed_in", "ada") && has("signed_in", "vic"));
}

#[tokio::test]
async fn wrong_passwords_are_throttled_with_retry_after_and_journalled() {
    let dir = tempfile::tempdir().unwrap();
    let _store = people(dir.path());
    let console = console(dir.path());
    let router = app(AppState::new(console.clone()));
    let attempt = |password: &'static str, peer: &'static str| {
        let router = router.clone();
        async move {
            let mut r = Req::new("POST", "/api/login");
            r.peer = peer;
            r.body = Some(json!({"name": "ada", "password": password}));
            r.send(&router).await
        }
    };
    // Ada signed in from her own machine before.
    assert_eq!(attempt(ADA_PASSWORD, "10.0.0.10:1").await.0, StatusCode::OK);
    for _ in 0..ilc_console::access::FREE_FAILURES {
        assert_eq!(
            attempt("not the password", "10.0.0.9:1").await.0,
            StatusCode::UNAUTHORIZED
        );
    }
    let (status, headers, body) = attempt("not the password", "10.0.0.9:1").await;
    assert_eq!(status, StatusCode::TOO_MANY_REQUESTS, "{body}");
    assert_eq!(headers["retry-after"], "1");
    // While the wait lasts even the right password is refused from there…
    let (status, headers, _) = attempt(ADA_PASSWORD, "10.0.0.9:2").await;
    assert_eq!(status, StatusCode::TOO_MANY_REQUESTS);
    let wait: u64 = headers["retry-after"].to_str().unwrap().parse().unwrap();
    assert!((1..=2).contains(&wait), "{wait}");
    // …and from a fresh address (rotating gains a guesser nothing), but not
    // from where ada signed in before: a guesser cannot lock her out.
    assert_eq!(
        attempt(ADA_PASSWORD, "10.0.0.11:1").await.0,
        StatusCode::TOO_MANY_REQUESTS
    );
    assert_eq!(attempt(ADA_PASSWORD, "10.0.0.10:2").await.0, StatusCode::OK);
    // An unknown name is refused like a wrong password (here a password
    // typed one field too early).
    let mut r = Req::new("POST", "/api/login");
    r.body = Some(json!({"name": "Tr0ub4dor3", "password": "whatever it is"}));
    assert_eq!(r.send(&router).await.0, StatusCode::UNAUTHORIZED);
    // Bad input is a 422 naming the field, and not a failure.
    let mut r = Req::new("POST", "/api/login");
    r.body = Some(json!({"name": "a b", "password": "x"}));
    let (status, _, body) = r.send(&router).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        body["error"]["message"].as_str().unwrap().starts_with("name:"),
        "{body}"
    );
    let failed = || {
        console
            .sessions
            .journal_entries(None, 1000)
            .unwrap()
            .into_iter()
            .filter(|e| e.kind == "sign_in_failed")
            .collect::<Vec<_>>()
    };
    let expected = ilc_console::access::FREE_FAILURES as usize + 2;
    eventually(Duration::from_secs(5), "the failures are journalled", async || {
        failed().len() >= expected
    })
    .await;
    let failed = failed();
    assert_eq!(failed.len(), expected, "{failed:?}");
    let unknown = failed
        .iter()
        .find(|e| e.detail["reason"] == "no such user")
        .expect("the unknown name's failure");
    assert_eq!(unknown.actor, "unknown");
    assert_eq!(
        unknown.detail["name_sha256"].as_str().map(str::len),
        Some(12),
        "{unknown:?}"
    );
    let everything = serde_json::to_string(&console.sessions.journal_entries(None, 10_000).unwrap()).unwrap();
    assert!(
        !everything.to_lowercase().contains("tr0ub4dor3"),
        "a name nobody has is never kept in clear"
    );
    assert!(failed.iter().any(|e| e.detail["address"] == "10.0.0.9"));
}

#[tokio::test]
async fn guessing_behind_a_shared_address_does_not_lock_out_who_signs_in_there_even_after_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let _store = people(dir.path());
    let attempt = |router: Router, name: &'static str, password: &'static str| async move {
        let mut r = Req::new("POST", "/api/login");
        r.peer = "192.0.2.1:4000";
        r.body = Some(json!({"name": name, "password": password}));
        r.send(&router).await.0
    };
    {
        let console = console(dir.path());
        let router = app(AppState::new(console.clone()));
        assert_eq!(attempt(router, "ada", ADA_PASSWORD).await, StatusCode::OK);
        tokio::task::spawn_blocking(move || console.shutdown(Duration::from_secs(5)))
            .await
            .unwrap();
    }
    // Another console on the same folder: what the journal says is known.
    let console = console(dir.path());
    let router = app(AppState::new(console.clone()));
    for name in ["root", "admin", "ops", "lab", "test", "guest", "pi", "x"] {
        attempt(router.clone(), name, "guess").await;
    }
    assert_eq!(
        attempt(router.clone(), "vic", VIC_PASSWORD).await,
        StatusCode::TOO_MANY_REQUESTS,
        "vic never signed in from there: the address's wait holds"
    );
    assert_eq!(
        attempt(router.clone(), "ada", ADA_PASSWORD).await,
        StatusCode::OK,
        "ada signed in from there before the restart"
    );
}

/// Waits until `probe` says yes, or fails after `deadline`.
async fn eventually(deadline: Duration, what: &str, mut probe: impl AsyncFnMut() -> bool) {
    let start = Instant::now();
    while !probe().await {
        assert!(start.elapsed() < deadline, "{what} within {deadline:?}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test]
async fn a_removed_person_or_a_new_password_ends_the_sign_ins_and_script_tokens_come_and_go() {
    let dir = tempfile::tempdir().unwrap();
    let store = people(dir.path());
    let console = console(dir.path());
    let router = app(AppState::new(console.clone()));
    let (ada, _, _) = sign_in(&router, "ada", ADA_PASSWORD).await;
    let (vic, _, _) = sign_in(&router, "vic", VIC_PASSWORD).await;
    let status_with = |cookie: String| {
        let router = router.clone();
        async move {
            let mut r = Req::new("GET", "/api/status");
            r.cookie = Some(&cookie);
            r.send(&router).await.0
        }
    };
    assert_eq!(status_with(ada.clone()).await, StatusCode::OK);
    // Vic watches over the console's WebSocket and Foxglove's (tickets from the sign-in).
    let base = spawn(console.clone()).await;
    let (_, vcsrf) = {
        let mut r = Req::new("GET", "/api/me");
        r.cookie = Some(&vic);
        let (_, _, me) = r.send(&router).await;
        ((), me["csrf_token"].as_str().unwrap().to_string())
    };
    let ticket = |purpose: &'static str| ws_ticket(&router, &vic, &vcsrf, purpose);
    let ws_url = base.replace("http://", "ws://");
    let (mut events, _) =
        tokio_tungstenite::connect_async(format!("{ws_url}/api/ws?ticket={}", ticket("events").await))
            .await
            .unwrap();
    // A Foxglove ticket opens Foxglove only.
    let fox_ticket = ticket("foxglove").await;
    assert!(
        tokio_tungstenite::connect_async(format!("{ws_url}/api/ws?ticket={fox_ticket}"))
            .await
            .is_err(),
        "a Foxglove ticket does not open /api/ws"
    );
    let mut req = tokio_tungstenite::tungstenite::client::IntoClientRequest::into_client_request(format!(
        "{ws_url}/foxglove?ticket={}",
        ticket("foxglove").await
    ))
    .unwrap();
    req.headers_mut()
        .insert("sec-websocket-protocol", "foxglove.websocket.v1".parse().unwrap());
    let (mut fox, _) = tokio_tungstenite::connect_async(req).await.unwrap();
    // Another process (`ilc-console user passwd`, `user remove`) changes the database.
    store
        .set_password("ada", &hash_password("a brand new password").unwrap())
        .unwrap();
    store.remove_user("vic").unwrap();
    eventually(Duration::from_secs(5), "ada's sign-in ends", async || {
        status_with(ada.clone()).await == StatusCode::UNAUTHORIZED
    })
    .await;
    eventually(Duration::from_secs(5), "vic's sign-in ends", async || {
        status_with(vic.clone()).await == StatusCode::UNAUTHORIZED
    })
    .await;
    sign_in(&router, "ada", "a brand new password").await;
    // Vic's open sockets close too.
    for (what, socket) in [("events", &mut events), ("foxglove", &mut fox)] {
        let closed = tokio::time::timeout(Duration::from_secs(5), async {
            while let Some(Ok(m)) = futures_util::StreamExt::next(socket).await {
                if m.is_close() {
                    return true;
                }
            }
            true
        })
        .await;
        assert_eq!(closed, Ok(true), "{what} closes within 5 s of vic's removal");
    }
    // Each closed connection is journalled: who watched, how, from when to when.
    let watched = |via: &str| {
        console.sessions.journal_entries(None, 1000).unwrap().iter().any(|e| {
            e.kind == "watched"
                && e.actor == "vic"
                && e.detail["via"] == via
                && e.detail["from_unix_s"].as_f64() <= e.detail["to_unix_s"].as_f64()
        })
    };
    eventually(Duration::from_secs(5), "vic's watching is journalled", async || {
        watched("console") && watched("Foxglove")
    })
    .await;

    // A token for a script: valid once the console has read it, gone when revoked.
    let token = store.add_token("nightly", Role::Viewer).unwrap();
    let (mut status, mut body) = (StatusCode::UNAUTHORIZED, Value::Null);
    eventually(Duration::from_secs(5), "the new token is accepted", async || {
        (status, body) = call(&router, "GET", "/api/status", Some(&token), None).await;
        status == StatusCode::OK
    })
    .await;
    assert_eq!(body["caller"]["name"], "nightly");
    store.remove_token("nightly").unwrap();
    eventually(Duration::from_secs(5), "the revoked token is refused", async || {
        call(&router, "GET", "/api/status", Some(&token), None).await.0 == StatusCode::UNAUTHORIZED
    })
    .await;
}

/// Whether `socket` is closed by the server within `deadline` (a close
/// frame or the end of the stream); `Some(code)` of its close frame.
async fn closed_within<S>(socket: &mut S, deadline: Duration) -> Option<Option<u16>>
where
    S: futures_util::Stream<
            Item = Result<tokio_tungstenite::tungstenite::Message, tokio_tungstenite::tungstenite::Error>,
        > + Unpin,
{
    tokio::time::timeout(deadline, async {
        while let Some(Ok(m)) = futures_util::StreamExt::next(socket).await {
            if let tokio_tungstenite::tungstenite::Message::Close(frame) = m {
                return frame.map(|f| u16::from(f.code));
            }
        }
        None
    })
    .await
    .ok()
}

#[tokio::test]
async fn a_socket_ends_with_its_own_credential_and_pings_count_against_foxglove_s_frame_limit() {
    let dir = tempfile::tempdir().unwrap();
    let store = people(dir.path());
    let console = console(dir.path());
    let router = app(AppState::new(console.clone()));
    let base = spawn(console.clone()).await;
    let ws_url = base.replace("http://", "ws://");
    let open_with_token = |token: String| {
        let ws_url = ws_url.clone();
        async move {
            let mut req = tokio_tungstenite::tungstenite::client::IntoClientRequest::into_client_request(format!(
                "{ws_url}/api/ws"
            ))
            .unwrap();
            req.headers_mut()
                .insert("authorization", format!("Bearer {token}").parse().unwrap());
            tokio_tungstenite::connect_async(req).await.unwrap().0
        }
    };
    // A token removed and made again under the same name and role is
    // another token: the old one's socket ends, the new one's stays.
    let old = store.add_token("nightly", Role::Viewer).unwrap();
    eventually(Duration::from_secs(5), "the token is known", async || {
        call(&router, "GET", "/api/status", Some(&old), None).await.0 == StatusCode::OK
    })
    .await;
    let mut old_socket = open_with_token(old.clone()).await;
    store.remove_token("nightly").unwrap();
    let new = store.add_token("nightly", Role::Viewer).unwrap();
    eventually(Duration::from_secs(5), "the new token is known", async || {
        call(&router, "GET", "/api/status", Some(&new), None).await.0 == StatusCode::OK
    })
    .await;
    let mut new_socket = open_with_token(new.clone()).await;
    assert!(
        closed_within(&mut old_socket, Duration::from_secs(5)).await.is_some(),
        "the old token's socket closes"
    );
    assert!(
        closed_within(&mut new_socket, Duration::from_millis(2500))
            .await
            .is_none(),
        "the new token's socket stays open"
    );

    // A socket opened from a sign-in ends when that sign-in does.
    let (vic, vcsrf, _) = sign_in(&router, "vic", VIC_PASSWORD).await;
    let ticket = |purpose: &'static str| ws_ticket(&router, &vic, &vcsrf, purpose);
    let fox = |ticket: String| {
        let ws_url = ws_url.clone();
        async move {
            let mut req = tokio_tungstenite::tungstenite::client::IntoClientRequest::into_client_request(format!(
                "{ws_url}/foxglove?ticket={ticket}"
            ))
            .unwrap();
            req.headers_mut()
                .insert("sec-websocket-protocol", "foxglove.websocket.v1".parse().unwrap());
            tokio_tungstenite::connect_async(req).await.unwrap().0
        }
    };
    let (mut events, _) =
        tokio_tungstenite::connect_async(format!("{ws_url}/api/ws?ticket={}", ticket("events").await))
            .await
            .unwrap();
    let mut pinger = fox(ticket("foxglove").await).await;
    // Pings are frames: 60 in a second close Foxglove's socket (policy).
    for _ in 0..60 {
        futures_util::SinkExt::send(
            &mut pinger,
            tokio_tungstenite::tungstenite::Message::Ping(vec![1u8].into()),
        )
        .await
        .unwrap();
    }
    assert_eq!(
        closed_within(&mut pinger, Duration::from_secs(5)).await,
        Some(Some(1008)),
        "60 pings in a second close the socket with 1008"
    );
    let mut r = Req::new("POST", "/api/logout");
    r.cookie = Some(&vic);
    r.csrf = Some(&vcsrf);
    r.origin = Some(SAME);
    let (status, _, body) = r.send(&router).await;
    assert!(status.is_success(), "{status} {body}");
    assert!(
        closed_within(&mut events, Duration::from_secs(5)).await.is_some(),
        "the signed-out person's socket closes"
    );
}

#[tokio::test]
async fn the_proxy_s_user_header_counts_only_from_a_trusted_address() {
    let dir = tempfile::tempdir().unwrap();
    let mut options = options(dir.path());
    options.access = AccessOptions {
        proxy: ProxyAuth {
            trusted_proxies: vec!["127.0.0.1".parse().unwrap()],
            users: [("grace".to_string(), Role::Operator)].into(),
            groups: [("lab-watchers".to_string(), Role::Viewer)].into(),
            ..ProxyAuth::default()
        },
        ..AccessOptions::default()
    };
    let console = ilc_console::console::Console::new(options, sim_hardware(ilc_console::clock::Pacing::Fast)).unwrap();
    let router = app(AppState::new(console));
    let as_user =
        |peer: &'static str, user: &'static str, groups: &'static str, write: bool, origin: Option<&'static str>| {
            let router = router.clone();
            async move {
                let mut r = Req::new(
                    if write { "POST" } else { "GET" },
                    if write { "/api/control/take" } else { "/api/status" },
                );
                r.peer = peer;
                r.origin = origin;
                r.headers = vec![("x-forwarded-user", user), ("x-forwarded-groups", groups)];
                r.send(&router).await
            }
        };
    let (status, _, body) = as_user("127.0.0.1:4180", "grace", "", false, None).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert_eq!(body["caller"], json!({"name": "grace", "role": "operator"}));
    let (_, _, body) = as_user("127.0.0.1:4180", "hal", "staff,lab-watchers", false, None).await;
    assert_eq!(body["caller"], json!({"name": "hal", "role": "viewer"}));
    // From anywhere else the header means nothing.
    assert_eq!(
        as_user("10.0.0.5:4180", "grace", "", false, None).await.0,
        StatusCode::UNAUTHORIZED
    );
    // A user the mapping does not know is refused.
    assert_eq!(
        as_user("127.0.0.1:4180", "mallory", "x", false, None).await.0,
        StatusCode::FORBIDDEN
    );
    // A write through the proxy must come from this console's page.
    assert_eq!(
        as_user("127.0.0.1:4180", "grace", "", true, None).await.0,
        StatusCode::FORBIDDEN
    );
    let (status, _, body) = as_user("127.0.0.1:4180", "grace", "", true, Some(SAME)).await;
    assert_eq!(status, StatusCode::OK, "{body}");
}

#[tokio::test]
async fn behind_a_loopback_proxy_the_shared_secret_is_required_and_ranges_are_trusted() {
    let dir = tempfile::tempdir().unwrap();
    let mut options = options(dir.path());
    options.access = AccessOptions {
        proxy: ProxyAuth {
            trusted_proxies: vec!["127.0.0.1".parse().unwrap(), "10.0.0.0/8".parse().unwrap()],
            secret: Some(b"proxy-secret-0123456789".to_vec()),
            users: [("grace".to_string(), Role::Operator)].into(),
            ..ProxyAuth::default()
        },
        ..AccessOptions::default()
    };
    let console = ilc_console::console::Console::new(options, sim_hardware(ilc_console::clock::Pacing::Fast)).unwrap();
    let router = app(AppState::new(console));
    let as_grace = |peer: &'static str, secret: Option<&'static str>| {
        let router = router.clone();
        async move {
            let mut r = Req::new("GET", "/api/status");
            r.peer = peer;
            r.headers = vec![("x-forwarded-user", "grace")];
            if let Some(s) = secret {
                r.headers.push(("x-ilc-proxy-secret", s));
            }
            r.send(&router).await
        }
    };
    // Any local process can claim a user, but not without the secret.
    let (status, _, body) = as_grace("127.0.0.1:4180", None).await;
    assert_eq!(status, StatusCode::FORBIDDEN, "{body}");
    assert!(
        body["error"]["message"]
            .as_str()
            .unwrap()
            .contains("X-ILC-Proxy-Secret"),
        "{body}"
    );
    assert_eq!(
        as_grace("127.0.0.1:4180", Some("proxy-secret-012345678")).await.0,
        StatusCode::FORBIDDEN
    );
    let (status, _, body) = as_grace("127.0.0.1:4180", Some("proxy-secret-0123456789")).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert_eq!(body["caller"]["name"], "grace");
    // A range: anywhere in 10/8, nowhere else.
    assert_eq!(
        as_grace("10.20.30.40:4180", Some("proxy-secret-0123456789")).await.0,
        StatusCode::OK
    );
    assert_eq!(
        as_grace("11.0.0.1:4180", Some("proxy-secret-0123456789")).await.0,
        StatusCode::UNAUTHORIZED
    );
}

/// One HTTP/1.1 request over a Unix socket: the status and the JSON body.
fn over_unix_socket(path: &std::path::Path, request: &str) -> (u16, Value) {
    use std::io::{Read, Write};
    let mut s = std::os::unix::net::UnixStream::connect(path).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    s.write_all(request.as_bytes()).unwrap();
    let mut out = Vec::new();
    s.read_to_end(&mut out).unwrap();
    let text = String::from_utf8_lossy(&out);
    let status = text.split(' ').nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    let body = text.split("\r\n\r\n").nth(1).unwrap_or("");
    (status, serde_json::from_str(body).unwrap_or(Value::String(body.into())))
}

#[test]
fn a_sign_on_proxy_on_the_unix_socket_is_trusted_and_nobody_on_tcp_is() {
    let dir = tempfile::tempdir().unwrap();
    let (data, socket) = (dir.path().join("data"), dir.path().join("console.sock"));
    let urdf = common::repo().join("assets/humanoid/humanoid.urdf");
    let text = std::fs::read_to_string(common::repo().join("config/humanoid.toml"))
        .unwrap()
        .replace("../assets/humanoid/humanoid.urdf", urdf.to_str().unwrap());
    let config = common::write_temp(
        dir.path(),
        "proxied.toml",
        &format!(
            "{text}\n[server]\nunix_socket = {:?}\n[server.auth.users]\ngrace = \"operator\"\n",
            socket.to_str().unwrap()
        ),
    );
    let mut command = common::console_cli();
    command
        .args(["serve", "--bind", "127.0.0.1:0", "--config"])
        .arg(&config)
        .arg("--data-dir")
        .arg(&data)
        .env("ILC_OPERATOR_TOKEN", "unix-socket-operator-token")
        .env("RUST_LOG", "error");
    let served = common::process::serve(command);
    let deadline = Instant::now() + Duration::from_secs(10);
    while !socket.exists() {
        assert!(Instant::now() < deadline, "the Unix socket appears");
        std::thread::sleep(Duration::from_millis(20));
    }
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(&socket).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o660, "only the owner and group may connect");
    let request = |user: &str| {
        format!("GET /api/status HTTP/1.1\r\nHost: localhost\r\nX-Forwarded-User: {user}\r\nConnection: close\r\n\r\n")
    };
    let (status, body) = over_unix_socket(&socket, &request("grace"));
    assert_eq!(status, 200, "{body}");
    assert_eq!(body["caller"]["name"], "grace", "{body}");
    assert_eq!(body["caller"]["role"], "operator", "{body}");
    // A user the mapping does not know is refused, on the socket too.
    assert_eq!(over_unix_socket(&socket, &request("mallory")).0, 403);
    // The same header over TCP from this host is nobody's word.
    let tcp = served.base.trim_start_matches("http://").to_string();
    let mut s = std::net::TcpStream::connect(&tcp).unwrap();
    {
        use std::io::{Read, Write};
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        s.write_all(request("grace").as_bytes()).unwrap();
        let mut out = String::new();
        let _ = s.read_to_string(&mut out);
        assert!(out.starts_with("HTTP/1.1 401"), "{out}");
    }
}

//! The e-stop's own listener: `POST /api/estop` and `POST /api/estop/reset`
//! served by a thread with a current-thread runtime of its own, so that no
//! handler, download, plot, WebSocket or journal work on the main runtime
//! can delay a stop. Same routes, same handlers and tokens as the main
//! listener (which serves them too); the browser sends every stop to both.
//!
//! The console's page comes from the main listener, so a stop sent here is
//! cross-origin: this listener answers the CORS preflight for the allowed
//! origins only (`[server] allowed_origins`, by default the console's own
//! host), and the preflight is cached for two hours so that a stop costs
//! one request.

use axum::Router;
use axum::extract::{Request, State};
use axum::http::{HeaderValue, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::routing::post;

use super::{AppState, routes};

/// How long a browser may cache the preflight (s).
const PREFLIGHT_MAX_AGE_S: &str = "7200";

/// The router this listener serves.
pub fn router(state: AppState) -> Router {
    let state = AppState {
        estop_listener: true,
        ..state
    };
    Router::new()
        .route("/api/estop", post(routes::control::estop).options(preflight))
        .route(
            "/api/estop/reset",
            post(routes::control::reset_estop).options(preflight),
        )
        // Audited as on the main listener (the e-stop entry itself is the
        // console's, once per latch).
        .layer(axum::middleware::from_fn_with_state(state.clone(), super::audit))
        .layer(axum::middleware::from_fn_with_state(state.clone(), cors))
        .layer(axum::middleware::from_fn_with_state(state.clone(), hsts))
        .layer(axum::middleware::from_fn(super::host_from_authority))
        .with_state(state)
}

async fn preflight() -> StatusCode {
    StatusCode::NO_CONTENT
}

/// Cross-origin requests only from the allowed origins; the answer names
/// the origin it allows. A request without `Origin` (curl, a script) passes.
async fn cors(State(s): State<AppState>, req: Request, next: Next) -> Response {
    let origin = req
        .headers()
        .get(header::ORIGIN)
        .and_then(|o| o.to_str().ok())
        .map(str::to_owned);
    let Some(origin) = origin else {
        return next.run(req).await;
    };
    // The main listener's host: this one's host with the main port unknown
    // here, so the origin's host (without port) must be this request's host.
    let host = req
        .headers()
        .get(header::HOST)
        .and_then(|h| h.to_str().ok())
        .unwrap_or("");
    // The console's page comes from the same host, another port.
    if !s.console.access.origin_allowed_any_port(&origin, host) {
        return (StatusCode::FORBIDDEN, "origin not allowed").into_response();
    }
    let is_preflight = req.method() == Method::OPTIONS;
    let mut resp = if is_preflight {
        preflight().await.into_response()
    } else {
        next.run(req).await
    };
    let h = resp.headers_mut();
    if let Ok(v) = HeaderValue::from_str(&origin) {
        h.insert(header::ACCESS_CONTROL_ALLOW_ORIGIN, v);
    }
    h.insert(header::VARY, HeaderValue::from_static("origin"));
    h.insert(header::ACCESS_CONTROL_ALLOW_METHODS, HeaderValue::from_static("POST"));
    h.insert(
        header::ACCESS_CONTROL_ALLOW_HEADERS,
        HeaderValue::from_static("authorization, content-type, x-csrf-token"),
    );
    // A signed-in page sends its cookie (same host, another port).
    h.insert(
        header::ACCESS_CONTROL_ALLOW_CREDENTIALS,
        HeaderValue::from_static("true"),
    );
    h.insert(
        header::ACCESS_CONTROL_MAX_AGE,
        HeaderValue::from_static(PREFLIGHT_MAX_AGE_S),
    );
    resp
}

/// HSTS on this listener's answers too, under TLS.
async fn hsts(State(s): State<AppState>, req: Request, next: Next) -> Response {
    let mut resp = next.run(req).await;
    if s.tls {
        resp.headers_mut()
            .insert(header::STRICT_TRANSPORT_SECURITY, HeaderValue::from_static(super::HSTS));
    }
    resp
}

/// Serves `listener` on a thread of its own ("estop-http") with a
/// current-thread runtime, over TLS when `tls` is given (the main
/// listener's certificate, reloaded with it), holding at most `conns`'
/// cap of connections (its own share of the open-file limit); the thread
/// ends when the process does.
pub fn spawn(
    listener: std::net::TcpListener,
    state: AppState,
    tls: Option<axum_server::tls_rustls::RustlsConfig>,
    conns: std::sync::Arc<crate::listeners::Connections>,
    limits: crate::listeners::ConnectionLimits,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    listener.set_nonblocking(true)?;
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    std::thread::Builder::new().name("estop-http".into()).spawn(move || {
        above_ordinary_threads();
        runtime.block_on(async move {
            let handle = axum_server::Handle::new();
            let served = crate::listeners::serve(listener, tls, conns, limits, handle, router(state)).await;
            if let Err(e) = served {
                tracing::error!("the e-stop listener stopped: {e}");
            }
        })
    })
}

/// SCHED_FIFO priority of this listener's thread: above every ordinary
/// thread (a flood's own work on the main runtime, other processes), far
/// below the control thread (80) and interrupt threads (50), so a stop is
/// read at once even on a busy machine. Where real-time scheduling is not
/// permitted the thread stays ordinary (logged once).
pub const ESTOP_THREAD_PRIORITY: i32 = 10;

fn above_ordinary_threads() {
    let got = crate::control::enter_realtime(&crate::control::RealtimeRequest {
        enabled: true,
        priority: ESTOP_THREAD_PRIORITY,
        lock_memory: false,
    });
    if let Some(why) = got.fallback_reason {
        tracing::info!("the e-stop listener runs at ordinary priority ({why})");
    }
}

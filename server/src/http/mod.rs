//! The HTTP adapter: REST + WebSocket over the [`Console`].
//!
//! `app(state)` builds the router; `main` only wires the listener, tracing
//! and shutdown. Every error leaves as one JSON shape with the right status.

mod bodies;
mod downloads;
mod error;
pub mod estop;
mod extract;
mod foxglove;
pub mod openapi;
mod responses;
mod routes;
mod slots;
pub mod web;
mod ws;

use std::sync::Arc;

use axum::Router;
use axum::routing::get;
use utoipa::OpenApi as _;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub use error::ApiError;
pub use extract::FromUnixSocket;
pub use routes::MAX_SESSION_ID;
pub use ws::SOCKET_MESSAGES;

/// The bounds on WebSocket connections.
pub mod ws_limits {
    pub use super::ws::{MAX_SOCKETS, MAX_SOCKETS_PER_CALLER};
}

use crate::console::Console;

/// The page may run only its own script and style, from this origin, and
/// may not be framed; responses that set their own policy (the report)
/// keep it.
const CSP: &str = "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'";

/// `Strict-Transport-Security` under TLS (both listeners): a year.
pub(super) const HSTS: &str = "max-age=31536000";

/// Every authenticated write (anything but GET/HEAD/OPTIONS) goes to the
/// journal's audit log: who, what, when, and the status it got.
pub(super) async fn audit(
    axum::extract::State(state): axum::extract::State<AppState>,
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> axum::response::Response {
    use axum::http::Method;
    let write = !matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS);
    let who = write
        .then(|| extract::identify(&state, req.headers(), req.method(), req.extensions()).ok())
        .flatten()
        .map(|(p, _)| p);
    let (method, path) = (req.method().to_string(), req.uri().path().to_string());
    let route = req
        .extensions()
        .get::<axum::extract::MatchedPath>()
        .map(|m| m.as_str().to_string());
    let resp = next.run(req).await;
    if let Some(who) = who {
        state
            .console
            .access
            .audit(&who, &method, &path, route.as_deref(), resp.status().as_u16());
    }
    resp
}

/// HTTP/2 names the host in the `:authority` pseudo-header, not `Host`:
/// it is copied into `Host` so every origin check reads one place.
pub(super) async fn host_from_authority(
    mut req: axum::extract::Request,
    next: axum::middleware::Next,
) -> axum::response::Response {
    use axum::http::{HeaderValue, header};
    if !req.headers().contains_key(header::HOST)
        && let Some(v) = req
            .uri()
            .authority()
            .and_then(|a| HeaderValue::from_str(a.as_str()).ok())
    {
        req.headers_mut().insert(header::HOST, v);
    }
    next.run(req).await
}

async fn security_headers(
    axum::extract::State(state): axum::extract::State<AppState>,
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> axum::response::Response {
    use axum::http::{HeaderValue, header};
    // The page may also reach the e-stop's own listener: this host, its port.
    let estop_source = match (
        state.estop_port,
        req.headers().get(header::HOST).and_then(|h| h.to_str().ok()),
    ) {
        (Some(port), Some(host)) => {
            let name = crate::access::host_name(host);
            let scheme = if state.tls { "https" } else { "http" };
            name.chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '[' | ']' | ':'))
                .then(|| format!("{scheme}://{name}:{port}"))
        }
        _ => None,
    };
    let mut resp = next.run(req).await;
    let h = resp.headers_mut();
    if !h.contains_key(header::CONTENT_SECURITY_POLICY) {
        let csp = match estop_source {
            Some(source) => {
                HeaderValue::from_str(&CSP.replace("connect-src 'self'", &format!("connect-src 'self' {source}")))
                    .unwrap_or(HeaderValue::from_static(CSP))
            }
            None => HeaderValue::from_static(CSP),
        };
        h.insert(header::CONTENT_SECURITY_POLICY, csp);
    }
    h.insert(header::X_CONTENT_TYPE_OPTIONS, HeaderValue::from_static("nosniff"));
    h.insert(header::REFERRER_POLICY, HeaderValue::from_static("no-referrer"));
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    if state.tls {
        // Browsers that saw the console over HTTPS never try plain HTTP again.
        h.insert(header::STRICT_TRANSPORT_SECURITY, HeaderValue::from_static(HSTS));
    }
    resp
}

/// A client that asks for `application/octet-stream` alone (what generated
/// clients read files as) gets a PNG or ZIP under that type; the bytes are
/// the same. The document lists both types for those routes.
async fn octet_stream_when_asked(
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> axum::response::Response {
    use axum::http::{HeaderValue, header};
    let wants_octets = req
        .headers()
        .get(header::ACCEPT)
        .and_then(|a| a.to_str().ok())
        .is_some_and(|a| a.trim() == "application/octet-stream");
    let mut resp = next.run(req).await;
    if wants_octets
        && resp
            .headers()
            .get(header::CONTENT_TYPE)
            .is_some_and(|t| t == "image/png" || t == "application/zip")
    {
        resp.headers_mut().insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/octet-stream"),
        );
    }
    resp
}

/// Request bodies above this are refused (413): 100 000 task rows of eight
/// numbers as JSON fit in about 16 MB.
pub const MAX_BODY_BYTES: usize = 16 * 1024 * 1024;

/// Shared state of all handlers.
#[derive(Clone)]
pub struct AppState {
    pub console: Arc<Console>,
    /// The e-stop's own listener (`estop.rs`), when one serves: the UI
    /// sends its stops there as well as to the main listener.
    pub estop_port: Option<u16>,
    /// Served over HTTPS: HSTS, `Secure` cookies, `https://` sources.
    pub tls: bool,
    /// This router is the e-stop's listener (the page is on another port).
    pub estop_listener: bool,
    /// The listeners' connection counters, where `serve` runs them.
    pub listeners: Option<Arc<Listeners>>,
}

/// What `/api/status` tells of the listeners (`connections`).
#[derive(Clone)]
pub struct Listeners {
    pub open_files: crate::listeners::OpenFiles,
    pub each: Vec<Arc<crate::listeners::Connections>>,
}

impl AppState {
    pub fn new(console: Arc<Console>) -> AppState {
        AppState {
            console,
            estop_port: None,
            tls: false,
            estop_listener: false,
            listeners: None,
        }
    }

    /// The sign-in cookie's name.
    pub fn cookie_name(&self) -> &'static str {
        if self.tls {
            extract::SECURE_SESSION_COOKIE
        } else {
            extract::SESSION_COOKIE
        }
    }
}

/// Every documented route, each declared once: its method and path come
/// from its `#[utoipa::path]`, and so does its part of the OpenAPI document.
/// Handlers that share a path go in one `routes!`.
fn api() -> OpenApiRouter<AppState> {
    OpenApiRouter::with_openapi(openapi::ApiDoc::openapi())
        .routes(routes!(web::index))
        .routes(routes!(openapi::document))
        .routes(routes!(routes::status::status))
        .routes(routes!(routes::status::robot))
        .routes(routes!(routes::status::tasks))
        .routes(routes!(routes::control::take_control))
        .routes(routes!(routes::control::release_control))
        .routes(routes!(routes::control::estop))
        .routes(routes!(routes::control::reset_estop))
        .routes(routes!(
            routes::sessions::list_sessions,
            routes::sessions::create_session
        ))
        .routes(routes!(routes::sessions::get_session))
        .routes(routes!(routes::sessions::update_settings))
        .routes(routes!(routes::trials::plan))
        .routes(routes!(routes::trials::pending))
        .routes(routes!(routes::trials::approve))
        .routes(routes!(routes::trials::reject))
        .routes(routes!(routes::trials::abort))
        .routes(routes!(routes::trials::trials))
        .routes(routes!(routes::trial_data::trial_json))
        .routes(routes!(routes::trial_data::trial_csv))
        .routes(routes!(routes::trial_data::trial_mcap))
        .routes(routes!(routes::plots::plot_png))
        .routes(routes!(routes::reports::report_html))
        .routes(routes!(routes::reports::bundle_zip))
        .routes(routes!(routes::journal::journal))
        .routes(routes!(routes::status::restore_failures))
        .routes(routes!(routes::registration::registration))
        .routes(routes!(
            routes::registration::capture_registration_pose,
            routes::registration::clear_registration
        ))
        .routes(routes!(routes::sessions::session_floor))
        .routes(routes!(routes::sessions::add_note))
        .routes(routes!(routes::models::models, routes::models::calibrate))
        .routes(routes!(routes::models::set_active_model))
        .routes(routes!(routes::models::model_report))
        .routes(routes!(routes::compare::compare))
        .routes(routes!(routes::compare::convergence_png))
        .routes(routes!(routes::compare::report_html))
        .routes(routes!(routes::sweeps::start_sweep))
        .routes(routes!(routes::sweeps::sweep, routes::sweeps::cancel_sweep))
        .routes(routes!(routes::access::ws_ticket))
        .routes(routes!(routes::access::sign_in))
        .routes(routes!(routes::access::sign_out))
        .routes(routes!(routes::access::me))
        .routes(routes!(ws::upgrade))
        .routes(routes!(foxglove::upgrade))
}

/// The OpenAPI document of [`api`].
pub(crate) fn document() -> utoipa::openapi::OpenApi {
    api().split_for_parts().1
}

/// The console's whole HTTP surface.
pub fn app(state: AppState) -> Router {
    let (router, _) = api().split_for_parts();
    router
        // axum's wildcard is no OpenAPI path syntax: this one route is
        // documented by `web::file`'s annotation through `ApiDoc`.
        .route("/web/{*file}", get(web::file))
        .fallback(routes::not_found)
        // The largest body any route takes: a custom task at its row limit.
        .layer(axum::extract::DefaultBodyLimit::max(MAX_BODY_BYTES))
        .layer(axum::middleware::from_fn_with_state(state.clone(), audit))
        .layer(axum::middleware::from_fn(octet_stream_when_asked))
        .layer(axum::middleware::from_fn_with_state(state.clone(), security_headers))
        .layer(axum::middleware::from_fn(host_from_authority))
        .layer(tower_http::trace::TraceLayer::new_for_http())
        .with_state(state)
}

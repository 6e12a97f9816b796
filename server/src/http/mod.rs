//! The HTTP adapter: REST + WebSocket over the [`Console`].
//!
//! `app(state)` builds the router; `main` only wires the listener, tracing
//! and shutdown. Every error leaves as one JSON shape with the right status.

mod bodies;
mod compare;
mod error;
mod extract;
pub mod openapi;
mod routes;
mod tuning;
pub mod web;
mod ws;

use std::sync::Arc;

use axum::Router;
use axum::routing::{get, patch, post, put};

pub use error::ApiError;
pub use ws::SOCKET_MESSAGES;

use crate::console::Console;

/// The page may run only its own script and style, from this origin, and
/// may not be framed; responses that set their own policy (the report)
/// keep it.
const CSP: &str = "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'";

/// Every authenticated write (anything but GET/HEAD/OPTIONS) goes to the
/// journal's audit log: who, what, when, and the status it got.
async fn audit(
    axum::extract::State(state): axum::extract::State<AppState>,
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> axum::response::Response {
    use axum::http::Method;
    let write = !matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS);
    let who = write
        .then(|| {
            req.headers()
                .get("authorization")
                .and_then(|v| v.to_str().ok())
                .and_then(|v| v.strip_prefix("Bearer "))
                .and_then(|t| state.console.authenticate(t.trim()))
        })
        .flatten();
    let (method, path) = (req.method().to_string(), req.uri().path().to_string());
    let resp = next.run(req).await;
    if let Some(who) = who {
        state.console.audit(&who, &method, &path, resp.status().as_u16());
    }
    resp
}

async fn security_headers(req: axum::extract::Request, next: axum::middleware::Next) -> axum::response::Response {
    use axum::http::{HeaderValue, header};
    let mut resp = next.run(req).await;
    let h = resp.headers_mut();
    if !h.contains_key(header::CONTENT_SECURITY_POLICY) {
        h.insert(header::CONTENT_SECURITY_POLICY, HeaderValue::from_static(CSP));
    }
    h.insert(header::X_CONTENT_TYPE_OPTIONS, HeaderValue::from_static("nosniff"));
    h.insert(header::REFERRER_POLICY, HeaderValue::from_static("no-referrer"));
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    resp
}

/// Request bodies above this are refused (413): 100 000 task rows of eight
/// numbers as JSON fit in about 16 MB.
pub const MAX_BODY_BYTES: usize = 16 * 1024 * 1024;

/// Shared state of all handlers.
#[derive(Clone)]
pub struct AppState {
    pub console: Arc<Console>,
}

/// The console's whole HTTP surface.
pub fn app(state: AppState) -> Router {
    Router::new()
        .route("/", get(web::index))
        .route("/web/{*file}", get(web::file))
        .route("/api/openapi.json", get(openapi::document))
        .route("/api/status", get(routes::status))
        .route("/api/robot", get(routes::robot))
        .route("/api/tasks", get(routes::tasks))
        .route("/api/control/take", post(routes::take_control))
        .route("/api/control/release", post(routes::release_control))
        .route("/api/estop", post(routes::estop))
        .route("/api/estop/reset", post(routes::reset_estop))
        .route("/api/sessions", get(routes::list_sessions).post(routes::create_session))
        .route("/api/sessions/{id}", get(routes::get_session))
        .route("/api/sessions/{id}/settings", patch(routes::update_settings))
        .route("/api/sessions/{id}/plan", post(routes::plan))
        .route("/api/sessions/{id}/pending", get(routes::pending))
        .route("/api/sessions/{id}/approve", post(routes::approve))
        .route("/api/sessions/{id}/reject", post(routes::reject))
        .route("/api/sessions/{id}/abort", post(routes::abort))
        .route("/api/sessions/{id}/trials", get(routes::trials))
        .route("/api/sessions/{id}/trials/{trial}", get(routes::trial_json))
        .route("/api/sessions/{id}/trials/{trial}/data.csv", get(routes::trial_csv))
        .route(
            "/api/sessions/{id}/trials/{trial}/recording.mcap",
            get(routes::trial_mcap),
        )
        .route("/api/sessions/{id}/plots/{file}", get(routes::plot_png))
        .route("/api/sessions/{id}/report.html", get(routes::report_html))
        .route("/api/sessions/{id}/bundle.zip", get(routes::bundle_zip))
        .route("/api/journal", get(routes::journal))
        .route("/api/restore-failures", get(routes::restore_failures))
        .route("/api/registration", get(routes::registration))
        .route(
            "/api/registration/poses",
            post(routes::capture_registration_pose).delete(routes::clear_registration),
        )
        .route("/api/sessions/{id}/floor", get(tuning::session_floor))
        .route("/api/sessions/{id}/notes", post(tuning::add_note))
        .route("/api/models", get(tuning::models).post(tuning::calibrate))
        .route("/api/models/active", put(tuning::set_active_model))
        .route("/api/models/{id}/report.html", get(tuning::model_report))
        .route("/api/compare", get(compare::compare))
        .route("/api/compare/convergence.png", get(compare::convergence_png))
        .route("/api/compare/report.html", get(compare::report_html))
        .route("/api/sweeps", post(tuning::start_sweep))
        .route("/api/sweeps/current", get(tuning::sweep).delete(tuning::cancel_sweep))
        .route("/api/ws-ticket", post(routes::ws_ticket))
        .route("/api/ws", get(ws::upgrade))
        .fallback(routes::not_found)
        // The largest body any route takes: a custom task at its row limit.
        .layer(axum::extract::DefaultBodyLimit::max(MAX_BODY_BYTES))
        .layer(axum::middleware::from_fn_with_state(state.clone(), audit))
        .layer(axum::middleware::from_fn(security_headers))
        .layer(tower_http::trace::TraceLayer::new_for_http())
        .with_state(state)
}

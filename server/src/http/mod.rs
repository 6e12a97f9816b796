//! The HTTP adapter: REST + WebSocket over the [`Console`].
//!
//! `app(state)` builds the router; `main` only wires the listener, tracing
//! and shutdown. Every error leaves as one JSON shape with the right status.

mod error;
mod extract;
mod openapi;
mod routes;
mod web;
mod ws;

use std::sync::Arc;

use axum::Router;
use axum::routing::{get, patch, post};

pub use error::ApiError;

use crate::console::Console;

/// Shared state of all handlers.
#[derive(Clone)]
pub struct AppState {
    pub console: Arc<Console>,
}

/// The console's whole HTTP surface.
pub fn app(state: AppState) -> Router {
    Router::new()
        .route("/", get(web::index))
        .route("/app.js", get(web::app_js))
        .route("/style.css", get(web::style))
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
        .route("/api/ws", get(ws::upgrade))
        .fallback(routes::not_found)
        .layer(tower_http::trace::TraceLayer::new_for_http())
        .with_state(state)
}

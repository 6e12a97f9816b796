//! The OpenAPI 3.1 document, generated from the handlers' annotations and
//! the request and response types they really use (utoipa), so it cannot
//! drift from the server. Bounds on every field are in it.

use std::sync::OnceLock;

use axum::http::header;
use axum::response::IntoResponse;
use utoipa::OpenApi;
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};

use super::{compare, routes, tuning, web, ws};

#[derive(OpenApi)]
#[openapi(
    info(
        title = "ILC Console",
        description = "Operator console for task-space iterative learning control. Every route but the page, its files and this document needs `Authorization: Bearer <token>`; operators act, viewers read and may press the e-stop. Every refusal is `{\"error\": {\"code\", \"message\"}}` with a 4xx naming the field and the bound.",
    ),
    paths(
        web::index, web::file, document,
        routes::status, routes::robot, routes::tasks,
        routes::take_control, routes::release_control, routes::estop, routes::reset_estop,
        routes::list_sessions, routes::create_session, routes::get_session, routes::update_settings,
        routes::plan, routes::pending, routes::approve, routes::reject, routes::abort,
        routes::trials, routes::trial_json, routes::trial_csv, routes::trial_mcap,
        routes::plot_png, routes::report_html, routes::bundle_zip,
        routes::journal, routes::restore_failures, routes::ws_ticket, ws::upgrade,
        routes::registration, routes::capture_registration_pose, routes::clear_registration,
        tuning::models, tuning::calibrate, tuning::set_active_model, tuning::model_report,
        tuning::sweep, tuning::start_sweep, tuning::cancel_sweep, tuning::session_floor, tuning::add_note,
        compare::compare, compare::convergence_png, compare::report_html,
    ),
    components(schemas(routes::PlotFile, web::WebFile, crate::journal::EntryKind)),
    modifiers(&Bearer)
)]
pub struct ApiDoc;

/// Adds the bearer scheme the routes name.
struct Bearer;

impl utoipa::Modify for Bearer {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
    }
}

/// The document as served (built once).
pub fn json() -> &'static str {
    static DOC: OnceLock<String> = OnceLock::new();
    DOC.get_or_init(|| ApiDoc::openapi().to_pretty_json().expect("the document serialises"))
}

#[utoipa::path(get, path = "/api/openapi.json", summary = "This document",
    responses((status = 200, description = "the OpenAPI 3.1 document", body = Object)))]
pub async fn document() -> impl IntoResponse {
    ([(header::CONTENT_TYPE, "application/json")], json())
}

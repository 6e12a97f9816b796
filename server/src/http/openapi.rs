//! The OpenAPI 3.1 document, generated from the handlers' annotations and
//! the request and response types they really use (utoipa), so it cannot
//! drift from the server. Bounds on every field are in it.

use std::sync::OnceLock;

use axum::http::header;
use axum::response::IntoResponse;
use utoipa::OpenApi;
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};

use super::{routes, web};

#[derive(OpenApi)]
#[openapi(
    info(
        title = "ILC Console",
        description = "Operator console for task-space iterative learning control. Every route but the page, its files and this document needs `Authorization: Bearer <token>`; operators act, viewers read and may press the e-stop. Every refusal is `{\"error\": {\"code\", \"message\"}}` with a 4xx naming the field and the bound.",
    ),
    // Every other route is declared once, in `http::api`.
    paths(web::file),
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
    DOC.get_or_init(|| super::document().to_pretty_json().expect("the document serialises"))
}

#[utoipa::path(get, path = "/api/openapi.json", summary = "This document",
    responses((status = 200, description = "the OpenAPI 3.1 document", body = Object)))]
pub async fn document() -> impl IntoResponse {
    ([(header::CONTENT_TYPE, "application/json")], json())
}

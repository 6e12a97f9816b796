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
    components(schemas(routes::plots::PlotFile, web::WebFile, crate::journal::EntryKind)),
    modifiers(&Bearer),
    // Every route needs the bearer token unless it says otherwise
    // (`security(())`: the page, its files, this document, signing in).
    security(("bearer" = []))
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
    DOC.get_or_init(|| {
        let mut doc = serde_json::to_value(super::document()).expect("the document serialises");
        optional_bodies(&mut doc);
        serde_json::to_string_pretty(&doc).expect("the document serialises")
    })
}

/// An optional request body is written `required: false` with its schema,
/// not as a required `oneOf [schema, null]` (utoipa's form for `Option<T>`):
/// generated clients then send no body when none is given. The server
/// takes no body as the defaults and refuses `null` and other non-objects.
fn optional_bodies(doc: &mut serde_json::Value) {
    let Some(paths) = doc.get_mut("paths").and_then(|p| p.as_object_mut()) else {
        return;
    };
    for body in paths
        .values_mut()
        .filter_map(|item| item.as_object_mut())
        .flat_map(|item| item.values_mut())
        .filter_map(|op| op.get_mut("requestBody"))
    {
        let mut optional = false;
        if let Some(content) = body.get_mut("content").and_then(|c| c.as_object_mut()) {
            for media in content.values_mut() {
                let Some(one_of) = media.pointer("/schema/oneOf").and_then(|o| o.as_array()) else {
                    continue;
                };
                let null = serde_json::json!({"type": "null"});
                if one_of.len() == 2 && one_of.contains(&null) {
                    let schema = one_of.iter().find(|s| **s != null).cloned().expect("two entries");
                    media["schema"] = schema;
                    optional = true;
                }
            }
        }
        if optional {
            body["required"] = serde_json::Value::Bool(false);
        }
    }
}

#[utoipa::path(get, path = "/api/openapi.json", operation_id = "get_openapi_document", tag = "console", summary = "This document",
    responses((status = 200, description = "the OpenAPI 3.1 document", body = Object)),
    security(()))]
pub async fn document() -> impl IntoResponse {
    ([(header::CONTENT_TYPE, "application/json")], json())
}

//! The browser console: static files compiled into the binary, so the
//! server needs nothing next to it and a newcomer runs no build step. The
//! front end is ES modules (`web/js/`), three.js vendored under
//! `web/vendor/three/`.

use axum::extract::Path;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};

use super::bodies::ErrorBody;
use super::error::ApiError;

const INDEX: &str = include_str!("../../../web/index.html");

/// One file of `web/`, compiled in.
macro_rules! web_file {
    ($path:literal, $content_type:expr) => {
        ($path, $content_type, include_str!(concat!("../../../web/", $path)))
    };
}

/// Every file under `/web/`: (path, content type, text).
pub const FILES: &[(&str, &str, &str)] = &[
    web_file!("style.css", CSS),
    web_file!("js/main.js", JS),
    web_file!("js/api.js", JS),
    web_file!("js/events.js", JS),
    web_file!("js/ui.js", JS),
    web_file!("js/draw.js", JS),
    web_file!("js/views/compare.js", JS),
    web_file!("js/views/live.js", JS),
    web_file!("js/views/preview.js", JS),
    web_file!("js/views/robot3d.js", JS),
    web_file!("js/views/session.js", JS),
    web_file!("js/views/tuning.js", JS),
    web_file!("vendor/three/three.module.js", JS),
    web_file!("vendor/three/three.core.js", JS),
];
const JS: &str = "text/javascript; charset=utf-8";
const CSS: &str = "text/css; charset=utf-8";

#[utoipa::path(get, path = "/", operation_id = "get_console_page", tag = "console", summary = "The browser console",
    responses((status = 200, description = "the page", body = String, content_type = "text/html")),
    security(()))]
pub async fn index() -> impl IntoResponse {
    (
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        INDEX,
    )
}

/// The `{file}` of the static route, for the document: the list cannot drift.
pub struct WebFile;

impl utoipa::PartialSchema for WebFile {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{ObjectBuilder, Type};
        ObjectBuilder::new()
            .schema_type(Type::String)
            .enum_values(Some(FILES.iter().map(|f| f.0)))
            .into()
    }
}

impl utoipa::ToSchema for WebFile {}

#[utoipa::path(get, path = "/web/{file}", operation_id = "get_console_file", tag = "console", summary = "The console's scripts, style sheet and vendored three.js",
    params(("file" = WebFile, Path, description = "a file of the front end")),
    responses(
        (status = 200, description = "the file: a script or the style sheet", content((String = "text/javascript"), (String = "text/css"))),
        (status = 404, description = "no such file", body = ErrorBody)
    ),
    security(()))]
pub async fn file(Path(file): Path<String>) -> Response {
    match FILES.iter().find(|f| f.0 == file) {
        Some((_, content_type, text)) => (
            [
                (header::CONTENT_TYPE, *content_type),
                (header::CACHE_CONTROL, "no-cache"),
            ],
            *text,
        )
            .into_response(),
        None => ApiError::new(
            StatusCode::NOT_FOUND,
            "not_found",
            format!("no file `{file}` under /web/"),
        )
        .into_response(),
    }
}

//! The browser console: static files compiled into the binary, so the
//! server needs nothing next to it and a newcomer runs no build step.

use axum::http::header;
use axum::response::IntoResponse;

const INDEX: &str = include_str!("../../../web/index.html");
const APP: &str = include_str!("../../../web/app.js");
const STYLE: &str = include_str!("../../../web/style.css");

#[utoipa::path(get, path = "/", summary = "The browser console",
    responses((status = 200, description = "the page", body = String, content_type = "text/html")))]
pub async fn index() -> impl IntoResponse {
    (
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        INDEX,
    )
}
#[utoipa::path(get, path = "/app.js", summary = "The console's script",
    responses((status = 200, description = "the script", body = String, content_type = "text/javascript")))]
pub async fn app_js() -> impl IntoResponse {
    (
        [
            (header::CONTENT_TYPE, "text/javascript; charset=utf-8"),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        APP,
    )
}
#[utoipa::path(get, path = "/style.css", summary = "The console's style sheet",
    responses((status = 200, description = "the style sheet", body = String, content_type = "text/css")))]
pub async fn style() -> impl IntoResponse {
    (
        [
            (header::CONTENT_TYPE, "text/css; charset=utf-8"),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        STYLE,
    )
}

//! Extractors whose failures use the API's error shape.

use axum::extract::rejection::{JsonRejection, PathRejection};
use axum::extract::{FromRequest, FromRequestParts, Path, Request};
use axum::http::HeaderMap;
use axum::http::request::Parts;
use serde::de::DeserializeOwned;

use super::AppState;
use super::error::ApiError;
use crate::access::Principal;

/// The authenticated caller of a REST route: `Authorization: Bearer <token>`
/// only (a token in a URL ends up in logs and browser histories).
pub struct Caller(pub Principal);

fn bearer(parts: &Parts) -> Option<String> {
    parts
        .headers
        .get("authorization")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(|t| t.trim().to_string())
}

fn query_param(parts: &Parts, name: &str) -> Option<String> {
    parts.uri.query()?.split('&').find_map(|kv| {
        let (k, v) = kv.split_once('=')?;
        (k == name).then(|| v.to_string())
    })
}

impl FromRequestParts<AppState> for Caller {
    type Rejection = ApiError;
    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, Self::Rejection> {
        let token = bearer(parts).ok_or_else(ApiError::unauthorized)?;
        state
            .console
            .authenticate(&token)
            .map(Caller)
            .ok_or_else(ApiError::unauthorized)
    }
}

/// A page from another origin may not open the console's WebSocket with the
/// user's credentials: when a browser sends `Origin`, the console must allow
/// it (see `Access::origin_allowed`).
fn origin_allowed(headers: &HeaderMap, state: &AppState) -> bool {
    let Some(origin) = headers.get("origin").and_then(|v| v.to_str().ok()) else {
        return true; // not a browser
    };
    let host = headers.get("host").and_then(|v| v.to_str().ok()).unwrap_or("");
    state.console.origin_allowed(origin, host)
}

/// The caller of the WebSocket upgrade: the bearer header, a single-use
/// `?ticket=` from `POST /api/ws-ticket` (what the browser uses), or
/// `?token=` for clients that can do neither.
pub struct WsCaller(pub Principal);

impl FromRequestParts<AppState> for WsCaller {
    type Rejection = ApiError;
    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, Self::Rejection> {
        // Before any ticket is redeemed: a refused page never spends one.
        if !origin_allowed(&parts.headers, state) {
            return Err(ApiError::new(
                axum::http::StatusCode::FORBIDDEN,
                "forbidden",
                "the WebSocket's Origin is not this console",
            ));
        }
        if let Some(ticket) = query_param(parts, "ticket") {
            return state.console.redeem_ticket(&ticket).map(WsCaller).ok_or_else(|| {
                ApiError::new(
                    axum::http::StatusCode::UNAUTHORIZED,
                    "unauthorized",
                    "the ticket is unknown, spent or expired",
                )
            });
        }
        let token = bearer(parts)
            .or_else(|| query_param(parts, "token"))
            .ok_or_else(ApiError::unauthorized)?;
        state
            .console
            .authenticate(&token)
            .map(WsCaller)
            .ok_or_else(ApiError::unauthorized)
    }
}

/// JSON body; malformed JSON and wrong types are 400/422 with a message.
pub struct Body<T>(pub T);

impl<T: DeserializeOwned> FromRequest<AppState> for Body<T> {
    type Rejection = ApiError;
    async fn from_request(req: Request, state: &AppState) -> Result<Self, Self::Rejection> {
        match axum::Json::<T>::from_request(req, state).await {
            Ok(axum::Json(v)) => Ok(Body(v)),
            Err(JsonRejection::JsonDataError(e)) => Err(ApiError::new(
                axum::http::StatusCode::UNPROCESSABLE_ENTITY,
                "invalid",
                e.body_text(),
            )),
            Err(JsonRejection::MissingJsonContentType(_)) => Err(ApiError::new(
                axum::http::StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "unsupported_media_type",
                "send the body as application/json",
            )),
            Err(e) => Err(rejected(e.status(), e.body_text())),
        }
    }
}

/// A body the extractor refused: too large (413, naming the bound) or malformed (400).
fn rejected(status: axum::http::StatusCode, text: String) -> ApiError {
    if status == axum::http::StatusCode::PAYLOAD_TOO_LARGE {
        ApiError::new(
            status,
            "payload_too_large",
            format!("request body: at most {} bytes", super::MAX_BODY_BYTES),
        )
    } else {
        ApiError::bad_request(text)
    }
}

/// An optional JSON body: no body means `T::default()`. A body, when sent,
/// must be the documented object (`null` is refused like any other
/// non-object: the document says the body is optional, not nullable).
pub struct OptionalBody<T>(pub T);

impl<T: DeserializeOwned + Default> FromRequest<AppState> for OptionalBody<T> {
    type Rejection = ApiError;
    async fn from_request(req: Request, state: &AppState) -> Result<Self, Self::Rejection> {
        let bytes = axum::body::Bytes::from_request(req, state)
            .await
            .map_err(|e| rejected(e.status(), e.body_text()))?;
        // No body: the defaults.
        if bytes.trim_ascii().is_empty() {
            return Ok(OptionalBody(T::default()));
        }
        // An object and nothing else (serde would take an array as a
        // struct's fields in order).
        if !bytes.trim_ascii().starts_with(b"{") {
            return Err(ApiError::new(
                axum::http::StatusCode::UNPROCESSABLE_ENTITY,
                "invalid",
                "request body: a JSON object, or no body at all for the defaults",
            ));
        }
        serde_json::from_slice(&bytes).map(OptionalBody).map_err(|e| {
            ApiError::new(
                axum::http::StatusCode::UNPROCESSABLE_ENTITY,
                "invalid",
                format!("request body: {e}"),
            )
        })
    }
}

/// Path parameters; a malformed id is a 400 with a message.
pub struct Params<T>(pub T);

impl<T: DeserializeOwned + Send> FromRequestParts<AppState> for Params<T> {
    type Rejection = ApiError;
    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, Self::Rejection> {
        match Path::<T>::from_request_parts(parts, state).await {
            Ok(Path(v)) => Ok(Params(v)),
            Err(PathRejection::FailedToDeserializePathParams(e)) => {
                Err(ApiError::bad_request(format!("bad path parameter: {}", e.body_text())))
            }
            Err(e) => Err(ApiError::bad_request(e.body_text())),
        }
    }
}

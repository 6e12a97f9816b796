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
/// (a token in a URL ends up in logs and browser histories), a sign-on
/// proxy's header from a trusted address, or the sign-in cookie (whose
/// writes also carry `X-CSRF-Token` and this console's `Origin`).
pub struct Caller(pub Principal);

/// The sign-in cookie: `__Host-` under TLS (no other host or plain page
/// can set or shadow it).
pub const SESSION_COOKIE: &str = "ilc_session";
pub const SECURE_SESSION_COOKIE: &str = "__Host-ilc_session";
/// The header a cookie-authenticated write carries its CSRF token in.
pub const CSRF_HEADER: &str = "x-csrf-token";

fn bearer(parts: &Parts) -> Option<String> {
    bearer_of(&parts.headers).map(str::to_string)
}

fn bearer_of(headers: &HeaderMap) -> Option<&str> {
    headers
        .get("authorization")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::trim)
}

/// The value of cookie `name`, if the request carries it.
pub fn cookie<'h>(headers: &'h HeaderMap, name: &str) -> Option<&'h str> {
    headers
        .get_all(axum::http::header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .find_map(|kv| {
            let (k, v) = kv.trim().split_once('=')?;
            (k == name).then_some(v)
        })
}

/// The TCP peer's address (absent in router tests without one).
pub fn peer(extensions: &axum::http::Extensions) -> Option<std::net::IpAddr> {
    extensions
        .get::<axum::extract::ConnectInfo<std::net::SocketAddr>>()
        .map(|c| c.0.ip())
}

/// Whether a request's `Origin`, when it has one, is this console.
fn same_origin(headers: &HeaderMap, state: &AppState) -> Option<bool> {
    let origin = headers.get("origin").and_then(|v| v.to_str().ok())?;
    let host = headers.get("host").and_then(|v| v.to_str().ok()).unwrap_or("");
    Some(if state.estop_listener {
        state.console.access.origin_allowed_any_port(origin, host)
    } else {
        state.console.access.origin_allowed(origin, host)
    })
}

/// A request that came in on the console's Unix socket (a request
/// extension its listener adds): the sign-on proxy's, by file permissions.
#[derive(Debug, Clone, Copy)]
pub struct FromUnixSocket;

/// Who sent a request, by any of the ways the console accepts.
pub fn identify(
    state: &AppState,
    headers: &HeaderMap,
    method: &axum::http::Method,
    extensions: &axum::http::Extensions,
) -> Result<(Principal, crate::access::Credential), ApiError> {
    use axum::http::Method;
    let credentials = crate::access::Credentials {
        bearer: bearer_of(headers),
        cookie: cookie(headers, state.cookie_name()),
        csrf: headers.get(CSRF_HEADER).and_then(|v| v.to_str().ok()),
        write: !matches!(*method, Method::GET | Method::HEAD | Method::OPTIONS),
        same_origin: same_origin(headers, state),
        peer: peer(extensions),
        unix_socket: extensions.get::<FromUnixSocket>().is_some(),
    };
    let identified = state
        .console
        .access
        .identify(&credentials, |name| {
            // A header sent twice (a client's own beside the proxy's) names nobody.
            let mut values = headers.get_all(name).iter();
            let first = values.next()?;
            if values.next().is_some() {
                return Some(String::new());
            }
            first.to_str().ok().map(str::to_string)
        })
        .map_err(ApiError::from)?;
    // Shedding at the connection cap spares a connection that proved who
    // is on it.
    if let Some(conn) = extensions.get::<crate::listeners::Conn>() {
        conn.authenticated();
    }
    Ok(identified)
}

impl FromRequestParts<AppState> for Caller {
    type Rejection = ApiError;
    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, Self::Rejection> {
        identify(state, &parts.headers, &parts.method, &parts.extensions).map(|(p, _)| Caller(p))
    }
}

/// A caller who holds control: what a route that changes what the robot
/// will do needs. A viewer gets 403, an operator without control 409 (the
/// routes list both: `OperatorsOnly`, `Conflict`). The console checks again
/// when it acts, since control may change hands in between.
pub struct Holder(pub Principal);

impl FromRequestParts<AppState> for Holder {
    type Rejection = ApiError;
    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, Self::Rejection> {
        let Caller(p) = Caller::from_request_parts(parts, state).await?;
        state.console.access.require(&p)?;
        Ok(Holder(p))
    }
}

/// An operator, holding control or not (notes, taking control). A viewer
/// gets 403 (the routes list `OperatorsOnly`).
pub struct Operator(pub Principal);

impl FromRequestParts<AppState> for Operator {
    type Rejection = ApiError;
    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, Self::Rejection> {
        let Caller(p) = Caller::from_request_parts(parts, state).await?;
        state.console.access.require_operator(&p)?;
        Ok(Operator(p))
    }
}

/// The client of a request, for the sign-in throttle: the TCP peer, or
/// behind a trusted proxy the address it forwards.
pub struct Peer(pub Option<std::net::IpAddr>);

impl FromRequestParts<AppState> for Peer {
    type Rejection = std::convert::Infallible;
    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, Self::Rejection> {
        let forwarded: Vec<&str> = parts
            .headers
            .get_all("x-forwarded-for")
            .iter()
            .filter_map(|v| v.to_str().ok())
            .collect();
        let unix_socket = parts.extensions.get::<FromUnixSocket>().is_some();
        Ok(Peer(state.console.access.client_address(
            peer(&parts.extensions),
            unix_socket,
            &forwarded,
        )))
    }
}

/// Whether the request's `Origin`, when it has one, is this console (a
/// page elsewhere may not sign anyone in or out).
pub fn origin_or_none_allowed(headers: &HeaderMap, state: &AppState) -> bool {
    same_origin(headers, state) != Some(false)
}

fn query_param(parts: &Parts, name: &str) -> Option<String> {
    parts.uri.query()?.split('&').find_map(|kv| {
        let (k, v) = kv.split_once('=')?;
        (k == name).then(|| v.to_string())
    })
}

/// A page from another origin may not open the console's WebSocket with the
/// user's credentials: when a browser sends `Origin`, the console must allow
/// it (see `Access::origin_allowed`).
fn origin_allowed(headers: &HeaderMap, state: &AppState) -> bool {
    let Some(origin) = headers.get("origin").and_then(|v| v.to_str().ok()) else {
        return true; // not a browser
    };
    let host = headers.get("host").and_then(|v| v.to_str().ok()).unwrap_or("");
    state.console.access.origin_allowed(origin, host)
}

/// The caller of the WebSocket upgrade: the bearer header, a single-use
/// `?ticket=` from `POST /api/ws-ticket` (what the browser uses), or
/// `?token=` for clients that can do neither.
pub struct WsCaller(pub Principal, pub crate::access::Credential);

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
            return state
                .console
                .access
                .redeem_ticket(&ticket, crate::access::TicketPurpose::Events)
                .map(|(p, c)| WsCaller(p, c))
                .ok_or_else(|| {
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
            .access
            .authenticate(&token)
            .map(|(p, c)| WsCaller(p, c))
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

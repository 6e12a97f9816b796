//! Signing in and out with a name and password: `POST /api/login` sets an
//! HttpOnly, SameSite=Strict cookie (`Secure` under TLS) and returns the
//! CSRF token the page sends back on writes; `POST /api/logout` ends it;
//! `GET /api/me` says who the caller is (and, for a sign-in, its CSRF
//! token again, for a page that reloaded).
//! `POST /api/ws-ticket` hands out the single-use tickets a WebSocket opens with.

use super::ApiResult;
use super::blocking;
use crate::access::{MAX_NAME_CHARS, MAX_PASSWORD_CHARS, Principal, Via, valid_name};
use crate::http::AppState;
use crate::http::bodies::TicketBody;
use crate::http::error::ApiError;
use crate::http::extract::{Body, Peer, cookie, identify, origin_or_none_allowed};
use crate::http::responses::{Malformed, Unauthorized};
use axum::Json;
use axum::extract::State;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// `POST /api/login`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SignInBody {
    /// The user's name (`ilc-console user add`).
    #[schema(min_length = 1, max_length = 64, pattern = r"^[A-Za-z0-9][A-Za-z0-9._@-]*$")]
    pub name: String,
    #[schema(min_length = 1, max_length = 1024)]
    pub password: String,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct SignedInBody {
    pub user: Principal,
    /// Send it as `X-CSRF-Token` with every write made with the cookie.
    pub csrf_token: String,
    /// The sign-in ends after this long without a request…
    pub idle_timeout_s: u64,
    /// …and this long after sign-in in any case.
    pub max_age_s: u64,
}

/// `GET /api/me`.
#[derive(Debug, Serialize, ToSchema)]
pub struct MeBody {
    pub user: Principal,
    /// `token`, `sign_in` or `proxy`.
    pub via: String,
    /// The sign-in's CSRF token (signed in with a password only).
    pub csrf_token: Option<String>,
}

fn foreign_origin() -> ApiError {
    ApiError::new(
        StatusCode::FORBIDDEN,
        "forbidden",
        "Origin: signing in or out must come from this console's page",
    )
}

/// The `Set-Cookie` of a sign-in (or, with `max_age_s` 0, of its end).
fn session_cookie(state: &AppState, value: &str, max_age_s: u64) -> HeaderValue {
    let secure = if state.tls { "; Secure" } else { "" };
    let text = format!(
        "{}={value}; Path=/; HttpOnly; SameSite=Strict; Max-Age={max_age_s}{secure}",
        state.cookie_name()
    );
    HeaderValue::from_str(&text).unwrap_or(HeaderValue::from_static(""))
}

/// Sign in; the journal records each success and failure.
#[utoipa::path(
    post,
    path = "/api/login", operation_id = "sign_in", tag = "access",
    summary = "Sign in",
    description = "Checks a name and password (argon2id). Sets the sign-in cookie (HttpOnly, SameSite=Strict, Secure under HTTPS) and returns the CSRF token that writes made with the cookie must send as `X-CSRF-Token`. Failed sign-ins are journalled and throttled per name and per client address: after 5 failures each further one doubles the wait (1 s up to 15 min), answered 429 with `Retry-After`.",
    request_body = SignInBody,
    responses(
        (status = 200, description = "signed in", body = SignedInBody),
        (status = 401, description = "wrong name or password", body = crate::http::bodies::ErrorBody),
        (status = 403, description = "the request came from another site's page", body = crate::http::bodies::ErrorBody),
        (status = 415, description = "the body is not application/json", body = crate::http::bodies::ErrorBody),
        (status = 422, description = "a field out of bounds", body = crate::http::bodies::ErrorBody),
        (status = 429, description = "too many failed sign-ins; see Retry-After", body = crate::http::bodies::ErrorBody),
        Malformed
    ),
    security(())
)]
pub async fn sign_in(
    State(s): State<AppState>,
    Peer(peer): Peer,
    headers: HeaderMap,
    Body(body): Body<SignInBody>,
) -> Result<Response, ApiError> {
    if !origin_or_none_allowed(&headers, &s) {
        return Err(foreign_origin());
    }
    if !valid_name(&body.name) {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid",
            format!(
                "name: 1 to {MAX_NAME_CHARS} ASCII letters, digits, `.`, `_`, `-` or `@`, starting with a letter or digit"
            ),
        ));
    }
    if body.password.is_empty() || body.password.chars().count() > MAX_PASSWORD_CHARS {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid",
            format!("password: 1 to {MAX_PASSWORD_CHARS} characters"),
        ));
    }
    let console = s.console.clone();
    let (user, login) = blocking(move || console.access.sign_in(&body.name, &body.password, peer)).await??;
    let lifetime = s.console.access.login_lifetime();
    let max_age_s = lifetime.absolute.as_secs();
    let mut r = Json(SignedInBody {
        user,
        csrf_token: login.csrf,
        idle_timeout_s: lifetime.idle.as_secs(),
        max_age_s,
    })
    .into_response();
    r.headers_mut()
        .insert(header::SET_COOKIE, session_cookie(&s, &login.cookie, max_age_s));
    r.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    Ok(r)
}

/// Sign out: the sign-in ends and the cookie is cleared.
#[utoipa::path(
    post,
    path = "/api/logout", operation_id = "sign_out", tag = "access",
    summary = "Sign out",
    responses(
        (status = 204, description = "signed out (or was not signed in); the cookie is cleared"),
        (status = 403, description = "the request came from another site's page", body = crate::http::bodies::ErrorBody)
    ),
    security(())
)]
pub async fn sign_out(State(s): State<AppState>, headers: HeaderMap) -> Result<Response, ApiError> {
    if !origin_or_none_allowed(&headers, &s) {
        return Err(foreign_origin());
    }
    if let Some(c) = cookie(&headers, s.cookie_name()) {
        s.console.access.sign_out(c);
    }
    let mut r = StatusCode::NO_CONTENT.into_response();
    r.headers_mut().insert(header::SET_COOKIE, session_cookie(&s, "", 0));
    Ok(r)
}

/// Who the caller is.
#[utoipa::path(
    get,
    path = "/api/me", operation_id = "get_me", tag = "access",
    summary = "The caller",
    responses(
        (status = 200, description = "the caller and how it was recognised", body = MeBody),
        Unauthorized
    )
)]
pub async fn me(
    State(s): State<AppState>,
    headers: HeaderMap,
    extensions: axum::http::Extensions,
) -> Result<Response, ApiError> {
    let (user, via) = identify(&s, &headers, &axum::http::Method::GET, &extensions)?;
    let csrf_token = match via.via() {
        Via::SignIn => cookie(&headers, s.cookie_name())
            .and_then(|c| s.console.access.sign_in_csrf(c))
            .map(|(_, csrf)| csrf),
        Via::Token | Via::Proxy => None,
    };
    let mut r = Json(MeBody {
        via: match via.via() {
            Via::Token => "token",
            Via::SignIn => "sign_in",
            Via::Proxy => "proxy",
        }
        .into(),
        csrf_token,
        user,
    })
    .into_response();
    // It carries the CSRF token: never cached.
    r.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    Ok(r)
}

/// `?for=` of `POST /api/ws-ticket`.
#[derive(Debug, Default, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct TicketQuery {
    /// `events` (default): `/api/ws` or `/foxglove`; `foxglove`: `/foxglove`
    /// only (a link handed to Foxglove's app opens nothing else).
    #[serde(rename = "for")]
    #[param(rename = "for", inline)]
    pub purpose: Option<crate::access::TicketPurpose>,
}

/// A single-use ticket for `GET /api/ws?ticket=…` or `/foxglove?ticket=…`, valid for 30 s.
#[utoipa::path(
    post,
    path = "/api/ws-ticket", operation_id = "create_ws_ticket", tag = "events",
    summary = "WebSocket ticket",
    params(TicketQuery),
    responses(
        (status = 200, description = "a single-use WebSocket ticket valid for 30 s (a caller's 32 newest are kept)", body = TicketBody),
        Malformed,
        Unauthorized
    )
)]
pub async fn ws_ticket(
    State(s): State<AppState>,
    headers: axum::http::HeaderMap,
    extensions: axum::http::Extensions,
    q: Result<axum::extract::Query<TicketQuery>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Json<TicketBody>> {
    // How the caller got in goes with the ticket: its socket is checked against it.
    let (p, via) = crate::http::extract::identify(&s, &headers, &axum::http::Method::POST, &extensions)?;
    // The only parameter is `for` (`events` or `foxglove`); serde names any other.
    let q = q.map_err(|e| ApiError::bad_request(format!("query: {}", e.body_text())))?;
    let purpose = q.0.purpose.unwrap_or(crate::access::TicketPurpose::Events);
    Ok(Json(TicketBody {
        ticket: s.console.access.ws_ticket(&p, via, purpose),
        expires_in_s: crate::access::TICKET_LIFETIME.as_secs(),
    }))
}

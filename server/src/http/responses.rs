//! The answers many routes share, each declared once and named in the
//! routes' `responses(...)` by its type; a route's own answers (its 200, a
//! 409 with its own reasons) stay beside the route.

#![allow(dead_code)] // The variants are documentation: only their schemas are used.

use utoipa::IntoResponses;

use super::bodies::ErrorBody;

/// The bytes of a file (PNG, ZIP, MCAP): `type: string, format: binary`,
/// which client generators read as a file, not as an array of integers.
pub struct Binary;

impl utoipa::PartialSchema for Binary {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{KnownFormat, ObjectBuilder, SchemaFormat, Type};
        ObjectBuilder::new()
            .schema_type(Type::String)
            .format(Some(SchemaFormat::KnownFormat(KnownFormat::Binary)))
            .into()
    }
}

impl utoipa::ToSchema for Binary {}

/// Every authenticated route.
#[derive(IntoResponses)]
pub enum Unauthorized {
    #[response(status = 401, description = "no valid bearer token")]
    Unauthorized(ErrorBody),
}

/// A route with a path parameter, a query or a body.
#[derive(IntoResponses)]
pub enum Malformed {
    #[response(status = 400, description = "malformed path parameter, query or body")]
    Malformed(ErrorBody),
}

/// A route only operators may call.
#[derive(IntoResponses)]
pub enum OperatorsOnly {
    #[response(status = 403, description = "a viewer's token: operators only")]
    OperatorsOnly(ErrorBody),
}

/// A route on one session (and trial).
#[derive(IntoResponses)]
pub enum NoSuchSession {
    #[response(status = 404, description = "no such session or trial")]
    NoSuchSession(ErrorBody),
}

/// An action on a session.
#[derive(IntoResponses)]
pub enum Conflict {
    #[response(
        status = 409,
        description = "conflicts with the session's phase, the control lease, the e-stop or a read-only session"
    )]
    Conflict(ErrorBody),
}

/// A route that takes a JSON body.
#[derive(IntoResponses)]
pub enum JsonBody {
    #[response(status = 413, description = "request body over 16 MiB")]
    TooLarge(ErrorBody),
    #[response(status = 415, description = "the body is not sent as application/json")]
    NotJson(ErrorBody),
}

/// A route with an optional JSON body.
#[derive(IntoResponses)]
pub enum TooLarge {
    #[response(status = 413, description = "request body over 16 MiB")]
    TooLarge(ErrorBody),
}

/// A route whose fields have bounds.
#[derive(IntoResponses)]
pub enum OutOfBounds {
    #[response(
        status = 422,
        description = "a field out of bounds; the message names the field and the bound"
    )]
    OutOfBounds(ErrorBody),
}

/// A route that renders plots.
#[derive(IntoResponses)]
pub enum RenderUnavailable {
    #[response(
        status = 503,
        description = "too many renders waiting, no graphics adapter, or the console is shutting down"
    )]
    Unavailable(ErrorBody),
}

/// A streamed download (a trial's CSV or JSON, a bundle).
#[derive(IntoResponses)]
pub enum TooManyDownloads {
    #[response(status = 429, description = "two downloads of this caller are streaming already")]
    TooManyDownloads(ErrorBody),
}

/// A streamed download that renders nothing.
#[derive(IntoResponses)]
pub enum DownloadsBusy {
    #[response(status = 503, description = "eight downloads are streaming already")]
    Busy(ErrorBody),
}

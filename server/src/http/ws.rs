//! `/api/ws`: state changes, trial results and decimated live samples.

use axum::extract::State;
use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::response::Response;
use serde_json::json;
use tokio::sync::broadcast::error::RecvError;

use super::AppState;
use super::bodies::ErrorBody;
use super::error::ApiError;
use super::extract::WsCaller;
use super::slots::Slots;
use axum::http::StatusCode;
use axum::response::IntoResponse;

#[utoipa::path(
    get,
    path = "/api/ws", operation_id = "open_event_stream", tag = "events",
    summary = "Live events over a WebSocket",
    description = "State changes, trial results, control takeovers and decimated live samples as JSON text messages. Clients may send at most 20 messages a second of at most 4096 bytes (pings); beyond that the socket is closed.",
    params(
        ("ticket" = Option<String>, Query, description = "a single-use ticket from `POST /api/ws-ticket` (what the browser uses)"),
        ("token" = Option<String>, Query, description = "a bearer token, for clients that can send neither header nor ticket"),
    ),
    responses(
        (status = 101, description = "switching to the WebSocket protocol"),
        (status = 400, description = "not a WebSocket upgrade request", body = ErrorBody),
        (status = 401, description = "no valid bearer token or ticket", body = ErrorBody),
        (status = 403, description = "the Origin is not this console", body = ErrorBody),
        (status = 426, description = "the connection cannot be upgraded", body = ErrorBody),
        (status = 429, description = "this caller has 64 sockets open already", body = ErrorBody),
        (status = 503, description = "the console has 1024 sockets open already", body = ErrorBody),
    ),
    security(("bearer" = []), ())
)]
pub async fn upgrade(
    State(s): State<AppState>,
    WsCaller(p, credential): WsCaller,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Response {
    let ws = match ws {
        Ok(ws) => ws,
        Err(e) => return refused_upgrade(e),
    };
    let slot = match SOCKETS.take(&p) {
        Ok(slot) => slot,
        Err(e) => return e.into_response(),
    };
    // Subscribe before the upgrade completes so nothing published after the
    // 101 response is missed.
    let rx = s.console.events().subscribe();
    let hello = json!({"type": HELLO, "caller": p, "control_holder": s.console.access.control_holder(), "estop_latched": s.console.control.latched()}).to_string();
    // Viewers only listen: small messages, and few of them.
    ws.max_message_size(MAX_INCOMING_BYTES)
        .max_frame_size(MAX_INCOMING_BYTES)
        .on_upgrade(move |socket| async move {
            let _slot = slot;
            let _watching = s.console.access.watch(&p, crate::access::Watch::Console);
            let console = s.console.clone();
            forward(socket, rx, hello, move || console.access.still_allowed(&p, &credential)).await
        })
}

/// The upgrade's own refusals (plain text in axum) in the API's error shape.
pub(super) fn refused_upgrade(e: WebSocketUpgradeRejection) -> Response {
    let status = e.status();
    let code = if status == StatusCode::UPGRADE_REQUIRED {
        "upgrade_required"
    } else {
        "bad_request"
    };
    ApiError::new(status, code, e.body_text()).into_response()
}

/// The socket's own messages beside the console's events: `hello` opens
/// every connection (caller, control holder, e-stop latch); `lagged` says the
/// viewer fell behind and lost `missed` messages.
pub const SOCKET_MESSAGES: [&str; 2] = [HELLO, LAGGED];
const HELLO: &str = "hello";
const LAGGED: &str = "lagged";

/// Largest message a client may send (it has nothing to say but pings).
const MAX_INCOMING_BYTES: usize = 4096;
/// Messages a client may send per second before it is disconnected.
const MAX_INCOMING_PER_S: u32 = 20;

/// A client that takes nothing for this long is dropped (its place freed).
const SEND_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(20);

/// Sends `message`; false when the client is gone or stopped reading.
pub(super) async fn send(socket: &mut WebSocket, message: Message) -> bool {
    matches!(
        tokio::time::timeout(SEND_TIMEOUT, socket.send(message)).await,
        Ok(Ok(()))
    )
}

/// How often an open socket's caller is checked again (removed people and
/// revoked tokens are disconnected within this).
pub const RECHECK: std::time::Duration = std::time::Duration::from_secs(1);

/// Closes `socket` because its caller is no longer allowed.
pub(super) async fn close_revoked(socket: &mut WebSocket) {
    let close = axum::extract::ws::CloseFrame {
        code: axum::extract::ws::close_code::POLICY,
        reason: "the caller was signed out or revoked".into(),
    };
    send(socket, Message::Close(Some(close))).await;
}

async fn forward(
    mut socket: WebSocket,
    mut rx: tokio::sync::broadcast::Receiver<std::sync::Arc<crate::events::Published>>,
    hello: String,
    allowed: impl Fn() -> bool,
) {
    if !send(&mut socket, Message::Text(hello.into())).await {
        return;
    }
    let (mut window, mut count) = (std::time::Instant::now(), 0u32);
    let mut recheck = tokio::time::interval(RECHECK);
    loop {
        tokio::select! {
            _ = recheck.tick() => if !allowed() {
                close_revoked(&mut socket).await;
                return;
            },
            event = rx.recv() => match event {
                Ok(published) => {
                    if !send(&mut socket, Message::Text(published.json.as_ref().into())).await {
                        return;
                    }
                }
                Err(RecvError::Lagged(missed)) => {
                    let note = json!({"type": LAGGED, "missed": missed}).to_string();
                    if !send(&mut socket, Message::Text(note.into())).await {
                        return;
                    }
                }
                Err(RecvError::Closed) => return,
            },
            incoming = socket.recv() => match incoming {
                Some(Ok(Message::Close(_))) | None | Some(Err(_)) => return,
                Some(Ok(_)) => {
                    if window.elapsed() > std::time::Duration::from_secs(1) {
                        window = std::time::Instant::now();
                        count = 0;
                    }
                    count += 1;
                    if count > MAX_INCOMING_PER_S {
                        let close = axum::extract::ws::CloseFrame {
                            code: axum::extract::ws::close_code::POLICY,
                            reason: "more than 20 messages per second".into(),
                        };
                        send(&mut socket, Message::Close(Some(close))).await;
                        return;
                    }
                }
            },
        }
    }
}

/// Sockets one caller (a token's name) may hold open at once.
pub const MAX_SOCKETS_PER_CALLER: usize = 64;
/// Sockets the console holds open at once, over every caller.
pub const MAX_SOCKETS: usize = 1024;

/// The sockets open now.
static SOCKETS: Slots = Slots::new("sockets", "too_many_sockets", MAX_SOCKETS_PER_CALLER, MAX_SOCKETS);

//! `/foxglove`: the live view for Foxglove's app, read-only, on the
//! console's own port and TLS. Foxglove cannot send headers, so the
//! credential is a single-use ticket in the URL (`POST /api/ws-ticket`);
//! any page may connect with one (the Foxglove app's origin is not ours),
//! and nobody without one. See `crate::foxglove` for the protocol.

mod events;

use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::extract::State;
use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::http::{HeaderMap, StatusCode, Uri};
use axum::response::{IntoResponse, Response};
use futures_util::SinkExt as _;
use tokio::sync::broadcast::error::{RecvError, TryRecvError};

use super::AppState;
use super::bodies::ErrorBody;
use super::error::ApiError;
use super::slots::Slots;
use crate::foxglove::{
    self, ClientOp, LiveMessage, SUBPROTOCOLS, Subscriptions, Topic, advertise, channels, message_data, parse_client,
    server_info, status,
};

/// Foxglove connections one person may hold…
pub const MAX_FOXGLOVE_PER_CALLER: usize = 64;
/// …and the console in all.
pub const MAX_FOXGLOVE: usize = 256;
/// Messages a client may send per second before it is disconnected.
const MAX_INCOMING_PER_S: u32 = 50;
/// A client that takes nothing for this long is dropped.
const SEND_TIMEOUT: Duration = Duration::from_secs(20);
/// Messages sent in one write at most (then the socket is flushed).
const BATCH: usize = 256;

static CONNECTIONS: Slots = Slots::new(
    "Foxglove connections",
    "too_many_sockets",
    MAX_FOXGLOVE_PER_CALLER,
    MAX_FOXGLOVE,
);

fn ticket(uri: &Uri) -> Option<String> {
    uri.query()?.split('&').find_map(|kv| {
        let (k, v) = kv.split_once('=')?;
        (k == "ticket").then(|| v.to_string())
    })
}

#[utoipa::path(
    get,
    path = "/foxglove", operation_id = "open_foxglove", tag = "events",
    summary = "Live view for Foxglove",
    description = "A read-only server of Foxglove's WebSocket protocol (subprotocol `foxglove.websocket.v1` or `foxglove.sdk.v1`): `serverInfo`, then `advertise` of the recording's channels with their JSON schemas (/robot_description, /tf, /tool/measured, /tool/reference, /tool/desired, /joints/commanded, /joints/measured, /error/raw, /trial/metrics, /log); subscribed channels stream during a trial at the trial's rate. No client publishing, services or parameters. A slow client skips messages (a warning status says how many). Client messages: at most 16 KiB each, 50 a second.",
    params(("ticket" = String, Query, description = "a single-use ticket from `POST /api/ws-ticket`, valid 30 s")),
    responses(
        (status = 101, description = "switching to the WebSocket protocol"),
        (status = 400, description = "not a WebSocket upgrade request, or no Foxglove subprotocol offered", body = ErrorBody),
        (status = 401, description = "no ticket, or one unknown, spent or expired", body = ErrorBody),
        (status = 426, description = "the connection cannot be upgraded", body = ErrorBody),
        (status = 429, description = "this person has 64 Foxglove connections open already", body = ErrorBody),
        (status = 503, description = "the console has 256 Foxglove connections open already", body = ErrorBody),
    ),
    security(())
)]
pub async fn upgrade(
    State(s): State<AppState>,
    headers: HeaderMap,
    uri: Uri,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Response {
    let ws = match ws {
        Ok(ws) => ws,
        Err(e) => return super::ws::refused_upgrade(e),
    };
    // Before the ticket is spent: a request that cannot speak Foxglove keeps it.
    let offered = headers
        .get_all(axum::http::header::SEC_WEBSOCKET_PROTOCOL)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .map(str::trim)
        .any(|p| SUBPROTOCOLS.contains(&p));
    if !offered {
        return ApiError::bad_request("Sec-WebSocket-Protocol: offer foxglove.websocket.v1 (or foxglove.sdk.v1)")
            .into_response();
    }
    let Some((p, credential)) = ticket(&uri).and_then(|t| {
        s.console
            .access
            .redeem_ticket(&t, crate::access::TicketPurpose::Foxglove)
    }) else {
        return ApiError::new(
            StatusCode::UNAUTHORIZED,
            "unauthorized",
            "ticket: a single-use ticket from POST /api/ws-ticket is required (this one is missing, unknown, spent or expired)",
        )
        .into_response();
    };
    let slot = match CONNECTIONS.take(&p) {
        Ok(slot) => slot,
        Err(e) => return e.into_response(),
    };
    // Subscribed before the 101: nothing published after it is missed.
    let feed = s.console.live_feed().clone();
    let live = feed.subscribe();
    let events = s.console.events().subscribe();
    let description = feed.robot_description();
    tracing::info!(who = %p.name, "Foxglove client connected");
    ws.protocols(SUBPROTOCOLS)
        .max_message_size(foxglove::MAX_CLIENT_MESSAGE_BYTES)
        .max_frame_size(foxglove::MAX_CLIENT_MESSAGE_BYTES)
        .on_upgrade(move |socket| async move {
            let _slot = slot;
            let _watching = s.console.access.watch(&p, crate::access::Watch::Foxglove);
            let console = s.console.clone();
            let who = p.clone();
            serve(socket, live, events, description, move || {
                console.access.still_allowed(&who, &credential)
            })
            .await;
            tracing::info!(who = %p.name, "Foxglove client left");
        })
}

async fn send(socket: &mut WebSocket, m: Message) -> bool {
    matches!(tokio::time::timeout(SEND_TIMEOUT, socket.send(m)).await, Ok(Ok(())))
}

fn frame(subs: &Subscriptions, m: &LiveMessage) -> Option<Message> {
    let sub = subs.of(m.topic.id())?;
    Some(Message::Binary(message_data(sub, m.log_ns, &m.payload).into()))
}

async fn serve(
    mut socket: WebSocket,
    mut live: tokio::sync::broadcast::Receiver<Arc<LiveMessage>>,
    mut events: tokio::sync::broadcast::Receiver<Arc<crate::events::Published>>,
    description: Option<Arc<LiveMessage>>,
    allowed: impl Fn() -> bool,
) {
    let session = format!("{}", crate::clock::unix_ns_now());
    for hello in [server_info(&session), advertise(channels())] {
        if !send(&mut socket, Message::Text(hello.into())).await {
            return;
        }
    }
    let mut subs = Subscriptions::default();
    let (mut window, mut count) = (Instant::now(), 0u32);
    let mut skipped = 0u64;
    let mut last_skip_note: Option<Instant> = None;
    let mut recheck = tokio::time::interval(super::ws::RECHECK);
    loop {
        tokio::select! {
            _ = recheck.tick() => if !allowed() {
                super::ws::close_revoked(&mut socket).await;
                return;
            },
            m = live.recv() => {
                let mut batch = Vec::new();
                match m {
                    Ok(m) => batch.extend(frame(&subs, &m)),
                    Err(RecvError::Lagged(n)) => skipped += n,
                    Err(RecvError::Closed) => return,
                }
                // Whatever else is waiting goes in the same write.
                while batch.len() < BATCH {
                    match live.try_recv() {
                        Ok(m) => batch.extend(frame(&subs, &m)),
                        Err(TryRecvError::Lagged(n)) => skipped += n,
                        Err(_) => break,
                    }
                }
                if skipped > 0 && last_skip_note.is_none_or(|t| t.elapsed() >= Duration::from_secs(1)) {
                    let note = format!("this connection is slow: {skipped} messages skipped (the recording is complete)");
                    batch.push(Message::Text(status(foxglove::WARNING, &note).into()));
                    (skipped, last_skip_note) = (0, Some(Instant::now()));
                }
                if !batch.is_empty() && !write_all(&mut socket, batch).await {
                    return;
                }
            }
            e = events.recv() => match e {
                Ok(published) => {
                    let ns = crate::clock::unix_ns_now();
                    let batch: Vec<Message> = events::event_messages(&published.event, ns)
                        .into_iter()
                        .filter_map(|(topic, v)| {
                            let sub = subs.of(topic.id())?;
                            Some(Message::Binary(message_data(sub, ns, v.to_string().as_bytes()).into()))
                        })
                        .collect();
                    if !batch.is_empty() && !write_all(&mut socket, batch).await {
                        return;
                    }
                }
                Err(RecvError::Lagged(_)) => {}
                Err(RecvError::Closed) => return,
            },
            incoming = socket.recv() => {
                // Every frame counts, pings and pongs too: each costs a
                // reply or a wake-up as much as a subscribe does.
                if matches!(incoming, Some(Ok(_))) {
                    if window.elapsed() > Duration::from_secs(1) {
                        (window, count) = (Instant::now(), 0);
                    }
                    count += 1;
                    if count > MAX_INCOMING_PER_S {
                        let close = axum::extract::ws::CloseFrame {
                            code: axum::extract::ws::close_code::POLICY,
                            reason: "more than 50 frames per second".into(),
                        };
                        send(&mut socket, Message::Close(Some(close))).await;
                        return;
                    }
                }
                let text = match incoming {
                    Some(Ok(Message::Text(t))) => t,
                    Some(Ok(Message::Binary(_))) => {
                        // Client publishing is not offered.
                        let s = status(foxglove::ERROR, "this server is read-only: client publishing is not supported");
                        if !send(&mut socket, Message::Text(s.into())).await { return; }
                        continue;
                    }
                    Some(Ok(Message::Close(_))) | None | Some(Err(_)) => return,
                    Some(Ok(_)) => continue,
                };
                let mut replies: Vec<Message> = Vec::new();
                match parse_client(text.as_str()) {
                    ClientOp::Subscribe(pairs) => {
                        let known = |c: u32| channels().iter().any(|ch| ch.topic.id() == c);
                        let said = subs.subscribe(&pairs, known);
                        replies.extend(said.into_iter().map(|s| Message::Text(s.into())));
                        // The robot's description is latched: each new subscriber gets it.
                        if pairs.iter().any(|&(_, c)| c == Topic::RobotDescription.id())
                            && let Some(d) = &description
                        {
                            replies.extend(frame(&subs, d));
                        }
                    }
                    ClientOp::Unsubscribe(ids) => subs.unsubscribe(&ids),
                    ClientOp::Unsupported(op) => {
                        let s = status(foxglove::ERROR, &format!("`{op}` is not supported: this server is read-only (no publishing, services or parameters)"));
                        replies.push(Message::Text(s.into()));
                    }
                    ClientOp::Malformed(why) => {
                        replies.push(Message::Text(status(foxglove::ERROR, &format!("invalid message: {why}")).into()));
                    }
                }
                if !replies.is_empty() && !write_all(&mut socket, replies).await {
                    return;
                }
            }
        }
    }
}

/// Queues `batch` and flushes once; false when the client is gone or stalled.
async fn write_all(socket: &mut WebSocket, batch: Vec<Message>) -> bool {
    let write = async {
        for m in batch {
            socket.feed(m).await?;
        }
        socket.flush().await
    };
    matches!(tokio::time::timeout(SEND_TIMEOUT, write).await, Ok(Ok(())))
}

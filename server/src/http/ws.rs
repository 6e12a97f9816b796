//! `/api/ws`: state changes, trial results and decimated live samples.

use axum::extract::State;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::response::Response;
use serde_json::json;
use tokio::sync::broadcast::error::RecvError;

use super::AppState;
use super::extract::Caller;

pub async fn upgrade(State(s): State<AppState>, Caller(p): Caller, ws: WebSocketUpgrade) -> Response {
    // Subscribe before the upgrade completes so nothing published after the
    // 101 response is missed.
    let rx = s.console.events().subscribe();
    let hello = json!({"type": "hello", "caller": p, "control_holder": s.console.control_holder(), "estop_latched": s.console.estop_latched()}).to_string();
    ws.on_upgrade(move |socket| forward(socket, rx, hello))
}

async fn forward(mut socket: WebSocket, mut rx: tokio::sync::broadcast::Receiver<std::sync::Arc<str>>, hello: String) {
    if socket.send(Message::Text(hello.into())).await.is_err() {
        return;
    }
    loop {
        tokio::select! {
            event = rx.recv() => match event {
                Ok(text) => {
                    if socket.send(Message::Text(text.as_ref().into())).await.is_err() {
                        return;
                    }
                }
                Err(RecvError::Lagged(missed)) => {
                    let note = json!({"type": "lagged", "missed": missed}).to_string();
                    if socket.send(Message::Text(note.into())).await.is_err() {
                        return;
                    }
                }
                Err(RecvError::Closed) => return,
            },
            incoming = socket.recv() => match incoming {
                Some(Ok(Message::Close(_))) | None | Some(Err(_)) => return,
                Some(Ok(_)) => {}
            },
        }
    }
}

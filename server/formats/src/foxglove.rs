//! Foxglove WebSocket protocol (`foxglove.websocket.v1`): what a client's
//! text message asks of a read-only server. Only `subscribe` and
//! `unsubscribe` are served; any other operation is named so the server can
//! refuse it. Bounded: the message's size and the number of subscriptions.

use serde_json::Value;

/// A client's text message longer than this is refused unread.
pub const MAX_CLIENT_MESSAGE_BYTES: usize = 16 * 1024;
/// Subscriptions one client may hold (one per channel, at most), and read
/// from one message.
pub const MAX_SUBSCRIPTIONS: usize = 64;

/// What a client's text message asks.
#[derive(Debug, Clone, PartialEq)]
pub enum ClientOp {
    /// (subscription id, channel id) pairs.
    Subscribe(Vec<(u32, u32)>),
    Unsubscribe(Vec<u32>),
    /// An operation this server does not offer (named).
    Unsupported(String),
    /// Not a protocol message; why.
    Malformed(String),
}

fn id(v: &Value) -> Option<u32> {
    v.as_u64().and_then(|n| u32::try_from(n).ok())
}

/// Reads one client text message (at most [`MAX_CLIENT_MESSAGE_BYTES`]).
pub fn parse_client(text: &str) -> ClientOp {
    if text.len() > MAX_CLIENT_MESSAGE_BYTES {
        return ClientOp::Malformed(format!("messages are at most {MAX_CLIENT_MESSAGE_BYTES} bytes"));
    }
    let Ok(v) = serde_json::from_str::<Value>(text) else {
        return ClientOp::Malformed("not JSON".into());
    };
    let Some(op) = v["op"].as_str() else {
        return ClientOp::Malformed("no `op`".into());
    };
    match op {
        "subscribe" => {
            let Some(subs) = v["subscriptions"].as_array() else {
                return ClientOp::Malformed("subscribe: no `subscriptions` array".into());
            };
            let mut pairs = Vec::with_capacity(subs.len().min(MAX_SUBSCRIPTIONS));
            for s in subs.iter().take(MAX_SUBSCRIPTIONS + 1) {
                match (id(&s["id"]), id(&s["channelId"])) {
                    (Some(sub), Some(channel)) => pairs.push((sub, channel)),
                    _ => return ClientOp::Malformed("subscribe: each subscription needs `id` and `channelId`".into()),
                }
            }
            ClientOp::Subscribe(pairs)
        }
        "unsubscribe" => match v["subscriptionIds"].as_array() {
            Some(ids) => ClientOp::Unsubscribe(ids.iter().take(MAX_SUBSCRIPTIONS + 1).filter_map(id).collect()),
            None => ClientOp::Malformed("unsubscribe: no `subscriptionIds` array".into()),
        },
        other => ClientOp::Unsupported(other.chars().take(64).collect()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn client_messages_read_as_the_protocol_says() {
        assert_eq!(
            parse_client(r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":2}]}"#),
            ClientOp::Subscribe(vec![(0, 2)])
        );
        assert_eq!(
            parse_client(r#"{"op":"unsubscribe","subscriptionIds":[0]}"#),
            ClientOp::Unsubscribe(vec![0])
        );
        assert_eq!(
            parse_client(r#"{"op":"advertise","channels":[]}"#),
            ClientOp::Unsupported("advertise".into())
        );
        assert!(matches!(parse_client("nope"), ClientOp::Malformed(_)));
        assert!(matches!(
            parse_client(r#"{"op":"subscribe","subscriptions":[{"id":-1,"channelId":2}]}"#),
            ClientOp::Malformed(_)
        ));
        let many: Vec<String> = (0..100).map(|i| format!(r#"{{"id":{i},"channelId":{i}}}"#)).collect();
        let text = format!(r#"{{"op":"subscribe","subscriptions":[{}]}}"#, many.join(","));
        assert!(matches!(parse_client(&text), ClientOp::Subscribe(p) if p.len() == MAX_SUBSCRIPTIONS + 1));
        assert!(matches!(
            parse_client(&" ".repeat(MAX_CLIENT_MESSAGE_BYTES + 1)),
            ClientOp::Malformed(_)
        ));
    }
}

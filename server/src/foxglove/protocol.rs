//! Foxglove's WebSocket protocol, as a read-only server speaks it: JSON
//! text messages (`serverInfo`, `advertise`, `status`) and binary Message
//! Data frames out; `subscribe` and `unsubscribe` in. Anything else a
//! client sends (publishing, services, parameters, assets) is refused with
//! an error status: the server declares none of those capabilities.

use std::collections::HashMap;

use serde_json::{Value, json};

use super::channels::Channel;

pub use ilc_formats::foxglove::{ClientOp, MAX_CLIENT_MESSAGE_BYTES, MAX_SUBSCRIPTIONS, parse_client};

/// Accepted subprotocols: the SDK's current name first, then the original
/// one (the same messages).
pub const SUBPROTOCOLS: [&str; 2] = ["foxglove.sdk.v1", "foxglove.websocket.v1"];

/// The first message of every connection.
pub fn server_info(session_id: &str) -> String {
    json!({
        "op": "serverInfo",
        "name": "ILC console",
        "capabilities": [],
        "metadata": {},
        "sessionId": session_id,
    })
    .to_string()
}

pub fn advertise(channels: &[Channel]) -> String {
    let channels: Vec<Value> = channels
        .iter()
        .map(|c| {
            json!({
                "id": c.topic.id(),
                "topic": c.name,
                "encoding": "json",
                "schemaName": c.schema_name,
                "schema": c.schema,
                "schemaEncoding": "jsonschema",
            })
        })
        .collect();
    json!({"op": "advertise", "channels": channels}).to_string()
}

/// Status levels.
pub const INFO: u8 = 0;
pub const WARNING: u8 = 1;
pub const ERROR: u8 = 2;

pub fn status(level: u8, message: &str) -> String {
    json!({"op": "status", "level": level, "message": message}).to_string()
}

/// A Message Data frame: opcode 1, the client's subscription id and the
/// log time (ns), little-endian, then the payload.
pub fn message_data(subscription: u32, log_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut frame = Vec::with_capacity(13 + payload.len());
    frame.push(0x01);
    frame.extend_from_slice(&subscription.to_le_bytes());
    frame.extend_from_slice(&log_ns.to_le_bytes());
    frame.extend_from_slice(payload);
    frame
}

/// One client's subscriptions: channel → subscription id.
#[derive(Debug, Default)]
pub struct Subscriptions {
    by_channel: HashMap<u32, u32>,
}

impl Subscriptions {
    /// Applies a subscribe; the statuses to send back for what was ignored.
    pub fn subscribe(&mut self, pairs: &[(u32, u32)], known: impl Fn(u32) -> bool) -> Vec<String> {
        let mut said = Vec::new();
        for &(sub, channel) in pairs {
            if !known(channel) {
                said.push(status(
                    WARNING,
                    &format!("channel {channel} is not advertised; ignored"),
                ));
            } else if self.by_channel.values().any(|&s| s == sub) {
                said.push(status(ERROR, &format!("subscription id {sub} is in use; ignored")));
            } else if self.by_channel.contains_key(&channel) {
                said.push(status(
                    WARNING,
                    &format!("channel {channel} is subscribed already; ignored"),
                ));
            } else if self.by_channel.len() >= MAX_SUBSCRIPTIONS {
                said.push(status(ERROR, &format!("at most {MAX_SUBSCRIPTIONS} subscriptions")));
            } else {
                self.by_channel.insert(channel, sub);
            }
        }
        said
    }

    pub fn unsubscribe(&mut self, ids: &[u32]) {
        self.by_channel.retain(|_, s| !ids.contains(s));
    }

    /// The subscription id of `channel`, if subscribed.
    pub fn of(&self, channel: u32) -> Option<u32> {
        self.by_channel.get(&channel).copied()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_and_subscriptions_follow_the_protocol() {
        let f = message_data(7, 0x0102_0304_0506_0708, b"{}");
        assert_eq!(f[0], 1);
        assert_eq!(u32::from_le_bytes(f[1..5].try_into().unwrap()), 7);
        assert_eq!(u64::from_le_bytes(f[5..13].try_into().unwrap()), 0x0102_0304_0506_0708);
        assert_eq!(&f[13..], b"{}");
        let mut subs = Subscriptions::default();
        assert!(subs.subscribe(&[(0, 2), (1, 3)], |c| c <= 10).is_empty());
        assert_eq!(subs.subscribe(&[(0, 4), (5, 2), (6, 99)], |c| c <= 10).len(), 3);
        assert_eq!((subs.of(2), subs.of(3), subs.of(4)), (Some(0), Some(1), None));
        subs.unsubscribe(&[0]);
        assert_eq!(subs.of(2), None);
    }
}

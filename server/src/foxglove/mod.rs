//! The live view for Foxglove: a read-only server of Foxglove's WebSocket
//! protocol (`foxglove.websocket.v1`, also offered as `foxglove.sdk.v1`),
//! with the recording's channels and JSON schemas, fed while a trial runs.
//!
//! - `channels`: what is advertised (ids, topics, schemas).
//! - `protocol`: the messages of the protocol, both ways, and their bounds.
//! - `feed`: a trial's messages, serialised once for every client; a slow
//!   client skips messages, never slowing the others.

mod channels;
mod feed;
mod protocol;

pub use channels::{Channel, Topic, channels};
pub use feed::{FEED_CAPACITY, LiveFeed, LiveMessage, LiveTrial};
pub use protocol::{
    ClientOp, ERROR, INFO, MAX_CLIENT_MESSAGE_BYTES, MAX_SUBSCRIPTIONS, SUBPROTOCOLS, Subscriptions, WARNING,
    advertise, message_data, parse_client, server_info, status,
};

//! NatNet 3.x / 4.x packets: the frame of mocap data, server info, connect,
//! keep-alive, command requests and responses (`Bitstream,x.y`), and model
//! definitions. Layout as published in the NatNet SDK's PacketClient and
//! Python client; all little-endian. Decoding is bounds-checked: a truncated or malformed
//! datagram is an error value, never a panic or a huge allocation.

mod commands;
mod definitions;
mod frame;
mod reader;

pub use commands::{
    Response, ServerInfo, bitstream_command, connect_requested_version, decode_request, decode_response,
    decode_server_info, encode_connect, encode_keepalive, encode_request, encode_request_model_definitions,
    encode_response, encode_server_info, encode_unrecognized_request, message_id,
};
pub use definitions::{
    MarkerSetDescription, ModelDefinitions, RigidBodyDescription, RigidBodyMarker, decode_model_definitions,
    encode_model_definitions,
};
pub use frame::{Frame, LabeledMarker, RigidBody, Tolerated, decode_frame, encode_frame};

pub const NAT_CONNECT: u16 = 0;
pub const NAT_SERVERINFO: u16 = 1;
pub const NAT_REQUEST: u16 = 2;
pub const NAT_RESPONSE: u16 = 3;
pub const NAT_REQUEST_MODELDEF: u16 = 4;
pub const NAT_MODELDEF: u16 = 5;
pub const NAT_FRAMEOFDATA: u16 = 7;
pub const NAT_KEEPALIVE: u16 = 10;
pub const NAT_UNRECOGNIZED_REQUEST: u16 = 100;
/// Frame params bit 1: the tracked models changed since the last frame;
/// clients request the model definitions again.
pub const PARAMS_MODELS_CHANGED: u16 = 0x02;

/// A NatNet protocol version (major, minor).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct Version(pub u8, pub u8);

impl Version {
    /// 4.1 added per-section byte counts, assets and precision timestamps.
    fn has_sizes(self) -> bool {
        self >= Version(4, 1)
    }
    pub fn parse(text: &str) -> Option<Version> {
        let mut it = text.split('.');
        let major = it.next()?.trim().parse().ok()?;
        let minor = it.next().map(|m| m.trim().parse().ok()).unwrap_or(Some(0))?;
        Some(Version(major, minor))
    }
}

impl std::fmt::Display for Version {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}", self.0, self.1)
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PacketError {
    #[error("packet truncated: needed {needed} bytes at offset {at}, {len} in the packet")]
    Truncated { at: usize, needed: usize, len: usize },
    #[error("header says {declared} payload bytes, datagram has {actual}")]
    LengthMismatch { declared: usize, actual: usize },
    #[error("unexpected message id {0}")]
    UnexpectedMessage(u16),
    #[error("NatNet {0}.{1} is not supported (3.0 and later are)")]
    UnsupportedVersion(u8, u8),
    #[error("section byte count {declared} disagrees with its content ({actual})")]
    SectionSize { declared: usize, actual: usize },
}

//! The UDP robot-link protocol (docs/robot-link-protocol.md): the datagram
//! layout (`wire`), the shared key and its MAC (`key`), and the
//! authenticated session each end keeps (`session`).

mod key;
mod session;
mod wire;

pub use key::{LinkKey, TAG_BYTES};
pub use session::{
    Admitted, Initiator, MAX_AGE_NS, MAX_CONFIRM_AGE_NS, MAX_PENDING, OFFSET_WINDOW_NS, Opened, Received, Refusal,
    RefusalCounter, Responder, Session, Window,
};
pub use wire::{
    Datagram, DecodeError, FLAG_AUTHENTICATED, HEADER_BYTES, Header, Kind, MAGIC, MAX_JOINTS, NONCE_BYTES, Nonce,
    Payload, RobotStatus, decode, decode_with, encode, encode_with, peek,
};

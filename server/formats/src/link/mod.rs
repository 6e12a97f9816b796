//! The UDP robot-link protocol (docs/robot-link-protocol.md): the datagram
//! layout (`wire`), the shared key and its MAC (`key`), and the
//! authenticated session each end keeps once the handshake is done
//! (`handshake`; one `Epoch` per session of the link).

mod handshake;
mod key;
mod wire;

pub use handshake::{
    Admitted, Epoch, Initiator, MAX_AGE_NS, MAX_CONFIRM_AGE_NS, MAX_PENDING, OFFSET_WINDOW_NS, Opened, Received,
    Refusal, RefusalCounter, Responder, Window,
};
pub use key::{LinkKey, TAG_BYTES};
pub use wire::{
    Datagram, DecodeError, FLAG_AUTHENTICATED, HEADER_BYTES, Header, Kind, MAGIC, MAX_JOINTS, NONCE_BYTES, Nonce,
    Payload, RobotStatus, decode, decode_with, encode, encode_with, peek,
};

//! The command channel: requests to the server (connect, the bitstream
//! switch, model definitions) and their answers.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use ilc_formats::natnet::{
    ModelDefinitions, NAT_RESPONSE, NAT_UNRECOGNIZED_REQUEST, Response, Version, bitstream_command, decode_response,
    encode_request, encode_request_model_definitions, message_id,
};

use crate::mocap::source::MocapError;

/// Sends `datagram` up to ten times until a reply of message `expect`
/// arrives (other datagrams, e.g. frames, are skipped); `None` if none did.
pub(super) fn request(
    socket: &UdpSocket,
    server: SocketAddr,
    datagram: &[u8],
    expect: u16,
    buf: &mut [u8],
) -> Option<Vec<u8>> {
    for _ in 0..10 {
        socket.send_to(datagram, server).ok()?;
        let deadline = Instant::now() + Duration::from_millis(200);
        while Instant::now() < deadline {
            if let Ok((n, _)) = socket.recv_from(buf) {
                match message_id(&buf[..n]) {
                    Some(id) if id == expect => return Some(buf[..n].to_vec()),
                    // The server does not know the request: asking again will not help.
                    Some(NAT_UNRECOGNIZED_REQUEST) if expect == NAT_RESPONSE => {
                        return Some(buf[..n].to_vec());
                    }
                    _ => {}
                }
            }
        }
    }
    None
}

/// `Bitstream,x.y`, as the SDK does when the server streams another version
/// than the one wanted; the server's answer is checked, and the version it
/// then reports (`Bitstream` query) must be the one asked for.
pub(super) fn switch_bitstream(
    socket: &UdpSocket,
    server: SocketAddr,
    wanted: Version,
    streamed: Version,
    buf: &mut [u8],
) -> Result<(), MocapError> {
    let refused = |why: String| {
        MocapError::Io(format!(
            "the server streams NatNet {streamed} and did not switch to the forced {wanted}: {why}"
        ))
    };
    let answer = |command: &str, buf: &mut [u8]| -> Result<Response, MocapError> {
        let reply = request(socket, server, &encode_request(command), NAT_RESPONSE, buf)
            .ok_or_else(|| refused(format!("no answer to `{command}`")))?;
        if message_id(&reply) == Some(NAT_UNRECOGNIZED_REQUEST) {
            return Err(refused(format!("`{command}` is not a request it knows")));
        }
        decode_response(&reply).map_err(|e| refused(format!("its answer did not decode: {e}")))
    };
    match answer(&bitstream_command(wanted), buf)? {
        Response::Code(0) => {}
        Response::Code(c) => return Err(refused(format!("it answered code {c}"))),
        text @ Response::Text(_) if text.bitstream() == Some(wanted) => return Ok(()),
        Response::Text(t) => return Err(refused(format!("it answered `{t}`"))),
    }
    match answer("Bitstream", buf) {
        Ok(r) => match r.bitstream() {
            Some(now) if now == wanted => Ok(()),
            Some(now) => Err(refused(format!("it now reports {now}"))),
            // A server that does not report its bitstream: its "done" stands.
            None => Ok(()),
        },
        Err(e) => {
            tracing::warn!(version = %wanted, error = %e, "the server switched the stream but would not confirm it");
            Ok(())
        }
    }
}

pub(super) fn rigid_body_names(defs: &ModelDefinitions) -> String {
    if defs.rigid_bodies.is_empty() {
        return "none".into();
    }
    let names: Vec<String> = defs
        .rigid_bodies
        .iter()
        .map(|b| format!("`{}` (id {})", b.name, b.id))
        .collect();
    names.join(", ")
}

/// The receive thread's way back to the server's command port: model
/// definitions are requested again when the tracked models change.
pub(super) struct Requests {
    pub(super) socket: UdpSocket,
    pub(super) server: SocketAddr,
    pub(super) last_model_request: Option<Instant>,
    /// Multicast: frames come to the data socket and replies to this one,
    /// which the receive thread then reads between frames (unicast: one
    /// socket carries both).
    pub(super) replies_apart: bool,
}

impl Requests {
    /// At most every 200 ms: a change is flagged on many frames in a row.
    pub(super) fn model_definitions(&mut self) {
        if self
            .last_model_request
            .is_some_and(|t| t.elapsed() < Duration::from_millis(200))
        {
            return;
        }
        self.last_model_request = Some(Instant::now());
        if let Err(e) = self.socket.send_to(&encode_request_model_definitions(), self.server) {
            tracing::warn!(error = %e, "could not request NatNet model definitions");
        }
    }
}

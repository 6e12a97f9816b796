//! The command channel's messages: connect, server info, keep-alive,
//! requests and their responses (`Bitstream,x.y`).

use super::reader::Reader;
use super::{
    NAT_CONNECT, NAT_KEEPALIVE, NAT_REQUEST, NAT_REQUEST_MODELDEF, NAT_RESPONSE, NAT_SERVERINFO,
    NAT_UNRECOGNIZED_REQUEST, PacketError, Version,
};

#[derive(Debug, Clone, PartialEq)]
pub struct ServerInfo {
    pub app_name: String,
    pub app_version: [u8; 4],
    pub natnet_version: [u8; 4],
    pub clock_frequency_hz: u64,
    pub data_port: u16,
    pub multicast: bool,
    pub multicast_group: [u8; 4],
}

fn name_field(name: &str) -> [u8; 256] {
    let mut out = [0u8; 256];
    let b = name.as_bytes();
    let n = b.len().min(255);
    out[..n].copy_from_slice(&b[..n]);
    out
}

/// Payload bytes of the SDK's NAT_CONNECT: a 264-byte name block, a zero,
/// the requested version (4 bytes) and padding, then the terminating NUL.
const CONNECT_PAYLOAD: usize = 271;
/// Where the requested stream version sits in the connect payload.
const CONNECT_VERSION_AT: usize = 265;

/// A short client or server message: id, payload size, payload.
fn message(id: u16, payload: &[u8]) -> Vec<u8> {
    let mut o = Vec::with_capacity(4 + payload.len());
    o.extend_from_slice(&id.to_le_bytes());
    o.extend_from_slice(&(payload.len() as u16).to_le_bytes());
    o.extend_from_slice(payload);
    o
}

/// NAT_CONNECT as the SDK clients send it: the client's name, then the
/// requested stream version in the connect bytes (zeros: the server's own).
pub fn encode_connect(client: &str, requested: Option<Version>) -> Vec<u8> {
    let mut payload = [0u8; CONNECT_PAYLOAD];
    payload[..256].copy_from_slice(&name_field(client));
    if let Some(v) = requested {
        payload[CONNECT_VERSION_AT] = v.0;
        payload[CONNECT_VERSION_AT + 1] = v.1;
    }
    message(NAT_CONNECT, &payload)
}

/// The stream version a NAT_CONNECT asks for; `None` when it asks for the
/// server's own (zeros, or an older client's shorter connect).
pub fn connect_requested_version(datagram: &[u8]) -> Option<Version> {
    let payload = datagram.get(4..)?;
    let v = payload.get(CONNECT_VERSION_AT..CONNECT_VERSION_AT + 2)?;
    (v != [0, 0]).then_some(Version(v[0], v[1]))
}

/// NAT_REQUEST: a NUL-terminated command string, e.g. `Bitstream,3.1`.
pub fn encode_request(command: &str) -> Vec<u8> {
    message(NAT_REQUEST, &[command.as_bytes(), &[0]].concat())
}

/// The command string of a NAT_REQUEST.
pub fn decode_request(datagram: &[u8]) -> Result<String, PacketError> {
    let mut r = Reader::new(datagram);
    let id = r.u16()?;
    if id != NAT_REQUEST {
        return Err(PacketError::UnexpectedMessage(id));
    }
    let _n = r.u16()?;
    r.cstr()
}

/// NAT_REQUEST_MODELDEF: no payload.
pub fn encode_request_model_definitions() -> Vec<u8> {
    message(NAT_REQUEST_MODELDEF, &[])
}

/// NAT_UNRECOGNIZED_REQUEST: a server's answer to a request it does not know.
pub fn encode_unrecognized_request() -> Vec<u8> {
    message(NAT_UNRECOGNIZED_REQUEST, &[])
}

/// What a server answers to a NAT_REQUEST: a 4-byte code (0 = done) or text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Response {
    Code(i32),
    Text(String),
}

impl Response {
    /// `Bitstream,x.y`: the version the server now streams, when it says so.
    pub fn bitstream(&self) -> Option<Version> {
        match self {
            Response::Text(t) => t.strip_prefix("Bitstream,").and_then(Version::parse),
            Response::Code(_) => None,
        }
    }
}

pub fn encode_response(response: &Response) -> Vec<u8> {
    match response {
        Response::Code(c) => message(NAT_RESPONSE, &c.to_le_bytes()),
        Response::Text(t) => message(NAT_RESPONSE, &[t.as_bytes(), &[0]].concat()),
    }
}

/// A NAT_RESPONSE: exactly 4 payload bytes are a code, anything else text
/// (the SDK's rule).
pub fn decode_response(datagram: &[u8]) -> Result<Response, PacketError> {
    let mut r = Reader::new(datagram);
    let id = r.u16()?;
    if id != NAT_RESPONSE {
        return Err(PacketError::UnexpectedMessage(id));
    }
    let n = r.u16()?;
    if n == 4 {
        return Ok(Response::Code(r.i32()?));
    }
    // Text: up to the first NUL, or to the end when a server omits it.
    let rest = &datagram[r.at..];
    let end = rest.iter().position(|&c| c == 0).unwrap_or(rest.len());
    Ok(Response::Text(String::from_utf8_lossy(&rest[..end]).into_owned()))
}

/// The `Bitstream,x.y` command that switches a unicast stream's version.
pub fn bitstream_command(v: Version) -> String {
    format!("Bitstream,{v}")
}

pub fn encode_keepalive() -> Vec<u8> {
    message(NAT_KEEPALIVE, &[])
}

/// Message id of a datagram, if it has a header.
pub fn message_id(datagram: &[u8]) -> Option<u16> {
    (datagram.len() >= 4).then(|| u16::from_le_bytes([datagram[0], datagram[1]]))
}

pub fn encode_server_info(info: &ServerInfo) -> Vec<u8> {
    let mut o = Vec::with_capacity(4 + 279);
    o.extend_from_slice(&NAT_SERVERINFO.to_le_bytes());
    o.extend_from_slice(&0u16.to_le_bytes());
    o.extend_from_slice(&name_field(&info.app_name));
    o.extend_from_slice(&info.app_version);
    o.extend_from_slice(&info.natnet_version);
    o.extend_from_slice(&info.clock_frequency_hz.to_le_bytes());
    o.extend_from_slice(&info.data_port.to_le_bytes());
    o.push(u8::from(info.multicast));
    o.extend_from_slice(&info.multicast_group);
    let n = (o.len() - 4) as u16;
    o[2..4].copy_from_slice(&n.to_le_bytes());
    o
}

pub fn decode_server_info(datagram: &[u8]) -> Result<ServerInfo, PacketError> {
    let mut r = Reader::new(datagram);
    let id = r.u16()?;
    if id != NAT_SERVERINFO {
        return Err(PacketError::UnexpectedMessage(id));
    }
    let _n = r.u16()?;
    let name = r.take(256)?;
    let end = name.iter().position(|&c| c == 0).unwrap_or(256);
    let app_name = String::from_utf8_lossy(&name[..end]).into_owned();
    let app_version: [u8; 4] = r.take(4)?.try_into().expect("4");
    let natnet_version: [u8; 4] = r.take(4)?.try_into().expect("4");
    let clock_frequency_hz = r.u64()?;
    let data_port = r.u16()?;
    let multicast = r.take(1)?[0] != 0;
    let multicast_group: [u8; 4] = r.take(4)?.try_into().expect("4");
    Ok(ServerInfo {
        app_name,
        app_version,
        natnet_version,
        clock_frequency_hz,
        data_port,
        multicast,
        multicast_group,
    })
}

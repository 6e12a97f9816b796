//! NatNet 3.x / 4.x packets: the frame of mocap data, server info, connect,
//! keep-alive, command requests and responses (`Bitstream,x.y`), and model
//! definitions. Layout as published in the NatNet SDK's PacketClient and
//! Python client; all little-endian. Decoding is bounds-checked: a truncated or malformed
//! datagram is an error value, never a panic or a huge allocation.

mod definitions;

pub use definitions::{
    MarkerSetDescription, ModelDefinitions, RigidBodyDescription, RigidBodyMarker, decode_model_definitions,
    encode_model_definitions,
};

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

#[derive(Debug, Clone, PartialEq)]
pub struct RigidBody {
    pub id: i32,
    pub position: [f32; 3],
    /// (qx, qy, qz, qw)
    pub orientation: [f32; 4],
    pub mean_error: f32,
    /// Params bit 0: tracked in this frame.
    pub tracking_valid: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct LabeledMarker {
    /// Asset id in the high 16 bits, member id in the low 16 (or point-cloud id).
    pub id: i32,
    pub position: [f32; 3],
    pub size: f32,
    /// Params bit 0: occluded in this frame.
    pub occluded: bool,
    pub residual: f32,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct Frame {
    pub frame_number: i32,
    pub rigid_bodies: Vec<RigidBody>,
    pub labeled_markers: Vec<LabeledMarker>,
    pub timestamp_s: f64,
    /// High-resolution clock ticks (see the server's clock frequency).
    pub camera_mid_exposure: u64,
    pub camera_data_received: u64,
    pub transmit: u64,
    pub params: u16,
    /// Departures from the published layout that were accepted.
    pub tolerated: Tolerated,
}

/// What the decoder accepted although the layout says otherwise, as
/// OptiTrack's own clients do, so that a Motive build that differs a little
/// still streams. The client counts each case.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Tolerated {
    /// The frame ended without its end-of-data tag.
    pub missing_end_tag: bool,
    /// A sized section (4.1+) declared records longer than the layout's
    /// (fields added by a newer Motive): each was read at the declared
    /// stride, its known fields first.
    pub longer_records: bool,
}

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

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn new(b: &'a [u8]) -> Reader<'a> {
        Reader { b, at: 0 }
    }
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], PacketError> {
        if self.b.len() - self.at < n {
            return Err(PacketError::Truncated {
                at: self.at,
                needed: n,
                len: self.b.len(),
            });
        }
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    fn i32(&mut self) -> Result<i32, PacketError> {
        Ok(i32::from_le_bytes(self.take(4)?.try_into().expect("4")))
    }
    fn u32(&mut self) -> Result<u32, PacketError> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4")))
    }
    fn u16(&mut self) -> Result<u16, PacketError> {
        Ok(u16::from_le_bytes(self.take(2)?.try_into().expect("2")))
    }
    fn u64(&mut self) -> Result<u64, PacketError> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8")))
    }
    fn f32(&mut self) -> Result<f32, PacketError> {
        Ok(f32::from_le_bytes(self.take(4)?.try_into().expect("4")))
    }
    fn f64(&mut self) -> Result<f64, PacketError> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().expect("8")))
    }
    /// A count of records of at least `min_record` bytes: refuses counts the
    /// remaining bytes cannot hold, before anything is allocated.
    fn count(&mut self, min_record: usize) -> Result<usize, PacketError> {
        let at = self.at;
        let n = self.i32()?;
        let n = usize::try_from(n).map_err(|_| PacketError::Truncated {
            at,
            needed: usize::MAX,
            len: self.b.len(),
        })?;
        let needed = n.saturating_mul(min_record.max(1));
        if needed > self.b.len() - self.at {
            return Err(PacketError::Truncated {
                at: self.at,
                needed,
                len: self.b.len(),
            });
        }
        Ok(n)
    }
    fn cstr(&mut self) -> Result<String, PacketError> {
        let rest = &self.b[self.at..];
        let end = rest.iter().position(|&c| c == 0).ok_or(PacketError::Truncated {
            at: self.at,
            needed: rest.len() + 1,
            len: self.b.len(),
        })?;
        let s = String::from_utf8_lossy(&rest[..end]).into_owned();
        self.at += end + 1;
        Ok(s)
    }
    /// 4.1+: the byte count that follows a section's count.
    fn section_size(&mut self, v: Version) -> Result<Option<usize>, PacketError> {
        if v.has_sizes() {
            Ok(Some(self.u32()? as usize))
        } else {
            Ok(None)
        }
    }
    fn skip_sized(&mut self, size: Option<usize>) -> Result<bool, PacketError> {
        match size {
            Some(n) => {
                self.take(n)?;
                Ok(true)
            }
            None => Ok(false),
        }
    }
}

fn rigid_body(r: &mut Reader<'_>) -> Result<RigidBody, PacketError> {
    let id = r.i32()?;
    let position = [r.f32()?, r.f32()?, r.f32()?];
    let orientation = [r.f32()?, r.f32()?, r.f32()?, r.f32()?];
    let mean_error = r.f32()?;
    let params = r.u16()?;
    Ok(RigidBody {
        id,
        position,
        orientation,
        mean_error,
        tracking_valid: params & 1 != 0,
    })
}

const RIGID_BODY_BYTES: usize = 4 + 28 + 4 + 2;
const LABELED_MARKER_BYTES: usize = 4 + 12 + 4 + 2 + 4;

fn channels(r: &mut Reader<'_>) -> Result<(), PacketError> {
    let _id = r.i32()?;
    let n_channels = r.count(4)?;
    for _ in 0..n_channels {
        let n_frames = r.count(4)?;
        r.take(4 * n_frames)?;
    }
    Ok(())
}

/// Decodes a whole datagram holding a frame of data.
pub fn decode_frame(datagram: &[u8], v: Version) -> Result<Frame, PacketError> {
    if v < Version(3, 0) {
        return Err(PacketError::UnsupportedVersion(v.0, v.1));
    }
    let mut r = Reader::new(datagram);
    let id = r.u16()?;
    let declared = r.u16()? as usize;
    if id != NAT_FRAMEOFDATA {
        return Err(PacketError::UnexpectedMessage(id));
    }
    if declared != datagram.len() - 4 {
        return Err(PacketError::LengthMismatch {
            declared,
            actual: datagram.len() - 4,
        });
    }
    let mut f = Frame {
        frame_number: r.i32()?,
        ..Frame::default()
    };

    // Marker sets: name, then markers.
    let n = r.count(5)?;
    let size = r.section_size(v)?;
    if !r.skip_sized(size)? {
        for _ in 0..n {
            r.cstr()?;
            let m = r.count(12)?;
            r.take(12 * m)?;
        }
    }
    // Legacy unlabeled markers.
    let n = r.count(12)?;
    let size = r.section_size(v)?;
    if !r.skip_sized(size)? {
        r.take(12 * n)?;
    }
    // Rigid bodies: always parsed, and checked against the declared size.
    let n = r.count(RIGID_BODY_BYTES)?;
    let size = r.section_size(v)?;
    let stride = record_stride(size, n, RIGID_BODY_BYTES, &mut f.tolerated)?;
    for _ in 0..n {
        let start = r.at;
        f.rigid_bodies.push(rigid_body(&mut r)?);
        r.take(stride - (r.at - start))?;
    }
    // Skeletons.
    let n = r.count(8)?;
    let size = r.section_size(v)?;
    if !r.skip_sized(size)? {
        for _ in 0..n {
            let _id = r.i32()?;
            let m = r.count(RIGID_BODY_BYTES)?;
            for _ in 0..m {
                rigid_body(&mut r)?;
            }
        }
    }
    // Assets (4.1+), always sized.
    if v.has_sizes() {
        let _n = r.count(0)?;
        let size = r.section_size(v)?;
        r.skip_sized(size)?;
    }
    // Labeled markers.
    let n = r.count(LABELED_MARKER_BYTES)?;
    let size = r.section_size(v)?;
    let stride = record_stride(size, n, LABELED_MARKER_BYTES, &mut f.tolerated)?;
    for _ in 0..n {
        let start = r.at;
        let id = r.i32()?;
        let position = [r.f32()?, r.f32()?, r.f32()?];
        let size = r.f32()?;
        let params = r.u16()?;
        let residual = r.f32()?;
        f.labeled_markers.push(LabeledMarker {
            id,
            position,
            size,
            occluded: params & 1 != 0,
            residual,
        });
        r.take(stride - (r.at - start))?;
    }
    // Force plates and devices share a layout.
    for _ in 0..2 {
        let n = r.count(8)?;
        let size = r.section_size(v)?;
        if !r.skip_sized(size)? {
            for _ in 0..n {
                channels(&mut r)?;
            }
        }
    }
    // Suffix.
    let _timecode = r.u32()?;
    let _subframe = r.u32()?;
    f.timestamp_s = r.f64()?;
    f.camera_mid_exposure = r.u64()?;
    f.camera_data_received = r.u64()?;
    f.transmit = r.u64()?;
    if v.has_sizes() {
        let _precision_s = r.u32()?;
        let _precision_frac = r.u32()?;
    }
    f.params = r.u16()?;
    if r.at == r.b.len() {
        f.tolerated.missing_end_tag = true;
    } else {
        let _eod = r.i32()?;
    }
    Ok(f)
}

/// The bytes per record of a section: the layout's, or (4.1+) the declared
/// size divided evenly among the records when that is longer. A declared
/// size shorter than the layout, or one that does not divide, is an error:
/// the fields needed are not intact.
fn record_stride(
    size: Option<usize>,
    n: usize,
    layout: usize,
    tolerated: &mut Tolerated,
) -> Result<usize, PacketError> {
    let Some(declared) = size else {
        return Ok(layout);
    };
    if n == 0 || declared == n * layout {
        return if declared == 0 || n > 0 {
            Ok(layout)
        } else {
            Err(PacketError::SectionSize { declared, actual: 0 })
        };
    }
    if declared % n == 0 && declared / n > layout {
        tolerated.longer_records = true;
        Ok(declared / n)
    } else {
        Err(PacketError::SectionSize {
            declared,
            actual: n * layout,
        })
    }
}

fn put_i32(o: &mut Vec<u8>, v: i32) {
    o.extend_from_slice(&v.to_le_bytes());
}
fn put_f32(o: &mut Vec<u8>, v: f32) {
    o.extend_from_slice(&v.to_le_bytes());
}

/// Encodes a frame as Motive streams it (empty marker sets, skeletons,
/// assets, force plates and devices).
pub fn encode_frame(f: &Frame, v: Version) -> Vec<u8> {
    let mut o = vec![0u8; 4];
    put_i32(&mut o, f.frame_number);
    let empty = |o: &mut Vec<u8>| {
        put_i32(o, 0);
        if v.has_sizes() {
            put_i32(o, 0);
        }
    };
    empty(&mut o); // marker sets
    empty(&mut o); // legacy markers
    let mut rb = Vec::new();
    for b in &f.rigid_bodies {
        put_i32(&mut rb, b.id);
        for x in b.position.iter().chain(&b.orientation) {
            put_f32(&mut rb, *x);
        }
        put_f32(&mut rb, b.mean_error);
        rb.extend_from_slice(&u16::from(b.tracking_valid).to_le_bytes());
    }
    put_i32(&mut o, f.rigid_bodies.len() as i32);
    if v.has_sizes() {
        put_i32(&mut o, rb.len() as i32);
    }
    o.extend_from_slice(&rb);
    empty(&mut o); // skeletons
    if v.has_sizes() {
        empty(&mut o); // assets
    }
    let mut lm = Vec::new();
    for m in &f.labeled_markers {
        put_i32(&mut lm, m.id);
        for x in &m.position {
            put_f32(&mut lm, *x);
        }
        put_f32(&mut lm, m.size);
        lm.extend_from_slice(&u16::from(m.occluded).to_le_bytes());
        put_f32(&mut lm, m.residual);
    }
    put_i32(&mut o, f.labeled_markers.len() as i32);
    if v.has_sizes() {
        put_i32(&mut o, lm.len() as i32);
    }
    o.extend_from_slice(&lm);
    empty(&mut o); // force plates
    empty(&mut o); // devices
    o.extend_from_slice(&0u32.to_le_bytes());
    o.extend_from_slice(&0u32.to_le_bytes());
    o.extend_from_slice(&f.timestamp_s.to_le_bytes());
    o.extend_from_slice(&f.camera_mid_exposure.to_le_bytes());
    o.extend_from_slice(&f.camera_data_received.to_le_bytes());
    o.extend_from_slice(&f.transmit.to_le_bytes());
    if v.has_sizes() {
        o.extend_from_slice(&0u32.to_le_bytes());
        o.extend_from_slice(&0u32.to_le_bytes());
    }
    o.extend_from_slice(&f.params.to_le_bytes());
    put_i32(&mut o, 0);
    let n = (o.len() - 4) as u16;
    o[0..2].copy_from_slice(&NAT_FRAMEOFDATA.to_le_bytes());
    o[2..4].copy_from_slice(&n.to_le_bytes());
    o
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

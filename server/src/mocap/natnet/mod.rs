//! OptiTrack Motive streaming over NatNet 3.x/4.x: the console's client.
//!
//! Unicast: the client sends NAT_CONNECT to the server's command port (with
//! the forced stream version in the connect bytes, as the SDK clients do),
//! learns the NatNet version and clock from NAT_SERVERINFO, switches the
//! stream with `Bitstream,x.y` when the server did not take the connect
//! bytes (checking its answer), receives frames on the same socket, and sends
//! NAT_KEEPALIVE every second. Multicast: frames are read from the data port
//! joined to the group. A rigid body named in Motive is found through the
//! model definitions, requested at connect and again whenever a frame says
//! the tracked models changed. The pose comes from one rigid
//! body (its tracking-valid flag respected) or from three labeled markers by
//! a least-squares fit, then `base_from_world · world_from_body · body_from_tool`.
//! Capture time = arrival − (transmit − mid-exposure) on the console clock.
//! The packets themselves are decoded by `ilc_formats::natnet`.

use std::net::{Ipv4Addr, SocketAddr, ToSocketAddrs, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ilc_core::kinematics::{Pose, pose_from_xyz_quat};
use ilc_core::markers::fit_rigid;
use ilc_core::nalgebra::Vector3;
use serde::Deserialize;

use ilc_formats::natnet::{
    Frame, ModelDefinitions, NAT_FRAMEOFDATA, NAT_MODELDEF, NAT_RESPONSE, NAT_SERVERINFO, NAT_UNRECOGNIZED_REQUEST,
    PARAMS_MODELS_CHANGED, Response, ServerInfo, Version, bitstream_command, decode_frame, decode_model_definitions,
    decode_response, decode_server_info, encode_connect, encode_keepalive, encode_request,
    encode_request_model_definitions, message_id,
};

use super::placement::{Offset, Placement, UpAxis};
use super::source::{MocapError, MocapFrame, MocapHealth, MocapSource};

fn default_command_port() -> u16 {
    1510
}
fn default_data_port() -> u16 {
    1511
}
fn default_rate() -> f64 {
    120.0
}

/// `[server.mocap]` with `kind = "natnet"`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NatNetConfig {
    /// Motive's address.
    pub server: String,
    #[serde(default = "default_command_port")]
    pub command_port: u16,
    /// Multicast group (e.g. "239.255.42.99"); unicast when absent.
    #[serde(default)]
    pub multicast_group: Option<String>,
    /// The IPv4 address of the interface to join the group on (the one
    /// facing Motive); by default the system's choice. "127.0.0.1" keeps a
    /// local test on the loopback interface.
    #[serde(default)]
    pub multicast_interface: Option<String>,
    #[serde(default = "default_data_port")]
    pub data_port: u16,
    /// Force a NatNet version ("3.1", "4.1"); by default the server's.
    #[serde(default)]
    pub version: Option<String>,
    /// Take the pose from the rigid body of this name in Motive (found
    /// through the model definitions) ...
    #[serde(default)]
    pub rigid_body: Option<String>,
    /// ... or of this streaming id ...
    #[serde(default)]
    pub rigid_body_id: Option<i32>,
    /// ... or fit it to these labeled markers, at these body-frame positions (m).
    #[serde(default)]
    pub marker_ids: Option<Vec<i32>>,
    #[serde(default)]
    pub marker_positions_m: Option<Vec<[f64; 3]>>,
    /// The tool frame in the rigid-body frame.
    #[serde(default)]
    pub body_from_tool: Offset,
    /// Registration: the mocap world frame in the robot base frame.
    #[serde(default)]
    pub base_from_world: Offset,
    /// The mocap world's vertical axis. Motive's default world is Y-up; with
    /// `"y"` poses are first turned so that its Y becomes Z (+90° about X),
    /// and `base_from_world` then describes a Z-up world.
    #[serde(default)]
    pub up_axis: UpAxis,
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
}

impl NatNetConfig {
    /// Unicast from `server:command_port`, pose from rigid body `id`, no
    /// offsets, the server's own NatNet version.
    pub fn rigid_body(server: &str, command_port: u16, id: i32) -> NatNetConfig {
        NatNetConfig {
            server: server.into(),
            command_port,
            multicast_group: None,
            multicast_interface: None,
            data_port: default_data_port(),
            version: None,
            rigid_body: None,
            rigid_body_id: Some(id),
            marker_ids: None,
            marker_positions_m: None,
            body_from_tool: Offset::default(),
            base_from_world: Offset::default(),
            up_axis: UpAxis::default(),
            rate_hz: default_rate(),
        }
    }

    /// Where the tool and the mocap world sit.
    pub fn placement(&self) -> Placement {
        Placement {
            body_from_tool: self.body_from_tool.clone(),
            base_from_world: self.base_from_world.clone(),
            up_axis: self.up_axis,
        }
    }
}

/// What the client received, counted since it connected.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NatNetCounters {
    /// Frames decoded.
    pub frames: u64,
    /// Datagrams that did not decode (dropped).
    pub malformed: u64,
    /// Frames accepted without their end-of-data tag.
    pub missing_end_tag: u64,
    /// Frames whose records were longer than the layout's (read at the declared stride).
    pub longer_records: u64,
    /// Why the last malformed datagram did not decode.
    pub last_error: Option<String>,
    /// Model definitions received (at connect, and after each change).
    pub model_definitions: u64,
    /// Datagrams from another address than the configured server's,
    /// dropped unread (anyone on the network can send to the data port).
    pub foreign: u64,
}

struct Shared {
    frames: Vec<MocapFrame>,
    counters: NatNetCounters,
    /// Arrival of the last decoded frame.
    last_arrival: Option<Instant>,
    /// Arrival of the first of the frames without a pose since the last with one.
    untracked_since: Option<Instant>,
    last_malformed: Option<Instant>,
    /// Arrivals over the last second, for the measured rate.
    recent: std::collections::VecDeque<Instant>,
    untracked: u64,
    latency_s: Option<f64>,
}

/// Silence for longer than this, in a trial, aborts it.
const SILENCE: Duration = Duration::from_millis(500);
/// Frames without the tool for longer than this abort a trial.
const UNTRACKED: Duration = Duration::from_secs(1);

enum Source {
    RigidBody(i32),
    /// A rigid body by name, and its id in the latest model definitions
    /// (`None` while the name is in none).
    Named {
        name: String,
        id: Option<i32>,
    },
    Markers {
        ids: Vec<i32>,
        body: Vec<Vector3<f64>>,
    },
}

/// The console's NatNet client.
pub struct NatNetClient {
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
    rate_hz: f64,
    description: String,
    /// `(base_from_world, body_from_tool)`, as configured.
    registration: (Pose, Pose),
    /// Where frames arrive (the command socket's address when unicast).
    data_address: SocketAddr,
    pub version: Version,
}

fn io(e: std::io::Error) -> MocapError {
    MocapError::Io(e.to_string())
}

impl NatNetClient {
    pub fn connect(config: &NatNetConfig) -> Result<NatNetClient, MocapError> {
        let mut source = match (
            &config.rigid_body,
            &config.rigid_body_id,
            &config.marker_ids,
            &config.marker_positions_m,
        ) {
            (Some(name), None, None, _) => Source::Named {
                name: name.clone(),
                id: None,
            },
            (None, Some(id), None, _) => Source::RigidBody(*id),
            (None, None, Some(ids), Some(pos)) if ids.len() == pos.len() && ids.len() >= 3 => Source::Markers {
                ids: ids.clone(),
                body: pos.iter().map(|p| Vector3::from(*p)).collect(),
            },
            _ => {
                return Err(MocapError::Io(
                    "give one of rigid_body (its name in Motive), rigid_body_id, or marker_ids with as many (≥ 3) marker_positions_m".into(),
                ));
            }
        };
        let server: SocketAddr = (config.server.as_str(), config.command_port)
            .to_socket_addrs()
            .map_err(io)?
            .next()
            .ok_or_else(|| MocapError::Io(format!("cannot resolve {}", config.server)))?;
        let command = UdpSocket::bind("0.0.0.0:0").map_err(io)?;
        command.set_read_timeout(Some(Duration::from_millis(200))).map_err(io)?;
        let wanted = config
            .version
            .as_deref()
            .map(|v| Version::parse(v).ok_or_else(|| MocapError::Io(format!("bad NatNet version `{v}`"))))
            .transpose()?;
        // Handshake: learn the server's version and clock.
        let mut buf = vec![0u8; 65536];
        let info = request(
            &command,
            server,
            &encode_connect("ilc-console", wanted),
            NAT_SERVERINFO,
            &mut buf,
        )
        .ok_or_else(|| MocapError::Io(format!("no NatNet server answered at {server}")))?;
        let info: ServerInfo = decode_server_info(&info).map_err(|e| MocapError::Io(e.to_string()))?;
        let streamed = Version(info.natnet_version[0], info.natnet_version[1]);
        let version = match wanted {
            Some(w) if w != streamed => {
                if config.multicast_group.is_some() {
                    return Err(MocapError::Io(format!(
                        "the server streams NatNet {streamed} to its multicast group and version {w} is forced; \
                         the stream version can be switched only for unicast (set Motive's to {w}, or drop `version`)"
                    )));
                }
                switch_bitstream(&command, server, w, streamed, &mut buf)?;
                w
            }
            Some(w) => w,
            None => streamed,
        };
        if version < Version(3, 0) {
            return Err(MocapError::Io(format!(
                "NatNet {version} is too old; 3.0 or later is needed"
            )));
        }
        let mut definitions = 0;
        if let Source::Named { name, id } = &mut source {
            let reply = request(
                &command,
                server,
                &encode_request_model_definitions(),
                NAT_MODELDEF,
                &mut buf,
            )
            .ok_or_else(|| MocapError::Io(format!("{server} sent no model definitions to find `{name}` in")))?;
            let defs = decode_model_definitions(&reply, version)
                .map_err(|e| MocapError::Io(format!("model definitions did not decode: {e}")))?;
            definitions += 1;
            *id = Some(defs.rigid_body_id(name).ok_or_else(|| {
                MocapError::Io(format!(
                    "Motive streams no rigid body named `{name}` (it has: {})",
                    rigid_body_names(&defs)
                ))
            })?);
        }
        let clock_hz = info.clock_frequency_hz;
        let shared = Arc::new(Mutex::new(Shared {
            frames: Vec::new(),
            counters: NatNetCounters {
                model_definitions: definitions,
                ..NatNetCounters::default()
            },
            last_arrival: None,
            untracked_since: None,
            last_malformed: None,
            recent: std::collections::VecDeque::new(),
            untracked: 0,
            latency_s: None,
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let convert = Converter {
            source,
            body_from_tool: config.body_from_tool.pose(),
            base_from_world: config.placement().registration(),
            clock_hz,
            version,
        };
        let requests = Requests {
            socket: command.try_clone().map_err(io)?,
            server,
            last_model_request: None,
            replies_apart: config.multicast_group.is_some(),
        };
        if requests.replies_apart {
            // Read between frames, so never waited on.
            requests.socket.set_nonblocking(true).map_err(io)?;
        }
        let data = match &config.multicast_group {
            None => command.try_clone().map_err(io)?,
            Some(group) => {
                let g: Ipv4Addr = group
                    .parse()
                    .map_err(|_| MocapError::Io(format!("bad multicast group `{group}`")))?;
                let interface: Ipv4Addr = match &config.multicast_interface {
                    None => Ipv4Addr::UNSPECIFIED,
                    Some(i) => i
                        .parse()
                        .map_err(|_| MocapError::Io(format!("bad multicast interface `{i}`")))?,
                };
                let s = UdpSocket::bind(("0.0.0.0", config.data_port)).map_err(io)?;
                s.join_multicast_v4(&g, &interface).map_err(io)?;
                s.set_read_timeout(Some(Duration::from_millis(200))).map_err(io)?;
                s
            }
        };
        // A burst of junk must not fill the buffer before the thread drains it.
        crate::socket_options::set_receive_buffer(&data);
        let data_address = data.local_addr().map_err(io)?;
        let mut threads = Vec::new();
        {
            let shared = shared.clone();
            let stop = stop.clone();
            threads.push(
                std::thread::Builder::new()
                    .name("natnet-rx".into())
                    .spawn(move || receive(data, server.ip(), requests, convert, shared, stop))
                    .map_err(io)?,
            );
        }
        {
            let stop = stop.clone();
            threads.push(
                std::thread::Builder::new()
                    .name("natnet-keepalive".into())
                    .spawn(move || {
                        while !stop.load(Ordering::Relaxed) {
                            let _ = command.send_to(&encode_keepalive(), server);
                            for _ in 0..10 {
                                if stop.load(Ordering::Relaxed) {
                                    return;
                                }
                                std::thread::sleep(Duration::from_millis(100));
                            }
                        }
                    })
                    .map_err(io)?,
            );
        }
        let mode = config
            .multicast_group
            .as_ref()
            .map(|g| {
                let on = config.multicast_interface.as_deref().unwrap_or("the default interface");
                format!("multicast {g}:{} on {on}", config.data_port)
            })
            .unwrap_or_else(|| "unicast".into());
        Ok(NatNetClient {
            shared,
            stop,
            threads,
            rate_hz: config.rate_hz,
            registration: config.placement().poses(),
            description: format!("natnet {version} {mode} from {server} ({})", info.app_name),
            data_address,
            version,
        })
    }

    /// The local address frames arrive at.
    pub fn data_address(&self) -> SocketAddr {
        self.data_address
    }

    /// Frames received, datagrams that did not decode, and what was tolerated.
    pub fn counters(&self) -> NatNetCounters {
        self.shared.lock().expect("natnet lock").counters.clone()
    }
}

/// Sends `datagram` up to ten times until a reply of message `expect`
/// arrives (other datagrams, e.g. frames, are skipped); `None` if none did.
fn request(socket: &UdpSocket, server: SocketAddr, datagram: &[u8], expect: u16, buf: &mut [u8]) -> Option<Vec<u8>> {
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
fn switch_bitstream(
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

fn rigid_body_names(defs: &ModelDefinitions) -> String {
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
struct Requests {
    socket: UdpSocket,
    server: SocketAddr,
    last_model_request: Option<Instant>,
    /// Multicast: frames come to the data socket and replies to this one,
    /// which the receive thread then reads between frames (unicast: one
    /// socket carries both).
    replies_apart: bool,
}

impl Requests {
    /// At most every 200 ms: a change is flagged on many frames in a row.
    fn model_definitions(&mut self) {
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

struct Converter {
    source: Source,
    body_from_tool: Pose,
    base_from_world: Pose,
    clock_hz: u64,
    version: Version,
}

/// The world pose of rigid body `id` in frame `f`, if it is there, tracked and finite.
fn rigid_body_pose(f: &Frame, id: i32) -> Option<Pose> {
    let rb = f.rigid_bodies.iter().find(|b| b.id == id)?;
    if !rb.tracking_valid {
        return None;
    }
    let p = rb.position.map(f64::from);
    let q = rb.orientation.map(f64::from);
    if !p.iter().chain(&q).all(|v| v.is_finite()) {
        return None;
    }
    let norm = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if norm.is_nan() || norm <= 0.5 {
        return None;
    }
    pose_from_xyz_quat(p, [q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm]).ok()
}

impl Converter {
    fn pose(&self, f: &Frame) -> Option<Pose> {
        let world_from_body = match &self.source {
            Source::RigidBody(id) => rigid_body_pose(f, *id)?,
            Source::Named { id, .. } => rigid_body_pose(f, (*id)?)?,
            Source::Markers { ids, body } => {
                let measured: Option<Vec<Vector3<f64>>> = ids
                    .iter()
                    .map(|id| {
                        f.labeled_markers
                            .iter()
                            .find(|m| m.id == *id && !m.occluded)
                            .map(|m| Vector3::from(m.position.map(f64::from)))
                            // A NaN marker is no marker: the frame is invalid.
                            .filter(|v| v.iter().all(|c| c.is_finite()))
                    })
                    .collect();
                fit_rigid(body, &measured?).ok()?.world_from_body
            }
        };
        let pose = self.base_from_world * world_from_body * self.body_from_tool;
        let finite = pose
            .translation
            .vector
            .iter()
            .chain(pose.rotation.coords.iter())
            .all(|v| v.is_finite());
        finite.then_some(pose)
    }

    fn latency_s(&self, f: &Frame) -> f64 {
        if self.clock_hz == 0 || f.transmit < f.camera_mid_exposure {
            return 0.0;
        }
        (f.transmit - f.camera_mid_exposure) as f64 / self.clock_hz as f64
    }
}

fn receive(
    socket: UdpSocket,
    server: std::net::IpAddr,
    mut requests: Requests,
    mut convert: Converter,
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
) {
    let mut buf = vec![0u8; 65536];
    let mut foreign = 0u64;
    while !stop.load(Ordering::Relaxed) {
        if requests.replies_apart {
            while let Ok((n, from)) = requests.socket.recv_from(&mut buf) {
                if from.ip() != server {
                    shared.lock().expect("natnet lock").counters.foreign += 1;
                    continue;
                }
                if message_id(&buf[..n]) == Some(NAT_MODELDEF) {
                    model_definitions(&buf[..n], &mut convert, &shared);
                }
            }
        }
        let Ok((n, from)) = socket.recv_from(&mut buf) else {
            continue;
        };
        let arrival = Instant::now();
        // Frames only from the server the config names: a forged frame would
        // move the measured tool, and so the learned command. Junk is
        // counted without the lock the control thread reads frames under.
        if from.ip() != server {
            foreign += 1;
            if foreign >= 1024 {
                shared.lock().expect("natnet lock").counters.foreign += std::mem::take(&mut foreign);
            }
            continue;
        }
        match message_id(&buf[..n]) {
            Some(NAT_FRAMEOFDATA) => {}
            Some(NAT_MODELDEF) => {
                model_definitions(&buf[..n], &mut convert, &shared);
                continue;
            }
            _ => continue,
        }
        let mut s = shared.lock().expect("natnet lock");
        s.counters.foreign += std::mem::take(&mut foreign);
        match decode_frame(&buf[..n], convert.version) {
            Ok(f) => {
                if f.params & PARAMS_MODELS_CHANGED != 0 && matches!(convert.source, Source::Named { .. }) {
                    requests.model_definitions();
                }
                let latency_s = convert.latency_s(&f);
                let capture_time_s = crate::clock::seconds_at(arrival) - latency_s;
                // Between trials nobody polls: keep the last few seconds only.
                if s.frames.len() > 8192 {
                    s.frames.drain(..4096);
                }
                let pose = convert.pose(&f);
                if pose.is_some() {
                    s.untracked_since = None;
                } else {
                    s.untracked += 1;
                    s.untracked_since.get_or_insert(arrival);
                }
                s.frames.push(MocapFrame { capture_time_s, pose });
                s.counters.frames += 1;
                s.counters.missing_end_tag += u64::from(f.tolerated.missing_end_tag);
                s.counters.longer_records += u64::from(f.tolerated.longer_records);
                s.last_arrival = Some(arrival);
                s.latency_s = Some(latency_s);
                s.recent.push_back(arrival);
                while s
                    .recent
                    .front()
                    .is_some_and(|t| arrival.duration_since(*t) > Duration::from_secs(1))
                {
                    s.recent.pop_front();
                }
            }
            Err(e) => {
                s.counters.malformed += 1;
                s.counters.last_error = Some(e.to_string());
                s.last_malformed = Some(arrival);
            }
        }
    }
}

/// New model definitions: the named rigid body's id follows them.
fn model_definitions(datagram: &[u8], convert: &mut Converter, shared: &Mutex<Shared>) {
    let mut s = shared.lock().expect("natnet lock");
    match decode_model_definitions(datagram, convert.version) {
        Ok(defs) => {
            s.counters.model_definitions += 1;
            if let Source::Named { name, id } = &mut convert.source {
                let now = defs.rigid_body_id(name);
                if now != *id {
                    match now {
                        Some(n) => tracing::info!(rigid_body = %name, id = n, "the rigid body's streaming id changed"),
                        None => tracing::warn!(rigid_body = %name, "the rigid body is no longer in Motive's models"),
                    }
                }
                *id = now;
            }
        }
        Err(e) => {
            s.counters.malformed += 1;
            s.counters.last_error = Some(format!("model definitions: {e}"));
        }
    }
}

impl MocapSource for NatNetClient {
    fn poll(&mut self) -> Result<Vec<MocapFrame>, MocapError> {
        let mut s = self.shared.lock().expect("natnet lock");
        if let Some(t) = s.last_arrival
            && t.elapsed() > SILENCE
        {
            // Silence, or a stream of packets that do not decode?
            return Err(match (s.last_malformed, &s.counters.last_error) {
                (Some(m), Some(e)) if m.elapsed() < SILENCE => MocapError::Malformed(e.clone()),
                _ => MocapError::Silent,
            });
        }
        if s.untracked_since.is_some_and(|t| t.elapsed() > UNTRACKED) {
            return Err(MocapError::Untracked);
        }
        Ok(std::mem::take(&mut s.frames))
    }
    fn health(&self) -> MocapHealth {
        let s = self.shared.lock().expect("natnet lock");
        let now = Instant::now();
        MocapHealth {
            rate_hz: s
                .recent
                .iter()
                .filter(|t| now.duration_since(**t) <= Duration::from_secs(1))
                .count() as f64,
            frames: s.counters.frames,
            untracked_frames: s.untracked,
            malformed: s.counters.malformed,
            foreign: s.counters.foreign,
            tolerated: s.counters.missing_end_tag + s.counters.longer_records,
            last_error: s.counters.last_error.clone(),
            latency_ms: s.latency_s.map(|l| l * 1e3),
            last_frame_age_ms: s.last_arrival.map(|t| now.duration_since(t).as_secs_f64() * 1e3),
            topic: None,
        }
    }
    fn rate_hz(&self) -> f64 {
        self.rate_hz
    }
    fn registration(&self) -> (Pose, Pose) {
        self.registration
    }
    fn describe(&self) -> String {
        self.description.clone()
    }
}

impl Drop for NatNetClient {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

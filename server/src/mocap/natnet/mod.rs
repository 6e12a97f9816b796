//! OptiTrack Motive streaming over NatNet 3.x/4.x: the console's client.
//!
//! Unicast: the client sends NAT_CONNECT to the server's command port, learns
//! the NatNet version and clock from NAT_SERVERINFO, receives frames on the
//! same socket, and sends NAT_KEEPALIVE every second. Multicast: frames are
//! read from the data port joined to the group. The pose comes from one rigid
//! body (its tracking-valid flag respected) or from three labeled markers by
//! a least-squares fit, then `base_from_world · world_from_body · body_from_tool`.
//! Capture time = arrival − (transmit − mid-exposure) on the console clock.
//! The packets themselves are decoded by `ilc_formats::natnet`.

use std::net::{Ipv4Addr, SocketAddr, ToSocketAddrs, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ilc_core::kinematics::{Pose, pose_from_xyz_quat, pose_from_xyz_rpy};
use ilc_core::markers::fit_rigid;
use ilc_core::nalgebra::Vector3;
use serde::Deserialize;

use ilc_formats::natnet::{
    Frame, NAT_FRAMEOFDATA, NAT_SERVERINFO, Version, decode_frame, decode_server_info, encode_connect,
    encode_keepalive, message_id,
};

use super::source::{MocapError, MocapFrame, MocapHealth, MocapSource};

#[derive(Debug, Clone, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct Offset {
    #[serde(default)]
    pub xyz: [f64; 3],
    #[serde(default)]
    pub rpy: [f64; 3],
}

impl Offset {
    pub fn pose(&self) -> Pose {
        pose_from_xyz_rpy(self.xyz, self.rpy)
    }
}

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
    /// Take the pose from this rigid body ...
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
            rigid_body_id: Some(id),
            marker_ids: None,
            marker_positions_m: None,
            body_from_tool: Offset::default(),
            base_from_world: Offset::default(),
            up_axis: UpAxis::default(),
            rate_hz: default_rate(),
        }
    }

    /// `base_from_world`, with the turn from a Y-up world first.
    pub fn registration(&self) -> Pose {
        match self.up_axis {
            UpAxis::Z => self.base_from_world.pose(),
            UpAxis::Y => {
                self.base_from_world.pose() * pose_from_xyz_rpy([0.0; 3], [std::f64::consts::FRAC_PI_2, 0.0, 0.0])
            }
        }
    }
}

/// `up_axis`: which axis of the mocap world points up.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    Y,
    #[default]
    Z,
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
    Markers { ids: Vec<i32>, body: Vec<Vector3<f64>> },
}

/// The console's NatNet client.
pub struct NatNetClient {
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
    rate_hz: f64,
    description: String,
    pub version: Version,
}

fn io(e: std::io::Error) -> MocapError {
    MocapError::Io(e.to_string())
}

impl NatNetClient {
    pub fn connect(config: &NatNetConfig) -> Result<NatNetClient, MocapError> {
        let source = match (&config.rigid_body_id, &config.marker_ids, &config.marker_positions_m) {
            (Some(id), None, _) => Source::RigidBody(*id),
            (None, Some(ids), Some(pos)) if ids.len() == pos.len() && ids.len() >= 3 => Source::Markers {
                ids: ids.clone(),
                body: pos.iter().map(|p| Vector3::from(*p)).collect(),
            },
            _ => {
                return Err(MocapError::Io(
                    "give either rigid_body_id, or marker_ids with as many (≥ 3) marker_positions_m".into(),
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
        let mut info = None;
        for _ in 0..10 {
            command
                .send_to(&encode_connect("ilc-console", wanted.unwrap_or(Version(4, 1))), server)
                .map_err(io)?;
            if let Ok((n, _)) = command.recv_from(&mut buf)
                && message_id(&buf[..n]) == Some(NAT_SERVERINFO)
            {
                info = Some(decode_server_info(&buf[..n]).map_err(|e| MocapError::Io(e.to_string()))?);
                break;
            }
        }
        let info = info.ok_or_else(|| MocapError::Io(format!("no NatNet server answered at {server}")))?;
        let version = wanted.unwrap_or(Version(info.natnet_version[0], info.natnet_version[1]));
        if version < Version(3, 0) {
            return Err(MocapError::Io(format!(
                "NatNet {}.{} is too old; 3.0 or later is needed",
                version.0, version.1
            )));
        }
        let clock_hz = info.clock_frequency_hz;
        let shared = Arc::new(Mutex::new(Shared {
            frames: Vec::new(),
            counters: NatNetCounters::default(),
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
            base_from_world: config.registration(),
            clock_hz,
            version,
        };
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
        let mut threads = Vec::new();
        {
            let shared = shared.clone();
            let stop = stop.clone();
            threads.push(
                std::thread::Builder::new()
                    .name("natnet-rx".into())
                    .spawn(move || receive(data, convert, shared, stop))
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
            description: format!(
                "natnet {}.{} {} from {server} ({})",
                version.0, version.1, mode, info.app_name
            ),
            version,
        })
    }

    /// Frames received, datagrams that did not decode, and what was tolerated.
    pub fn counters(&self) -> NatNetCounters {
        self.shared.lock().expect("natnet lock").counters.clone()
    }
}

struct Converter {
    source: Source,
    body_from_tool: Pose,
    base_from_world: Pose,
    clock_hz: u64,
    version: Version,
}

impl Converter {
    fn pose(&self, f: &Frame) -> Option<Pose> {
        let world_from_body = match &self.source {
            Source::RigidBody(id) => {
                let rb = f.rigid_bodies.iter().find(|b| b.id == *id)?;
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
                pose_from_xyz_quat(p, [q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm]).ok()?
            }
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

fn receive(socket: UdpSocket, convert: Converter, shared: Arc<Mutex<Shared>>, stop: Arc<AtomicBool>) {
    let mut buf = vec![0u8; 65536];
    while !stop.load(Ordering::Relaxed) {
        let Ok((n, _)) = socket.recv_from(&mut buf) else {
            continue;
        };
        let arrival = Instant::now();
        if message_id(&buf[..n]) != Some(NAT_FRAMEOFDATA) {
            continue;
        }
        let mut s = shared.lock().expect("natnet lock");
        match decode_frame(&buf[..n], convert.version) {
            Ok(f) => {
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
            tolerated: s.counters.missing_end_tag + s.counters.longer_records,
            last_error: s.counters.last_error.clone(),
            latency_ms: s.latency_s.map(|l| l * 1e3),
            last_frame_age_ms: s.last_arrival.map(|t| now.duration_since(t).as_secs_f64() * 1e3),
        }
    }
    fn rate_hz(&self) -> f64 {
        self.rate_hz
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

//! The client: connecting, its threads, and the pose source it is.

use std::net::{Ipv4Addr, SocketAddr, ToSocketAddrs, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ilc_core::kinematics::Pose;
use ilc_core::nalgebra::Vector3;

use ilc_formats::natnet::{
    NAT_MODELDEF, NAT_SERVERINFO, ServerInfo, Version, decode_model_definitions, decode_server_info, encode_connect,
    encode_keepalive, encode_request_model_definitions,
};

use super::commands::{Requests, request, rigid_body_names, switch_bitstream};
use super::config::NatNetConfig;
use super::receive::{Converter, receive};
use super::{NatNetCounters, SILENCE, Shared, Source, UNTRACKED};
use crate::mocap::source::{MocapError, MocapFrame, MocapHealth, MocapSource};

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

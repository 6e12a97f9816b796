//! `ilc-console robot-sim`: the simulated robot as its own process, speaking
//! the UDP robot-link protocol and (optionally) streaming its motion capture
//! as NatNet, so the console's real-hardware paths run end to end. It is also
//! the reference for robot-side implementers.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use ilc_core::nalgebra::Point3;

use super::world::{SimLink, SimMocap};
use crate::clock::{Pacer, RealTime};
use crate::mocap::MocapSource;
use crate::robot::RobotLink;
use ilc_formats::link::{LinkKey, Payload, Received, Refusal, RefusalCounter, Responder, RobotStatus};
use ilc_formats::natnet::{self, Frame, LabeledMarker, RigidBody, ServerInfo, Version};

/// The robot holds if the console is silent for this long: the protocol
/// allows 100 ms; holding at 80 leaves the loop's period and a scheduling
/// delay inside it, so its states say holding from 100 ms on (R3).
const CONSOLE_TIMEOUT: Duration = Duration::from_millis(80);
/// Unicast NatNet clients are dropped without a keep-alive for this long.
const CLIENT_TIMEOUT: Duration = Duration::from_secs(5);
/// The socket is drained every period, for at most this share of it: junk
/// costs a size and magic check each (the session's epoch and address
/// next, the tag last), so a keyed datagram is never queued behind it,
/// and a flood beyond that rate still cannot keep the loop from its
/// silence check and its state.
const DRAIN_SHARE_OF_PERIOD: f64 = 0.5;
/// The link counters are printed at most this often, when they changed.
const COUNTS_INTERVAL: Duration = Duration::from_millis(200);

/// What robot-sim's end of the link accepted and refused, printed to
/// stdout as one JSON line (`{"robot_link": {...}}`) whenever it changes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct RobotLinkCounts {
    /// Sessions confirmed by the console.
    pub sessions: u64,
    pub hellos: u64,
    pub commands_applied: u64,
    /// Seq not above the newest of the session.
    pub replayed: u64,
    /// Epoch of no active or pending session.
    pub foreign_session: u64,
    pub stale: u64,
    pub unauthenticated: u64,
    /// A datagram of the active session from another address than its console's.
    pub stray: u64,
    pub malformed: u64,
}

impl RobotLinkCounts {
    fn refused(&mut self, r: &Refusal) {
        let counter = match r.counter() {
            RefusalCounter::Replayed => &mut self.replayed,
            RefusalCounter::ForeignSession => &mut self.foreign_session,
            RefusalCounter::Stale => &mut self.stale,
            RefusalCounter::Unauthenticated => &mut self.unauthenticated,
            RefusalCounter::Stray => &mut self.stray,
            RefusalCounter::Malformed => &mut self.malformed,
        };
        *counter += 1;
    }
}

pub struct NatNetStream {
    pub bind: String,
    /// The version streamed unless a unicast client asks for another (its
    /// connect bytes, or `Bitstream,x.y`); the multicast stream's.
    pub version: Version,
    pub rigid_body_id: i32,
    /// The rigid body's name in the model definitions.
    pub rigid_body_name: String,
    pub multicast: Option<SocketAddr>,
    /// Marker positions in the tool frame, streamed as labeled markers 1..n.
    pub markers_in_tool_m: Vec<[f64; 3]>,
    /// The mocap world robot-sim streams in (identity: the robot's base),
    /// for registration tests: the console must find it, not be told it.
    pub base_from_world: ilc_core::kinematics::Pose,
    /// Where the streamed rigid body sits relative to the tool.
    pub body_from_tool: ilc_core::kinematics::Pose,
}

struct NatNetServer {
    socket: UdpSocket,
    config: NatNetStream,
    clients: Vec<Client>,
    frame_number: i32,
}

/// A unicast client: where it is, when it was last heard, what it is streamed.
struct Client {
    addr: SocketAddr,
    seen: Instant,
    version: Version,
}

/// The stream versions robot-sim can serve.
fn servable(v: Version) -> bool {
    (Version(3, 0)..=Version(4, 1)).contains(&v)
}

impl NatNetServer {
    fn poll_requests(&mut self) {
        let mut buf = [0u8; 2048];
        while let Ok((n, from)) = self.socket.recv_from(&mut buf) {
            let datagram = &buf[..n];
            match natnet::message_id(datagram) {
                Some(natnet::NAT_CONNECT) => {
                    // The connect bytes choose the stream, as in Motive.
                    let version = natnet::connect_requested_version(datagram)
                        .filter(|v| servable(*v))
                        .unwrap_or(self.config.version);
                    self.touch(from).version = version;
                    let info = ServerInfo {
                        app_name: "ilc-console robot-sim".into(),
                        app_version: [0, 1, 0, 0],
                        natnet_version: [version.0, version.1, 0, 0],
                        clock_frequency_hz: 1_000_000_000,
                        data_port: self.socket.local_addr().map(|a| a.port()).unwrap_or(0),
                        multicast: self.config.multicast.is_some(),
                        multicast_group: match self.config.multicast {
                            Some(SocketAddr::V4(a)) => a.ip().octets(),
                            _ => [0; 4],
                        },
                    };
                    let _ = self.socket.send_to(&natnet::encode_server_info(&info), from);
                }
                Some(natnet::NAT_KEEPALIVE) => {
                    self.touch(from);
                }
                Some(natnet::NAT_REQUEST) => {
                    let reply = match natnet::decode_request(datagram) {
                        Ok(command) => self.command(from, &command),
                        Err(_) => natnet::Response::Code(-1),
                    };
                    let _ = self.socket.send_to(&natnet::encode_response(&reply), from);
                }
                Some(natnet::NAT_REQUEST_MODELDEF) => {
                    let version = self.touch(from).version;
                    let _ = self
                        .socket
                        .send_to(&natnet::encode_model_definitions(&self.definitions(), version), from);
                }
                _ => {}
            }
        }
        self.clients.retain(|c| c.seen.elapsed() < CLIENT_TIMEOUT);
    }

    /// `Bitstream` reports the client's stream version, `Bitstream,x.y`
    /// switches it (0 = done, 1 = a version robot-sim cannot serve).
    fn command(&mut self, from: SocketAddr, command: &str) -> natnet::Response {
        let client = self.touch(from);
        match command.split_once(',') {
            None if command == "Bitstream" => natnet::Response::Text(natnet::bitstream_command(client.version)),
            Some(("Bitstream", v)) => match Version::parse(v).filter(|v| servable(*v)) {
                Some(v) => {
                    client.version = v;
                    natnet::Response::Code(0)
                }
                None => natnet::Response::Code(1),
            },
            _ => natnet::Response::Code(-1),
        }
    }

    fn definitions(&self) -> natnet::ModelDefinitions {
        let markers: Vec<natnet::RigidBodyMarker> = self
            .config
            .markers_in_tool_m
            .iter()
            .enumerate()
            .map(|(i, m)| natnet::RigidBodyMarker {
                offset: m.map(|c| c as f32),
                label: 0,
                name: format!("Marker{}", i + 1),
            })
            .collect();
        let name = self.config.rigid_body_name.clone();
        natnet::ModelDefinitions {
            marker_sets: vec![natnet::MarkerSetDescription {
                name: name.clone(),
                markers: markers.iter().map(|m| m.name.clone()).collect(),
            }],
            rigid_bodies: vec![natnet::RigidBodyDescription {
                name,
                id: self.config.rigid_body_id,
                parent_id: -1,
                offset: [0.0; 3],
                markers,
            }],
            stopped_at_type: None,
        }
    }

    fn touch(&mut self, from: SocketAddr) -> &mut Client {
        let at = match self.clients.iter().position(|c| c.addr == from) {
            Some(i) => i,
            None => {
                self.clients.push(Client {
                    addr: from,
                    seen: Instant::now(),
                    version: self.config.version,
                });
                self.clients.len() - 1
            }
        };
        let c = &mut self.clients[at];
        c.seen = Instant::now();
        c
    }

    fn send(&mut self, frame: &crate::mocap::MocapFrame, now_s: f64) {
        self.frame_number += 1;
        let ns = |s: f64| (s.max(0.0) * 1e9) as u64;
        let world_from_base = self.config.base_from_world.inverse();
        let (rigid_bodies, labeled_markers) = match frame.pose {
            Some(tool) => {
                let p = world_from_base * tool * self.config.body_from_tool.inverse();
                let t = p.translation.vector;
                let q = p.rotation.coords;
                let rb = RigidBody {
                    id: self.config.rigid_body_id,
                    position: [t.x as f32, t.y as f32, t.z as f32],
                    orientation: [q.x as f32, q.y as f32, q.z as f32, q.w as f32],
                    mean_error: 0.0001,
                    tracking_valid: true,
                };
                let markers = self
                    .config
                    .markers_in_tool_m
                    .iter()
                    .enumerate()
                    .map(|(i, m)| {
                        let w = world_from_base * tool * Point3::from(*m);
                        LabeledMarker {
                            id: (self.config.rigid_body_id << 16) | (i as i32 + 1),
                            position: [w.x as f32, w.y as f32, w.z as f32],
                            size: 0.012,
                            occluded: false,
                            residual: 0.0001,
                        }
                    })
                    .collect();
                (vec![rb], markers)
            }
            None => (
                vec![RigidBody {
                    id: self.config.rigid_body_id,
                    position: [0.0; 3],
                    orientation: [0.0, 0.0, 0.0, 1.0],
                    mean_error: 0.0,
                    tracking_valid: false,
                }],
                Vec::new(),
            ),
        };
        let f = Frame {
            frame_number: self.frame_number,
            rigid_bodies,
            labeled_markers,
            timestamp_s: frame.capture_time_s,
            camera_mid_exposure: ns(frame.capture_time_s),
            camera_data_received: ns(frame.capture_time_s),
            transmit: ns(now_s),
            params: 0,
            tolerated: Default::default(),
        };
        for c in &self.clients {
            let _ = self.socket.send_to(&natnet::encode_frame(&f, c.version), c.addr);
        }
        if let Some(m) = self.config.multicast {
            let _ = self.socket.send_to(&natnet::encode_frame(&f, self.config.version), m);
        }
    }
}

/// Runs the simulated robot in real time until `stop` returns true.
pub fn serve_robot(
    mut link: SimLink,
    mut mocap: SimMocap,
    bind: &str,
    natnet: Option<NatNetStream>,
    key: Option<LinkKey>,
    stop: &dyn Fn() -> bool,
) -> std::io::Result<()> {
    let socket = UdpSocket::bind(bind)?;
    socket.set_nonblocking(true)?;
    crate::socket_options::set_receive_buffer(&socket);
    let mut natnet = match natnet {
        Some(config) => {
            let s = UdpSocket::bind(&config.bind)?;
            s.set_nonblocking(true)?;
            if let Some(SocketAddr::V4(_)) = config.multicast {
                s.set_multicast_loop_v4(true)?;
                // Bound to one address (127.0.0.1 in tests): multicast leaves
                // by that interface only, and a loopback one never leaves the host.
                if let SocketAddr::V4(local) = s.local_addr()?
                    && !local.ip().is_unspecified()
                {
                    crate::socket_options::set_multicast_interface(&s, *local.ip())?;
                    if local.ip().is_loopback() {
                        s.set_multicast_ttl_v4(0)?;
                    }
                }
            }
            Some(NatNetServer {
                socket: s,
                config,
                clients: Vec::new(),
                frame_number: 0,
            })
        }
        None => None,
    };
    let period = link.period_s();
    let mut pacer = RealTime::new();
    let clock = Instant::now();
    // A new secret per run: a restarted robot knows no earlier session.
    let mut secret = [0u8; 32];
    getrandom::fill(&mut secret).map_err(|e| std::io::Error::other(e.to_string()))?;
    let mut session = Responder::new(key, &secret);
    let mut counts = RobotLinkCounts::default();
    let mut printed = (RobotLinkCounts::default(), Instant::now());
    let mut last_heard = Instant::now() - CONSOLE_TIMEOUT * 2;
    let mut last_command: Option<(u64, Vec<f64>)> = None;
    let mut holding = true;
    let mut buf = [0u8; 4096];
    while !stop() {
        pacer.wait_period(period);
        let drain_until = Instant::now() + Duration::from_secs_f64(period * DRAIN_SHARE_OF_PERIOD);
        while Instant::now() < drain_until {
            let Ok((n, from)) = socket.recv_from(&mut buf) else {
                break;
            };
            let arrival_ns = clock.elapsed().as_nanos() as u64;
            let received = session.open(&buf[..n], from, arrival_ns);
            let (datagram, new_session) = match received {
                Ok(Received::Hello { reply }) => {
                    counts.hellos += 1;
                    let _ = socket.send_to(&reply, from);
                    continue;
                }
                Ok(Received::Datagram {
                    datagram, new_session, ..
                }) => (datagram, new_session),
                Err(refusal) => {
                    counts.refused(&refusal);
                    continue;
                }
            };
            last_heard = Instant::now();
            if new_session {
                // Nothing of an earlier session is applied: hold until this
                // session's first command.
                counts.sessions += 1;
                last_command = None;
                holding = true;
                let _ = link.hold();
            }
            match datagram.payload {
                Payload::Command { positions } if positions.len() == link.joint_count() => {
                    counts.commands_applied += 1;
                    last_command = Some((datagram.seq, positions));
                    holding = false;
                }
                Payload::Hold => {
                    holding = true;
                    let _ = link.hold();
                }
                Payload::Heartbeat | Payload::Confirm { .. } => {}
                _ => counts.malformed += 1,
            }
        }
        if last_heard.elapsed() > CONSOLE_TIMEOUT && !holding {
            holding = true;
            let _ = link.hold();
        }
        match (&last_command, holding) {
            (Some((seq, q)), false) => {
                let _ = link.send(*seq, q);
            }
            _ => mocap.wait(period),
        }
        let state = link.state().expect("the simulator always has a state");
        let payload = Payload::State {
            ack_seq: last_command.as_ref().map_or(0, |c| c.0),
            status: if holding {
                RobotStatus::Holding
            } else {
                RobotStatus::Tracking
            },
            positions: state.positions,
        };
        if let Some((peer, bytes)) = session.seal(payload, clock.elapsed().as_nanos() as u64) {
            let _ = socket.send_to(&bytes, peer);
        }
        if counts != printed.0 && printed.1.elapsed() >= COUNTS_INTERVAL {
            println!("{}", serde_json::json!({ "robot_link": counts }));
            printed = (counts, Instant::now());
        }
        if let Some(n) = &mut natnet {
            n.poll_requests();
            if let Ok(frames) = mocap.poll() {
                for f in frames {
                    n.send(&f, state.time_s);
                }
            }
        }
    }
    Ok(())
}

//! NatNet beyond frames: the connect bytes and `Bitstream,x.y` that force a
//! stream version, requests and responses, and model definitions through
//! which a rigid body is found by name, followed when Motive's models change.
//! Against fake Motives on loopback that each behave one way.

use std::net::{SocketAddr, UdpSocket};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use ilc_console::mocap::MocapSource;
use ilc_console::mocap::natnet::{NatNetClient, NatNetConfig};
use ilc_formats::natnet::{
    self, Frame, MarkerSetDescription, ModelDefinitions, PARAMS_MODELS_CHANGED, Response, RigidBody,
    RigidBodyDescription, RigidBodyMarker, ServerInfo, Version, decode_model_definitions, encode_frame,
    encode_model_definitions,
};

#[test]
fn connect_bytes_carry_the_requested_version_where_the_sdk_puts_them() {
    let c = natnet::encode_connect("ilc-console", Some(Version(3, 1)));
    // Header, then the SDK's 271 payload bytes: name block, version at 265.
    assert_eq!(c.len(), 4 + 271);
    assert_eq!(u16::from_le_bytes([c[2], c[3]]), 271);
    assert_eq!(&c[4..15], b"ilc-console");
    assert_eq!(&c[4 + 265..4 + 269], &[3, 1, 0, 0]);
    assert_eq!(natnet::connect_requested_version(&c), Some(Version(3, 1)));
    let own = natnet::encode_connect("ilc-console", None);
    assert_eq!(natnet::connect_requested_version(&own), None, "zeros: the server's own");
    // An older client's short connect asks for nothing.
    assert_eq!(natnet::connect_requested_version(&c[..200]), None);
}

#[test]
fn requests_and_responses_round_trip() {
    let r = natnet::encode_request("Bitstream,3.1");
    assert_eq!(natnet::message_id(&r), Some(natnet::NAT_REQUEST));
    assert_eq!(natnet::decode_request(&r).unwrap(), "Bitstream,3.1");
    assert!(natnet::decode_request(&r[..8]).is_err(), "no NUL: truncated");
    for response in [
        Response::Code(0),
        Response::Code(-1),
        Response::Text("Bitstream,4.1".into()),
    ] {
        assert_eq!(
            natnet::decode_response(&natnet::encode_response(&response)).unwrap(),
            response
        );
    }
    assert_eq!(Response::Text("Bitstream,4.1".into()).bitstream(), Some(Version(4, 1)));
    assert_eq!(Response::Code(0).bitstream(), None);
    assert!(natnet::decode_response(&[3, 0, 4, 0, 1]).is_err());
}

fn definitions() -> ModelDefinitions {
    let marker = |i: usize, x: f32| RigidBodyMarker {
        offset: [x, 0.0, 0.0],
        label: 0,
        name: format!("M{i}"),
    };
    ModelDefinitions {
        marker_sets: vec![MarkerSetDescription {
            name: "pen".into(),
            markers: vec!["M1".into(), "M2".into(), "M3".into()],
        }],
        rigid_bodies: vec![
            RigidBodyDescription {
                name: "pen".into(),
                id: 7,
                parent_id: -1,
                offset: [0.0; 3],
                markers: vec![marker(1, 0.01), marker(2, 0.02), marker(3, 0.03)],
            },
            RigidBodyDescription {
                name: "glass".into(),
                id: 3,
                parent_id: -1,
                offset: [0.1, 0.0, 0.0],
                markers: vec![],
            },
        ],
        stopped_at_type: None,
    }
}

#[test]
fn model_definitions_round_trip_in_the_3x_and_4x_layouts() {
    let defs = definitions();
    let v4 = encode_model_definitions(&defs, Version(4, 1));
    assert_eq!(decode_model_definitions(&v4, Version(4, 1)).unwrap(), defs);
    // 3.x carries no marker names: one byte fewer per marker, and empty names back.
    let v3 = encode_model_definitions(&defs, Version(3, 1));
    assert_eq!(v4.len() - v3.len(), 3 * 3);
    let back = decode_model_definitions(&v3, Version(3, 1)).unwrap();
    assert_eq!(back.rigid_body_id("glass"), Some(3));
    assert!(back.rigid_bodies[0].markers.iter().all(|m| m.name.is_empty()));
    assert_eq!(back.rigid_bodies[0].markers[2].offset, [0.03, 0.0, 0.0]);
    // Truncation anywhere is an error, never a panic.
    for cut in 5..v4.len() {
        assert!(
            decode_model_definitions(&v4[..cut], Version(4, 1)).is_err(),
            "cut at {cut}"
        );
    }
    // An asset (type 6) ends decoding as in the SDK, keeping what came before.
    let mut with_asset = v4.clone();
    let count = i32::from_le_bytes(with_asset[4..8].try_into().unwrap());
    with_asset[4..8].copy_from_slice(&(count + 1).to_le_bytes());
    with_asset.extend_from_slice(&6i32.to_le_bytes());
    with_asset.extend_from_slice(b"some asset\0");
    let partial = decode_model_definitions(&with_asset, Version(4, 1)).unwrap();
    assert_eq!(partial.stopped_at_type, Some(6));
    assert_eq!(partial.rigid_body_id("pen"), Some(7));
}

/// How a fake Motive answers a forced version.
#[derive(Clone, Copy)]
enum Forcing {
    /// It ignores the connect bytes and switches on `Bitstream,x.y`.
    Bitstream,
    /// It knows no `Bitstream` request.
    Unrecognized,
    /// It says done but keeps streaming its own version.
    Lies,
}

/// What a fake Motive heard.
#[derive(Debug, Default)]
struct Heard {
    connect_version: Option<Version>,
    requests: Vec<String>,
    model_requests: usize,
}

/// A fake Motive streaming `own` unicast: it answers the connect, requests
/// per `forcing` and model definitions with `models[k]` (k counts the
/// requests, the last one repeating), and streams `frames(model_index)`
/// every 5 ms for `stream_for`.
fn fake_motive(
    own: Version,
    forcing: Forcing,
    models: Vec<ModelDefinitions>,
    frames: impl Fn(usize) -> Vec<Frame> + Send + 'static,
    stream_for: Duration,
) -> (u16, mpsc::Receiver<Heard>) {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    socket.set_read_timeout(Some(Duration::from_millis(5))).unwrap();
    let port = socket.local_addr().unwrap().port();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut heard = Heard::default();
        let mut streaming = own;
        let mut client: Option<SocketAddr> = None;
        let mut buf = [0u8; 2048];
        let mut model = 0usize;
        let mut started: Option<Instant> = None;
        let deadline = Instant::now() + Duration::from_secs(20);
        while Instant::now() < deadline && started.is_none_or(|t| t.elapsed() < stream_for) {
            if let Ok((n, from)) = socket.recv_from(&mut buf) {
                let d = &buf[..n];
                match natnet::message_id(d) {
                    Some(natnet::NAT_CONNECT) => {
                        heard.connect_version = natnet::connect_requested_version(d);
                        client = Some(from);
                        let info = ServerInfo {
                            app_name: "Motive".into(),
                            app_version: [3, 1, 0, 0],
                            natnet_version: [own.0, own.1, 0, 0],
                            clock_frequency_hz: 1_000_000,
                            data_port: port,
                            multicast: false,
                            multicast_group: [0; 4],
                        };
                        socket.send_to(&natnet::encode_server_info(&info), from).unwrap();
                    }
                    Some(natnet::NAT_REQUEST) => {
                        let command = natnet::decode_request(d).unwrap();
                        heard.requests.push(command.clone());
                        let reply = match forcing {
                            Forcing::Unrecognized => natnet::encode_unrecognized_request(),
                            Forcing::Bitstream | Forcing::Lies => {
                                let response = match command.split_once(',') {
                                    Some(("Bitstream", v)) => {
                                        if matches!(forcing, Forcing::Bitstream) {
                                            streaming = Version::parse(v).unwrap();
                                        }
                                        Response::Code(0)
                                    }
                                    _ => Response::Text(natnet::bitstream_command(streaming)),
                                };
                                natnet::encode_response(&response)
                            }
                        };
                        socket.send_to(&reply, from).unwrap();
                    }
                    Some(natnet::NAT_REQUEST_MODELDEF) => {
                        heard.model_requests += 1;
                        model = (heard.model_requests - 1).min(models.len() - 1);
                        socket
                            .send_to(&encode_model_definitions(&models[model], streaming), from)
                            .unwrap();
                    }
                    _ => {}
                }
            }
            // Stream once the client has what it asked for at connect.
            if let Some(c) = client
                && (heard.model_requests > 0 || models.is_empty() || started.is_some())
            {
                started.get_or_insert_with(Instant::now);
                for f in frames(model) {
                    socket.send_to(&encode_frame(&f, streaming), c).unwrap();
                }
            }
        }
        let _ = tx.send(heard);
    });
    (port, rx)
}

fn body(id: i32, x: f32) -> RigidBody {
    RigidBody {
        id,
        position: [x, 0.0, 1.0],
        orientation: [0.0, 0.0, 0.0, 1.0],
        mean_error: 0.0,
        tracking_valid: true,
    }
}

fn frame(bodies: Vec<RigidBody>, params: u16) -> Frame {
    Frame {
        frame_number: 1,
        rigid_bodies: bodies,
        labeled_markers: vec![],
        timestamp_s: 0.0,
        camera_mid_exposure: 1000,
        camera_data_received: 2000,
        transmit: 3000,
        params,
        tolerated: Default::default(),
    }
}

/// Polls until `n` tool poses arrived, the stream ended (silence) or 5 s
/// passed, and returns their x.
fn poses_x(client: &mut NatNetClient, n: usize) -> Vec<f64> {
    let mut xs = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(5);
    while xs.len() < n && Instant::now() < deadline {
        let Ok(frames) = client.poll() else {
            break;
        };
        for f in frames {
            if let Some(p) = f.pose {
                xs.push(p.translation.vector.x);
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    xs
}

#[test]
fn a_forced_version_is_switched_with_bitstream_when_the_connect_bytes_are_ignored() {
    for (own, forced) in [(Version(4, 1), Version(3, 1)), (Version(3, 1), Version(4, 1))] {
        let (port, heard) = fake_motive(
            own,
            Forcing::Bitstream,
            vec![],
            |_| vec![frame(vec![body(1, 0.5)], 0)],
            Duration::from_millis(300),
        );
        let config = NatNetConfig {
            version: Some(forced.to_string()),
            ..NatNetConfig::rigid_body("127.0.0.1", port, 1)
        };
        let mut client = NatNetClient::connect(&config).unwrap();
        assert_eq!(client.version, forced);
        assert!(client.describe().contains(&format!("natnet {forced}")));
        // Frames now come in the forced layout and decode.
        assert!(poses_x(&mut client, 5).len() >= 5, "{own} → {forced}");
        let heard = heard.recv_timeout(Duration::from_secs(20)).unwrap();
        assert_eq!(heard.connect_version, Some(forced), "asked in the connect bytes first");
        assert_eq!(heard.requests[0], format!("Bitstream,{forced}"));
        assert_eq!(heard.requests[1], "Bitstream", "the switch is checked");
        assert_eq!(client.counters().malformed, 0);
    }
}

#[test]
fn a_server_that_will_not_switch_is_refused_at_connect_instead_of_dropping_every_frame() {
    for forcing in [Forcing::Unrecognized, Forcing::Lies] {
        let (port, _heard) = fake_motive(
            Version(4, 1),
            forcing,
            vec![],
            |_| vec![frame(vec![body(1, 0.5)], 0)],
            Duration::from_millis(100),
        );
        let config = NatNetConfig {
            version: Some("3.1".into()),
            ..NatNetConfig::rigid_body("127.0.0.1", port, 1)
        };
        let err = NatNetClient::connect(&config).err().expect("refused").to_string();
        assert!(
            err.contains("streams NatNet 4.1") && err.contains("did not switch to the forced 3.1"),
            "{err}"
        );
    }
}

#[test]
fn a_forced_version_is_not_switched_for_a_multicast_stream() {
    // The SDK switches the bitstream only for unicast: with multicast the
    // console refuses at connect rather than change every client's stream.
    let (port, heard) = fake_motive(
        Version(4, 1),
        Forcing::Bitstream,
        vec![],
        |_| vec![],
        Duration::from_millis(50),
    );
    let config = NatNetConfig {
        version: Some("3.1".into()),
        multicast_group: Some("239.255.42.99".into()),
        multicast_interface: Some("127.0.0.1".into()),
        ..NatNetConfig::rigid_body("127.0.0.1", port, 1)
    };
    let err = NatNetClient::connect(&config).err().expect("refused").to_string();
    assert!(err.contains("switched only for unicast"), "{err}");
    let heard = heard.recv_timeout(Duration::from_secs(20)).unwrap();
    assert!(heard.requests.is_empty(), "no Bitstream was sent: {:?}", heard.requests);
}

#[test]
fn a_rigid_body_is_found_by_name_and_followed_when_the_models_change() {
    for v in [Version(3, 1), Version(4, 1)] {
        let mut renumbered = definitions();
        renumbered.rigid_bodies[1].id = 9;
        // Model 0: glass is id 3; model 1: glass is id 9. Frames carry both
        // ids with different x, and the first frames under model 0 say the
        // models changed.
        let (port, heard) = fake_motive(
            v,
            Forcing::Bitstream,
            vec![definitions(), renumbered],
            |model| match model {
                0 => vec![frame(
                    vec![body(7, 0.1), body(3, 0.3), body(9, 0.9)],
                    PARAMS_MODELS_CHANGED,
                )],
                _ => vec![frame(vec![body(7, 0.1), body(3, 0.3), body(9, 0.9)], 0)],
            },
            Duration::from_millis(600),
        );
        let config = NatNetConfig {
            rigid_body: Some("glass".into()),
            rigid_body_id: None,
            ..NatNetConfig::rigid_body("127.0.0.1", port, 0)
        };
        let mut client = NatNetClient::connect(&config).unwrap();
        let xs = poses_x(&mut client, 60);
        assert!(!xs.is_empty(), "{v}");
        // Glass first at id 3 (x 0.3), then at id 9 (x 0.9) once the
        // definitions were requested again; never pen's 0.1.
        assert!((xs[0] - 0.3).abs() < 1e-6, "{v}: {:?}", &xs[..3]);
        assert!((xs.last().unwrap() - 0.9).abs() < 1e-6, "{v}: followed the new id");
        assert!(xs.iter().all(|x| (x - 0.1).abs() > 1e-3));
        let heard = heard.recv_timeout(Duration::from_secs(20)).unwrap();
        assert!(heard.model_requests >= 2, "requested at connect and on change");
        assert!(client.counters().model_definitions >= 2);
    }
}

#[test]
fn an_unknown_rigid_body_name_is_refused_with_the_names_motive_has() {
    let (port, _heard) = fake_motive(
        Version(4, 1),
        Forcing::Bitstream,
        vec![definitions()],
        |_| vec![],
        Duration::from_millis(50),
    );
    let config = NatNetConfig {
        rigid_body: Some("cup".into()),
        rigid_body_id: None,
        ..NatNetConfig::rigid_body("127.0.0.1", port, 0)
    };
    let err = NatNetClient::connect(&config).err().expect("refused").to_string();
    assert!(
        err.contains("no rigid body named `cup`") && err.contains("`pen` (id 7)") && err.contains("`glass` (id 3)"),
        "{err}"
    );
    // Naming both a rigid body and an id is ambiguous.
    let both = NatNetConfig {
        rigid_body: Some("pen".into()),
        ..NatNetConfig::rigid_body("127.0.0.1", port, 7)
    };
    assert!(NatNetClient::connect(&both).is_err());
}

//! NatNet: frames built by hand to the published layout (PacketClient), for
//! 3.x, 4.0 and 4.1, including the sections the console skips; truncated and
//! malformed datagrams; and the client against a fake Motive on loopback.

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use ilc_console::mocap::MocapSource;
use ilc_console::mocap::natnet::{NatNetClient, NatNetConfig};
use ilc_console::mocap::{Offset, UpAxis};
use ilc_core::kinematics::pose_from_xyz_quat;
use ilc_core::nalgebra::Vector3;
use ilc_formats::natnet::{
    self, Frame, LabeledMarker, PacketError, RigidBody, ServerInfo, Version, decode_frame, encode_frame,
};

/// A frame of data written field by field, independent of the console's encoder.
fn handmade(v: Version) -> Vec<u8> {
    handmade_with(v, 0)
}

/// As [`handmade`], with `extra` unknown bytes after each rigid body and
/// labeled marker (what a newer Motive adding fields would send).
fn handmade_with(v: Version, extra: usize) -> Vec<u8> {
    let sized = v >= Version(4, 1);
    let mut b: Vec<u8> = Vec::new();
    let i32_ = |b: &mut Vec<u8>, x: i32| b.extend_from_slice(&x.to_le_bytes());
    let f32_ = |b: &mut Vec<u8>, x: f32| b.extend_from_slice(&x.to_le_bytes());
    // A section: count, [byte size], body.
    let section = |b: &mut Vec<u8>, count: i32, body: Vec<u8>| {
        b.extend_from_slice(&count.to_le_bytes());
        if sized {
            b.extend_from_slice(&(body.len() as i32).to_le_bytes());
        }
        b.extend_from_slice(&body);
    };
    let rigid = |id: i32, valid: bool| {
        let mut r = Vec::new();
        r.extend_from_slice(&id.to_le_bytes());
        for x in [0.5f32, -0.2, 1.1, 0.0, 0.0, 0.0, 1.0, 0.0002] {
            r.extend_from_slice(&x.to_le_bytes());
        }
        r.extend_from_slice(&(u16::from(valid)).to_le_bytes());
        r
    };
    i32_(&mut b, 4242); // frame number
    // Marker sets: "glass" with two markers, "all" with one.
    let mut ms = Vec::new();
    for (name, n) in [("glass", 2i32), ("all", 1)] {
        ms.extend_from_slice(name.as_bytes());
        ms.push(0);
        ms.extend_from_slice(&n.to_le_bytes());
        for k in 0..n * 3 {
            ms.extend_from_slice(&(k as f32).to_le_bytes());
        }
    }
    section(&mut b, 2, ms);
    // Legacy unlabeled markers: one.
    let mut um = Vec::new();
    for x in [9.0f32, 9.0, 9.0] {
        um.extend_from_slice(&x.to_le_bytes());
    }
    section(&mut b, 1, um);
    // Rigid bodies: id 7 untracked, id 1 tracked.
    let mut rb = rigid(7, false);
    rb.extend(std::iter::repeat_n(0xAB, extra));
    rb.extend(rigid(1, true));
    rb.extend(std::iter::repeat_n(0xAB, extra));
    section(&mut b, 2, rb);
    // One skeleton with one bone.
    let mut sk = Vec::new();
    sk.extend_from_slice(&3i32.to_le_bytes());
    sk.extend_from_slice(&1i32.to_le_bytes());
    sk.extend(rigid(301, true));
    section(&mut b, 1, sk);
    if sized {
        // One asset with one rigid body and one marker.
        let mut a = Vec::new();
        a.extend_from_slice(&5i32.to_le_bytes());
        a.extend_from_slice(&1i32.to_le_bytes());
        a.extend(rigid(501, true));
        a.extend_from_slice(&1i32.to_le_bytes());
        a.extend_from_slice(&77i32.to_le_bytes());
        for x in [1.0f32, 2.0, 3.0, 0.01] {
            a.extend_from_slice(&x.to_le_bytes());
        }
        a.extend_from_slice(&0u16.to_le_bytes());
        a.extend_from_slice(&0.0f32.to_le_bytes());
        section(&mut b, 1, a);
    }
    // Labeled markers: two, the second occluded.
    let mut lm = Vec::new();
    for (id, occluded) in [((1i32 << 16) | 1, false), ((1 << 16) | 2, true)] {
        lm.extend_from_slice(&id.to_le_bytes());
        for x in [0.1f32, 0.2, 0.3, 0.014] {
            lm.extend_from_slice(&x.to_le_bytes());
        }
        lm.extend_from_slice(&(u16::from(occluded)).to_le_bytes());
        lm.extend_from_slice(&0.0003f32.to_le_bytes());
        lm.extend(std::iter::repeat_n(0xCD, extra));
    }
    section(&mut b, 2, lm);
    // One force plate (2 channels of 3 frames) and one device (1 channel of 1 frame).
    for (channels, frames) in [(2i32, 3i32), (1, 1)] {
        let mut d = Vec::new();
        d.extend_from_slice(&9i32.to_le_bytes());
        d.extend_from_slice(&channels.to_le_bytes());
        for _ in 0..channels {
            d.extend_from_slice(&frames.to_le_bytes());
            for k in 0..frames {
                d.extend_from_slice(&(k as f32).to_le_bytes());
            }
        }
        section(&mut b, 1, d);
    }
    b.extend_from_slice(&0x01020304u32.to_le_bytes()); // timecode
    b.extend_from_slice(&0u32.to_le_bytes());
    b.extend_from_slice(&12.5f64.to_le_bytes()); // timestamp
    b.extend_from_slice(&1_000_000u64.to_le_bytes()); // mid-exposure
    b.extend_from_slice(&1_002_000u64.to_le_bytes()); // data received
    b.extend_from_slice(&1_006_000u64.to_le_bytes()); // transmit
    if sized {
        b.extend_from_slice(&0u32.to_le_bytes());
        b.extend_from_slice(&0u32.to_le_bytes());
    }
    b.extend_from_slice(&1u16.to_le_bytes()); // params: recording
    i32_(&mut b, 0); // end of data
    let _ = f32_;
    let mut out = Vec::with_capacity(b.len() + 4);
    out.extend_from_slice(&natnet::NAT_FRAMEOFDATA.to_le_bytes());
    out.extend_from_slice(&(b.len() as u16).to_le_bytes());
    out.extend(b);
    out
}

const VERSIONS: [Version; 4] = [Version(3, 0), Version(3, 1), Version(4, 0), Version(4, 1)];

#[test]
fn decodes_frames_built_to_the_published_layout() {
    for v in VERSIONS {
        let bytes = handmade(v);
        let f = decode_frame(&bytes, v).unwrap_or_else(|e| panic!("{v:?}: {e}"));
        assert_eq!(f.frame_number, 4242);
        assert_eq!(f.rigid_bodies.len(), 2);
        assert!(!f.rigid_bodies[0].tracking_valid && f.rigid_bodies[1].tracking_valid);
        assert_eq!(f.rigid_bodies[1].id, 1);
        assert_eq!(f.rigid_bodies[1].position, [0.5, -0.2, 1.1]);
        assert_eq!(f.rigid_bodies[1].orientation, [0.0, 0.0, 0.0, 1.0]);
        assert_eq!(f.labeled_markers.len(), 2);
        assert!(f.labeled_markers[1].occluded && !f.labeled_markers[0].occluded);
        assert_eq!(f.timestamp_s, 12.5);
        assert_eq!(f.transmit - f.camera_mid_exposure, 6000);
        assert_eq!(f.params, 1);
    }
}

#[test]
fn records_longer_than_the_layout_are_read_at_their_declared_stride() {
    // A 4.1 stream whose rigid bodies and labeled markers carry 6 bytes the
    // layout does not know: the known fields are intact, so the frame is
    // read, and the tolerance is reported.
    let v = Version(4, 1);
    let f = decode_frame(&handmade_with(v, 6), v).unwrap();
    assert!(f.tolerated.longer_records && !f.tolerated.missing_end_tag);
    assert_eq!(f.rigid_bodies.len(), 2);
    assert_eq!(f.rigid_bodies[1].id, 1);
    assert_eq!(f.rigid_bodies[1].position, [0.5, -0.2, 1.1]);
    assert!(f.rigid_bodies[1].tracking_valid);
    assert_eq!(f.labeled_markers.len(), 2);
    assert!(f.labeled_markers[1].occluded);
    assert_eq!(f.timestamp_s, 12.5);
    // The published layout is not "tolerated".
    assert_eq!(decode_frame(&handmade(v), v).unwrap().tolerated, Default::default());
    // Without declared sizes (before 4.1) a stride cannot be known: the
    // extra bytes break the frame, which is then refused, not misread.
    assert!(decode_frame(&handmade_with(Version(4, 0), 6), Version(4, 0)).is_err());
}

#[test]
fn truncated_and_malformed_datagrams_are_errors_not_panics() {
    for v in VERSIONS {
        let bytes = handmade(v);
        for cut in 0..bytes.len() {
            let mut short = bytes[..cut].to_vec();
            if short.len() >= 4 {
                // Keep the header consistent so the body itself is truncated.
                let n = (short.len() - 4) as u16;
                short[2..4].copy_from_slice(&n.to_le_bytes());
            }
            if cut == bytes.len() - 4 {
                // Only the optional end-of-data tag is gone: accepted, as
                // OptiTrack's clients do, and said so.
                let f = decode_frame(&short, v).unwrap_or_else(|e| panic!("{v:?}: {e}"));
                assert!(f.tolerated.missing_end_tag && f.rigid_bodies.len() == 2);
                continue;
            }
            assert!(decode_frame(&short, v).is_err(), "{v:?} cut at {cut}");
        }
        // Header length that lies.
        let mut lying = bytes.clone();
        lying[2] ^= 0x01;
        assert!(matches!(
            decode_frame(&lying, v),
            Err(PacketError::LengthMismatch { .. })
        ));
        // A rigid-body count far beyond the datagram.
        let mut huge = bytes.clone();
        let at = rigid_count_offset(&bytes, v);
        huge[at..at + 4].copy_from_slice(&i32::MAX.to_le_bytes());
        assert!(
            matches!(decode_frame(&huge, v), Err(PacketError::Truncated { .. })),
            "{v:?}"
        );
        huge[at..at + 4].copy_from_slice(&(-5i32).to_le_bytes());
        assert!(decode_frame(&huge, v).is_err());
    }
    // Wrong message, and versions before 3.0.
    let mut other = handmade(Version(3, 1));
    other[0] = 8;
    assert_eq!(
        decode_frame(&other, Version(3, 1)),
        Err(PacketError::UnexpectedMessage(8))
    );
    assert_eq!(
        decode_frame(&handmade(Version(3, 1)), Version(2, 9)),
        Err(PacketError::UnsupportedVersion(2, 9))
    );
    // 4.1 declares section sizes: a wrong one is caught.
    let mut bad_size = handmade(Version(4, 1));
    let at = rigid_count_offset(&bad_size, Version(4, 1)) + 4;
    let declared = i32::from_le_bytes(bad_size[at..at + 4].try_into().unwrap());
    bad_size[at..at + 4].copy_from_slice(&(declared - 2).to_le_bytes());
    assert!(decode_frame(&bad_size, Version(4, 1)).is_err());
    // Random garbage never panics.
    let mut rng = ilc_core::random::Rng::new(17);
    for _ in 0..2000 {
        let n = (rng.next_u64() % 600) as usize;
        let mut g: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
        if g.len() >= 4 {
            g[0] = 7;
            g[1] = 0;
        }
        let _ = decode_frame(&g, Version(4, 1));
        let _ = decode_frame(&g, Version(3, 1));
    }
}

/// Offset of the rigid-body count in `handmade` (after marker sets and legacy markers).
fn rigid_count_offset(bytes: &[u8], v: Version) -> usize {
    let sized = v >= Version(4, 1);
    let marker_sets = (b"glass\0".len() + 4 + 24) + (b"all\0".len() + 4 + 12);
    let mut at = 4 + 4 + 4 + if sized { 4 } else { 0 } + marker_sets;
    at += 4 + if sized { 4 } else { 0 } + 12;
    assert!(at < bytes.len());
    at
}

#[test]
fn the_encoder_round_trips_every_version() {
    let f = Frame {
        frame_number: 9,
        rigid_bodies: vec![RigidBody {
            id: 1,
            position: [0.1, 0.2, 0.3],
            orientation: [
                0.0,
                std::f32::consts::FRAC_1_SQRT_2,
                0.0,
                std::f32::consts::FRAC_1_SQRT_2,
            ],
            mean_error: 0.001,
            tracking_valid: true,
        }],
        labeled_markers: vec![LabeledMarker {
            id: 65537,
            position: [1.0, 2.0, 3.0],
            size: 0.01,
            occluded: false,
            residual: 0.0,
        }],
        timestamp_s: 3.25,
        camera_mid_exposure: 10,
        camera_data_received: 11,
        transmit: 20,
        params: 0,
        tolerated: Default::default(),
    };
    for v in VERSIONS {
        assert_eq!(decode_frame(&encode_frame(&f, v), v).unwrap(), f);
    }
    let info = ServerInfo {
        app_name: "Motive".into(),
        app_version: [3, 1, 0, 0],
        natnet_version: [4, 1, 0, 0],
        clock_frequency_hz: 10_000_000,
        data_port: 1511,
        multicast: true,
        multicast_group: [239, 255, 42, 99],
    };
    assert_eq!(
        natnet::decode_server_info(&natnet::encode_server_info(&info)).unwrap(),
        info
    );
    assert!(natnet::decode_server_info(&natnet::encode_server_info(&info)[..100]).is_err());
}

/// Waits for a client's NAT_CONNECT on `socket` and answers it as Motive
/// streaming `version` unicast (1 MHz clock); returns the client's address.
fn answer_connect(socket: &UdpSocket, version: Version) -> std::net::SocketAddr {
    let mut buf = [0u8; 2048];
    let client = loop {
        let (n, from) = socket.recv_from(&mut buf).unwrap();
        if natnet::message_id(&buf[..n]) == Some(natnet::NAT_CONNECT) {
            break from;
        }
    };
    let info = ServerInfo {
        app_name: "Motive".into(),
        app_version: [3, 1, 0, 0],
        natnet_version: [version.0, version.1, 0, 0],
        clock_frequency_hz: 1_000_000,
        data_port: socket.local_addr().unwrap().port(),
        multicast: false,
        multicast_group: [0; 4],
    };
    socket.send_to(&natnet::encode_server_info(&info), client).unwrap();
    client
}

/// A fake Motive: answers NAT_CONNECT, then streams `frames` to the client.
fn fake_motive(version: Version, frames: Vec<Frame>) -> (u16, std::thread::JoinHandle<usize>) {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    socket.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let port = socket.local_addr().unwrap().port();
    // Another host on the network (another loopback address) sending frames.
    let impostor = UdpSocket::bind("127.0.0.2:0").unwrap();
    let handle = std::thread::spawn(move || {
        let mut buf = [0u8; 2048];
        let client = answer_connect(&socket, version);
        let mut keepalives = 0;
        socket.set_nonblocking(true).unwrap();
        for f in &frames {
            socket.send_to(&encode_frame(f, version), client).unwrap();
            impostor
                .send_to(&encode_frame(&frame(99, true, 9.0), version), client)
                .unwrap();
            // A garbage datagram between frames must not disturb the client.
            socket.send_to(&[7, 0, 200, 0, 1, 2, 3], client).unwrap();
            std::thread::sleep(Duration::from_millis(5));
        }
        let deadline = Instant::now() + Duration::from_millis(1500);
        while Instant::now() < deadline {
            if let Ok((n, _)) = socket.recv_from(&mut buf)
                && natnet::message_id(&buf[..n]) == Some(natnet::NAT_KEEPALIVE)
            {
                keepalives += 1;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        keepalives
    });
    (port, handle)
}

fn frame(n: i32, valid: bool, x: f32) -> Frame {
    Frame {
        frame_number: n,
        rigid_bodies: vec![RigidBody {
            id: 1,
            position: [x, 0.0, 1.0],
            orientation: [0.0, 0.0, 0.0, 1.0],
            mean_error: 0.0,
            tracking_valid: valid,
        }],
        labeled_markers: vec![],
        timestamp_s: n as f64 / 100.0,
        camera_mid_exposure: 1000,
        camera_data_received: 2000,
        transmit: 5000, // 4 ms of latency at 1 MHz
        params: 0,
        tolerated: Default::default(),
    }
}

#[test]
fn client_connects_unicast_applies_registration_and_respects_tracking_flags() {
    for version in [Version(3, 1), Version(4, 1)] {
        let frames = vec![
            frame(1, true, 0.5),
            frame(2, false, 0.6),
            frame(3, true, 0.7),
            frame(4, true, f32::NAN),
        ];
        let (port, motive) = fake_motive(version, frames);
        let config = NatNetConfig {
            body_from_tool: Offset {
                xyz: [0.0, 0.0, 0.1],
                rpy: [0.0; 3],
            },
            base_from_world: Offset {
                xyz: [-1.0, 0.0, 0.0],
                rpy: [0.0; 3],
            },
            rate_hz: 100.0,
            ..NatNetConfig::rigid_body("127.0.0.1", port, 1)
        };
        let mut client = NatNetClient::connect(&config).unwrap();
        assert_eq!(client.version, version);
        assert!(client.describe().contains("unicast"));
        let mut got = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(5);
        while got.len() < 4 && Instant::now() < deadline {
            got.extend(client.poll().unwrap());
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(got.len(), 4, "{version:?}");
        let expected = pose_from_xyz_quat([0.5 - 1.0, 0.0, 1.1], [0.0, 0.0, 0.0, 1.0]).unwrap();
        let p = got[0].pose.expect("tracked frame has a pose");
        assert!(
            (p.translation.vector - expected.translation.vector).norm() < 1e-6,
            "{p:?}"
        );
        assert!(got[1].pose.is_none(), "tracking-invalid rigid body gives no pose");
        assert!(got[2].pose.is_some());
        assert!(got[3].pose.is_none(), "a NaN rigid body is an invalid frame");
        // Capture time = arrival − 4 ms, on the console clock.
        let now = ilc_console::clock::now_s();
        assert!(got[0].capture_time_s < now && now - got[0].capture_time_s < 5.0);
        let counters = client.counters();
        assert_eq!(counters.frames, 4);
        assert_eq!(counters.malformed, 4, "the garbage datagrams were counted");
        assert!(counters.last_error.is_some());
        assert_eq!((counters.missing_end_tag, counters.longer_records), (0, 0));
        assert_eq!(counters.foreign, 4, "frames from another address were dropped, counted");
        let health = client.health();
        assert_eq!((health.frames, health.malformed, health.untracked_frames), (4, 4, 2));
        assert!(health.last_error.is_some() && health.rate_hz >= 1.0, "{health:?}");
        assert!((health.latency_ms.unwrap() - 4.0).abs() < 1e-9, "{health:?}");
        let keepalives = motive.join().unwrap();
        assert!(keepalives >= 1, "the client keeps the unicast stream alive");
    }
}

/// A fake Motive that answers NAT_CONNECT, then sends each datagram of
/// `script` to the client, waiting its milliseconds after it.
fn scripted_motive(version: Version, script: Vec<(Vec<u8>, u64)>) -> (u16, std::thread::JoinHandle<()>) {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    socket.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let port = socket.local_addr().unwrap().port();
    let handle = std::thread::spawn(move || {
        let client = answer_connect(&socket, version);
        for (datagram, wait_ms) in script {
            socket.send_to(&datagram, client).unwrap();
            std::thread::sleep(Duration::from_millis(wait_ms));
        }
    });
    (port, handle)
}

/// Polls until `poll` fails (or 5 s pass) and returns the error.
fn first_error(client: &mut NatNetClient) -> ilc_console::mocap::MocapError {
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        match client.poll() {
            Err(e) => return e,
            Ok(_) => {
                assert!(Instant::now() < deadline, "no error in 5 s");
                std::thread::sleep(Duration::from_millis(10));
            }
        }
    }
}

#[test]
fn abort_reasons_tell_silence_from_malformed_packets_from_an_untracked_tool() {
    use ilc_console::mocap::MocapError;
    let v = Version(4, 1);
    let good = |n| (encode_frame(&frame(n, true, 0.5), v), 10);
    // Good frames, then only datagrams that do not decode.
    let mut script: Vec<(Vec<u8>, u64)> = (1..=3).map(good).collect();
    script.extend((0..100).map(|_| (vec![7, 0, 3, 0, 1, 2, 3], 10)));
    let (port, motive) = scripted_motive(v, script);
    let mut client = NatNetClient::connect(&NatNetConfig::rigid_body("127.0.0.1", port, 1)).unwrap();
    match first_error(&mut client) {
        MocapError::Malformed(last) => assert!(!last.is_empty()),
        other => panic!("expected malformed, got {other:?}"),
    }
    assert!(client.health().malformed > 10);
    motive.join().unwrap();
    // Good frames, then frames that do not carry the tool's rigid body tracked.
    let mut script: Vec<(Vec<u8>, u64)> = (1..=3).map(good).collect();
    script.extend((4..200).map(|n| (encode_frame(&frame(n, false, 0.5), v), 10)));
    let (port, motive) = scripted_motive(v, script);
    let mut client = NatNetClient::connect(&NatNetConfig::rigid_body("127.0.0.1", port, 1)).unwrap();
    assert_eq!(first_error(&mut client), MocapError::Untracked);
    assert!(client.health().untracked_frames > 50);
    motive.join().unwrap();
    // Good frames, then nothing.
    let (port, motive) = scripted_motive(v, (1..=3).map(good).collect());
    let mut client = NatNetClient::connect(&NatNetConfig::rigid_body("127.0.0.1", port, 1)).unwrap();
    assert_eq!(first_error(&mut client), MocapError::Silent);
    assert!(client.health().last_frame_age_ms.unwrap() > 500.0);
    motive.join().unwrap();
}

#[test]
fn a_y_up_mocap_world_is_turned_to_the_robots_z_up() {
    let (port, _motive) = fake_motive(Version(4, 1), vec![frame(1, true, 0.5)]);
    let config = NatNetConfig {
        body_from_tool: Offset {
            xyz: [0.0, 0.0, 0.1],
            rpy: [0.0; 3],
        },
        up_axis: UpAxis::Y,
        ..NatNetConfig::rigid_body("127.0.0.1", port, 1)
    };
    let mut client = NatNetClient::connect(&config).unwrap();
    let deadline = Instant::now() + Duration::from_secs(5);
    let pose = loop {
        if let Some(p) = client.poll().unwrap().into_iter().find_map(|f| f.pose) {
            break p;
        }
        assert!(Instant::now() < deadline, "no frame");
        std::thread::sleep(Duration::from_millis(5));
    };
    // Motive's (x, y, z) with y up is the robot's (x, -z, y): the tool 0.1 m
    // along the body's z, at (0.5, 0, 1.1) in the Y-up world, is at
    // (0.5, -1.1, 0) with z up, and the body's y axis points up.
    assert!(
        (pose.translation.vector - Vector3::new(0.5, -1.1, 0.0)).norm() < 1e-6,
        "{pose:?}"
    );
    assert!((pose.rotation * Vector3::y() - Vector3::z()).norm() < 1e-9);
    // The setting is parsed from the config.
    let parsed: NatNetConfig = toml::from_str("server = \"10.0.0.2\"\nrigid_body_id = 1\nup_axis = \"y\"\n").unwrap();
    assert_eq!(parsed.up_axis, UpAxis::Y);
    assert!(toml::from_str::<NatNetConfig>("server = \"x\"\nup_axis = \"w\"\n").is_err());
}

#[test]
fn client_can_fit_the_pose_to_three_labeled_markers() {
    let body = [[0.0, 0.06, 0.02], [0.04, -0.04, 0.02], [-0.05, -0.03, 0.02]];
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let truth = pose_from_xyz_quat([0.4, -0.2, 1.2], [0.0, h, 0.0, h]).unwrap();
    let markers: Vec<LabeledMarker> = body
        .iter()
        .enumerate()
        .map(|(i, b)| {
            let w = truth * ilc_core::nalgebra::Point3::from(*b);
            LabeledMarker {
                id: 65537 + i as i32,
                position: [w.x as f32, w.y as f32, w.z as f32],
                size: 0.01,
                occluded: false,
                residual: 0.0,
            }
        })
        .collect();
    let mut f = frame(1, false, 0.0);
    f.labeled_markers = markers.clone();
    let mut occluded = frame(2, false, 0.0);
    occluded.labeled_markers = markers.clone();
    occluded.labeled_markers[2].occluded = true;
    let mut nan = frame(3, false, 0.0);
    nan.labeled_markers = markers;
    nan.labeled_markers[1].position[0] = f32::NAN;
    let (port, motive) = fake_motive(Version(4, 0), vec![f, occluded, nan]);
    let config = NatNetConfig {
        rigid_body_id: None,
        marker_ids: Some(vec![65537, 65538, 65539]),
        marker_positions_m: Some(body.to_vec()),
        rate_hz: 100.0,
        ..NatNetConfig::rigid_body("127.0.0.1", port, 1)
    };
    let mut client = NatNetClient::connect(&config).unwrap();
    let mut got = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(5);
    while got.len() < 3 && Instant::now() < deadline {
        got.extend(client.poll().unwrap());
        std::thread::sleep(Duration::from_millis(5));
    }
    let p = got[0].pose.expect("three visible markers give a pose");
    assert!(ilc_core::kinematics::pose_error(&truth, &p).amax() < 1e-5, "{p:?}");
    assert!(got[1].pose.is_none(), "an occluded marker gives no pose");
    assert!(
        got[2].pose.is_none(),
        "a NaN marker position gives no pose, never a NaN one"
    );
    assert_eq!(got.len(), 3);
    motive.join().unwrap();
}

//! The protocol document's test vectors (docs/robot-link-protocol.md, "Test
//! vectors") are what this codec produces: a handshake, the derived epoch
//! and session key, and the first datagrams of the session. Run with
//! `ILC_PRINT_VECTORS=1` to print them.

use std::net::SocketAddr;

use ilc_formats::link::{Initiator, LinkKey, Opened, Payload, Received, Responder, RobotStatus};

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn vectors() -> Vec<(&'static str, String)> {
    let key_bytes: Vec<u8> = (0u8..32).collect();
    let key = LinkKey::new(&key_bytes).unwrap();
    let cn = [0x11u8; 16];
    let from: SocketAddr = "192.0.2.1:40000".parse().unwrap();
    let mut console = Initiator::new(Some(key.clone()));
    let secret = [0x33u8; 32];
    let mut robot = Responder::new(Some(key.clone()), &secret);
    let hello = console.hello(cn, 1_000_000);
    let Ok(Received::Hello { reply: welcome }) = robot.open(&hello, from, 5_000_000) else {
        panic!("the hello verifies")
    };
    let welcome_time: u64 = 5_000_000;
    let rn: [u8; 16] =
        LinkKey::new(&secret)
            .unwrap()
            .tag_parts(&[b"ILC2 robot nonce", &cn, &welcome_time.to_le_bytes()])[..16]
            .try_into()
            .unwrap();
    assert_eq!(&welcome[48..64], &rn, "the robot's nonce comes from its run secret");
    let Ok(Opened::Established { epoch, confirm, .. }) = console.open(&welcome, 3_000_000) else {
        panic!("the welcome verifies")
    };
    let to_robot = key.tag_parts(&[b"ILC2 console to robot", &cn, &rn]);
    let to_console = key.tag_parts(&[b"ILC2 robot to console", &cn, &rn]);
    let Ok(Received::Datagram { new_session: true, .. }) = robot.open(&confirm, from, 8_000_000) else {
        panic!("the confirm switches the robot to the session")
    };
    let (_, command) = console
        .seal(
            Payload::Command {
                positions: vec![0.5, -0.25],
            },
            12_000_000,
        )
        .unwrap();
    assert!(robot.open(&command, from, 16_000_000).is_ok());
    let (_, state) = robot
        .seal(
            Payload::State {
                ack_seq: 2,
                status: RobotStatus::Tracking,
                positions: vec![0.5, -0.25],
            },
            17_000_000,
        )
        .unwrap();
    assert!(console.open(&state, 14_000_000).is_ok());
    vec![
        ("key", hex(&key_bytes)),
        ("hello", hex(&hello)),
        ("welcome", hex(&welcome)),
        ("epoch", format!("{epoch:016x}")),
        ("robot nonce", hex(&rn)),
        ("console to robot key", hex(&to_robot)),
        ("robot to console key", hex(&to_console)),
        ("confirm", hex(&confirm)),
        ("command", hex(&command)),
        ("state", hex(&state)),
    ]
}

#[test]
fn the_protocol_document_carries_these_vectors() {
    let doc = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../docs/robot-link-protocol.md"
    ))
    .unwrap();
    // Long vectors are wrapped in the document.
    let doc: String = doc.split_whitespace().collect();
    let vectors = vectors();
    if std::env::var_os("ILC_PRINT_VECTORS").is_some() {
        for (name, value) in &vectors {
            println!("{name}: {value}");
        }
    }
    for (name, value) in vectors {
        assert!(
            doc.contains(&value),
            "docs/robot-link-protocol.md lacks the {name} vector {value}"
        );
    }
}

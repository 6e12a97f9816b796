//! The UDP robot link against a fake controller on loopback: it listens to
//! what the robot says (status, acknowledgements), survives a controller
//! restart and a wild sequence number, drops stray and unauthenticated
//! datagrams, and never repeats its own sequence numbers across restarts.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use ilc_console::robot::{LinkError, RobotLink, UdpLink, UdpLinkOptions};
use ilc_formats::link::{Datagram, LinkKey, Payload, RobotStatus, decode_with, encode_with};

struct FakeRobot {
    socket: UdpSocket,
    console: Option<SocketAddr>,
    key: Option<LinkKey>,
}

impl FakeRobot {
    fn new(key: Option<LinkKey>) -> FakeRobot {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        FakeRobot {
            socket,
            console: None,
            key,
        }
    }
    fn addr(&self) -> String {
        self.socket.local_addr().unwrap().to_string()
    }
    /// The next datagram from the console (decoded with the robot's key).
    fn receive(&mut self) -> Datagram {
        let mut buf = [0u8; 2048];
        loop {
            let (n, from) = self.socket.recv_from(&mut buf).expect("a datagram from the console");
            self.console = Some(from);
            if let Ok(d) = decode_with(&buf[..n], self.key.as_ref()) {
                return d;
            }
        }
    }
    fn state(&self, seq: u64, ack: u64, status: RobotStatus) {
        let d = Datagram {
            seq,
            send_time_ns: seq.wrapping_mul(8_333_333),
            payload: Payload::State {
                ack_seq: ack,
                status,
                positions: vec![0.1, 0.2, 0.3],
            },
        };
        self.socket
            .send_to(&encode_with(&d, self.key.as_ref()), self.console.unwrap())
            .unwrap();
    }
}

fn options(ack_periods: usize, key: Option<LinkKey>) -> UdpLinkOptions {
    UdpLinkOptions {
        joints: 3,
        period_s: 1.0 / 120.0,
        silence: Duration::from_millis(100),
        ack_periods,
        key,
    }
}

fn until<T>(what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let end = Instant::now() + Duration::from_secs(5);
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < end, "timed out: {what}");
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn the_robots_status_and_acknowledgements_reach_the_console() {
    let mut robot = FakeRobot::new(None);
    let mut link = UdpLink::connect(&robot.addr(), "127.0.0.1:0", options(3, None)).unwrap();
    let hello = robot.receive();
    assert_eq!(hello.payload, Payload::Heartbeat);
    robot.state(1, 0, RobotStatus::Fault);
    let s = until("a state", || link.state().ok());
    assert_eq!(s.status, RobotStatus::Fault);

    // Commands acknowledged as they arrive: fine.
    let mut last = 0;
    for i in 0..5 {
        link.send(i, &[0.0; 3]).unwrap();
        let d = robot.receive();
        last = d.seq;
        robot.state(2 + i, last, RobotStatus::Tracking);
    }
    until("the acknowledged state", || {
        link.state().ok().filter(|s| s.command_seq == last)
    });
    // The robot stops acknowledging: after 3 periods the link refuses to go on.
    for _ in 0..4 {
        link.send(0, &[0.0; 3]).unwrap();
        robot.receive();
    }
    robot.state(10, last, RobotStatus::Tracking);
    let e = until("the ack timeout", || {
        link.state()
            .err()
            .filter(|e| matches!(e, LinkError::NotAcknowledged { .. }))
    });
    assert!(e.to_string().contains("3 periods behind"), "{e}");
    // A hold clears what is in flight.
    link.hold().unwrap();
    assert_eq!(robot.receive().payload, Payload::Hold);
    assert!(link.state().is_ok());
}

#[test]
fn a_controller_restart_and_a_wild_seq_do_not_silence_the_link() {
    let mut robot = FakeRobot::new(None);
    let mut link = UdpLink::connect(&robot.addr(), "127.0.0.1:0", options(100, None)).unwrap();
    robot.receive();
    for seq in 1..=50 {
        robot.state(seq, 0, RobotStatus::Holding);
    }
    until("states", || link.stats().states_received.checked_sub(50));
    // The controller reboots: silence, then its seq starts over.
    std::thread::sleep(Duration::from_millis(150));
    assert!(matches!(link.state(), Err(LinkError::Silent { .. })));
    robot.state(1, 0, RobotStatus::Holding);
    until("the restarted stream", || link.state().ok());
    assert_eq!(link.stats().reconnects, 1);
    // One datagram with an absurd seq, then the stream goes on from where it was.
    robot.state(u64::MAX / 2, 0, RobotStatus::Holding);
    for seq in 2..=10 {
        robot.state(seq, 0, RobotStatus::Holding);
    }
    until("all states", || link.stats().states_received.checked_sub(60));
    std::thread::sleep(Duration::from_millis(20));
    robot.state(11, 0, RobotStatus::Tracking);
    let s = until("the newest state accepted", || {
        link.state().ok().filter(|s| s.status == RobotStatus::Tracking)
    });
    assert_eq!(s.positions, vec![0.1, 0.2, 0.3]);
    assert_eq!(link.stats().reconnects, 2, "{:?}", link.stats());
}

#[test]
fn stray_and_unauthenticated_datagrams_are_counted_and_dropped() {
    let key = LinkKey::from_hex("00112233445566778899aabbccddeeff").unwrap();
    let mut robot = FakeRobot::new(Some(key.clone()));
    let mut link = UdpLink::connect(&robot.addr(), "127.0.0.1:0", options(100, Some(key))).unwrap();
    // The console's datagrams carry a tag the robot verifies.
    assert_eq!(robot.receive().payload, Payload::Heartbeat);
    let console = robot.console.unwrap();
    // From another address: stray.
    let other = UdpSocket::bind("127.0.0.1:0").unwrap();
    other.send_to(b"hello", console).unwrap();
    // From the robot's address without the tag, or with a wrong key: unauthenticated.
    let plain = Datagram {
        seq: 1,
        send_time_ns: 0,
        payload: Payload::State {
            ack_seq: 0,
            status: RobotStatus::Tracking,
            positions: vec![9.0; 3],
        },
    };
    let wrong = LinkKey::from_hex("ffeeddccbbaa99887766554433221100").unwrap();
    robot.socket.send_to(&encode_with(&plain, None), console).unwrap();
    robot
        .socket
        .send_to(&encode_with(&plain, Some(&wrong)), console)
        .unwrap();
    robot.state(2, 0, RobotStatus::Holding);
    let s = until("the authenticated state", || link.state().ok());
    assert_eq!(s.positions, vec![0.1, 0.2, 0.3], "only the tagged state counts");
    until("counters", || {
        let st = link.stats();
        (st.stray == 1 && st.unauthenticated == 2).then_some(())
    });
    assert_eq!(link.stats().states_received, 1);
}

#[test]
fn a_restarted_console_continues_above_its_old_sequence_numbers() {
    let mut robot = FakeRobot::new(None);
    let mut first = UdpLink::connect(&robot.addr(), "127.0.0.1:0", options(100, None)).unwrap();
    robot.receive();
    let mut last = 0;
    for _ in 0..200 {
        first.send(0, &[0.0; 3]).unwrap();
        last = robot.receive().seq;
    }
    drop(first);
    let _second = UdpLink::connect(&robot.addr(), "127.0.0.1:0", options(100, None)).unwrap();
    let seq = robot.receive().seq;
    assert!(seq > last, "a restarted console's seq {seq} continues above {last}");
}

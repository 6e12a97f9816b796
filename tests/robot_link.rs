//! The UDP robot link against a fake controller on loopback (the robot's end
//! of the protocol, `Responder`): it listens to what the robot says (status,
//! acknowledgements), opens a new authenticated session after a controller
//! restart, and refuses and counts replayed, foreign-session, stray and
//! unauthenticated datagrams.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use ilc_console::robot::{LinkError, RobotLink, UdpLink, UdpLinkOptions, fresh_nonce};
use ilc_formats::link::{Datagram, LinkKey, Payload, Received, Refusal, Responder, RobotStatus, encode_with};

fn key() -> LinkKey {
    LinkKey::from_hex("00112233445566778899aabbccddeeff").unwrap()
}

struct FakeRobot {
    socket: UdpSocket,
    session: Responder,
    clock: Instant,
    /// Every datagram the console sent, as bytes, for replays.
    captured: Vec<Vec<u8>>,
    refused: Vec<Refusal>,
}

impl FakeRobot {
    fn new(key: Option<LinkKey>) -> FakeRobot {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        FakeRobot::on(socket, key)
    }
    fn on(socket: UdpSocket, key: Option<LinkKey>) -> FakeRobot {
        socket.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        FakeRobot {
            socket,
            session: Responder::new(key, &fresh_nonce()),
            clock: Instant::now(),
            captured: Vec::new(),
            refused: Vec::new(),
        }
    }
    fn addr(&self) -> String {
        self.socket.local_addr().unwrap().to_string()
    }
    fn now_ns(&self) -> u64 {
        self.clock.elapsed().as_nanos() as u64
    }
    /// The next accepted datagram from the console; answers hellos on the way.
    fn receive(&mut self) -> Datagram {
        let mut buf = [0u8; 2048];
        loop {
            let (n, from) = self.socket.recv_from(&mut buf).expect("a datagram from the console");
            self.captured.push(buf[..n].to_vec());
            match self.session.open(&buf[..n], from, self.now_ns()) {
                Ok(Received::Hello { reply }) => {
                    self.socket.send_to(&reply, from).unwrap();
                }
                Ok(Received::Datagram { datagram, .. }) => return datagram,
                Err(r) => self.refused.push(r),
            }
        }
    }
    /// Receives until the console's first datagram of a session.
    fn accept(&mut self) {
        let before = self.session.epoch();
        while self.session.epoch() == before {
            self.receive();
        }
    }
    fn state(&mut self, ack: u64, status: RobotStatus) -> Vec<u8> {
        let payload = Payload::State {
            ack_seq: ack,
            status,
            positions: vec![0.1, 0.2, 0.3],
        };
        let (to, bytes) = self.session.seal(payload, self.now_ns()).expect("a session");
        self.socket.send_to(&bytes, to).unwrap();
        bytes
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
    let mut robot = FakeRobot::new(Some(key()));
    let mut link = UdpLink::connect(&robot.addr(), "127.0.0.1:0", options(3, Some(key()))).unwrap();
    robot.accept();
    robot.state(0, RobotStatus::Fault);
    let s = until("a state", || link.state().ok());
    assert_eq!(s.status, RobotStatus::Fault);
    assert_eq!(link.stats().sessions, 1);

    // Commands acknowledged as they arrive: fine.
    let mut last = 0;
    for i in 0..5 {
        link.send(i, &[0.0; 3]).unwrap();
        let d = robot.receive();
        assert!(d.seq > last, "seqs strictly increase in a session");
        last = d.seq;
        robot.state(last, RobotStatus::Tracking);
    }
    until("the acknowledged state", || {
        link.state().ok().filter(|s| s.command_seq == last)
    });
    // The robot stops acknowledging: after 3 periods the link refuses to go on.
    for _ in 0..4 {
        link.send(0, &[0.0; 3]).unwrap();
        robot.receive();
    }
    robot.state(last, RobotStatus::Tracking);
    let e = until("the ack timeout", || {
        link.state()
            .err()
            .filter(|e| matches!(e, LinkError::NotAcknowledged { .. }))
    });
    // `ack_periods` (3) plus the measured round trip, in periods (0 on loopback).
    let window = link.stats().ack_window_periods;
    assert!((3..=4).contains(&window), "{window}");
    assert!(e.to_string().contains(&format!("{window} periods behind")), "{e}");
    // A hold clears what is in flight.
    link.hold().unwrap();
    assert_eq!(robot.receive().payload, Payload::Hold);
    assert!(link.state().is_ok());
}

#[test]
fn a_restarted_controller_is_authenticated_afresh_and_its_old_states_refused() {
    let mut robot = FakeRobot::new(Some(key()));
    let mut link = UdpLink::connect(&robot.addr(), "127.0.0.1:0", options(100, Some(key()))).unwrap();
    robot.accept();
    let old: Vec<Vec<u8>> = (0..50).map(|_| robot.state(0, RobotStatus::Holding)).collect();
    until("states", || link.stats().states_received.checked_sub(50));
    // Replayed inside the session: every one refused.
    for d in &old[..10] {
        robot.socket.send_to(d, link_addr(&robot)).unwrap();
    }
    until("replays counted", || (link.stats().replayed == 10).then_some(()));
    // The controller reboots: it forgets the session and the console's
    // datagrams of it are foreign to it.
    let socket = robot.socket.try_clone().unwrap();
    let mut robot = FakeRobot::on(socket, Some(key()));
    link.heartbeat().unwrap();
    let mut buf = [0u8; 2048];
    let (n, from) = robot.socket.recv_from(&mut buf).unwrap();
    assert!(matches!(
        robot.session.open(&buf[..n], from, 0),
        Err(Refusal::UnknownSession { .. })
    ));
    // Silence: the console says hello again and a new session opens.
    until("silence", || {
        matches!(link.state(), Err(LinkError::Silent { .. })).then_some(())
    });
    let epoch = link.session_epoch();
    let accepting = std::thread::spawn(move || {
        robot.accept();
        robot
    });
    until("a new session", || {
        link.heartbeat().unwrap();
        std::thread::sleep(Duration::from_millis(20));
        (link.session_epoch() != epoch).then_some(())
    });
    let mut robot = accepting.join().unwrap();
    robot.state(0, RobotStatus::Tracking);
    let s = until("the restarted stream", || link.state().ok());
    assert_eq!(s.status, RobotStatus::Tracking);
    assert_eq!(link.stats().sessions, 2);
    // The old session's states, replayed now: refused as foreign.
    for d in &old[40..] {
        robot.socket.send_to(d, link_addr(&robot)).unwrap();
    }
    until("foreign states counted", || {
        (link.stats().foreign_session == 10).then_some(())
    });
    assert_eq!(link.stats().states_received, 51, "{:?}", link.stats());
}

/// Where the console's socket is, learnt from the session's peer.
fn link_addr(robot: &FakeRobot) -> SocketAddr {
    robot.session.peer().expect("a session")
}

#[test]
fn stray_and_unauthenticated_datagrams_are_counted_and_dropped() {
    let mut robot = FakeRobot::new(Some(key()));
    let mut link = UdpLink::connect(&robot.addr(), "127.0.0.1:0", options(100, Some(key()))).unwrap();
    robot.accept();
    let console = link_addr(&robot);
    // From another address: stray.
    let other = UdpSocket::bind("127.0.0.1:0").unwrap();
    other.send_to(b"hello", console).unwrap();
    // From the robot's address without the tag, or with a wrong key: unauthenticated.
    let plain = Datagram {
        epoch: robot.session.epoch().unwrap(),
        seq: 1000,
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
    robot.state(0, RobotStatus::Holding);
    let s = until("the authenticated state", || link.state().ok());
    assert_eq!(s.positions, vec![0.1, 0.2, 0.3], "only the tagged state counts");
    until("counters", || {
        let st = link.stats();
        (st.stray == 1 && st.unauthenticated == 2).then_some(())
    });
    assert_eq!(link.stats().states_received, 1);
}

#[test]
fn a_restarted_console_opens_a_new_session_and_its_old_commands_are_refused() {
    let mut robot = FakeRobot::new(Some(key()));
    let mut first = UdpLink::connect(&robot.addr(), "127.0.0.1:0", options(100, Some(key()))).unwrap();
    robot.accept();
    let old_epoch = robot.session.epoch();
    for _ in 0..20 {
        first.send(0, &[0.0; 3]).unwrap();
        robot.receive();
    }
    let old_commands: Vec<Vec<u8>> = robot.captured.iter().rev().take(20).cloned().collect();
    drop(first);
    let second = UdpLink::connect(&robot.addr(), "127.0.0.1:0", options(100, Some(key()))).unwrap();
    robot.accept();
    assert_ne!(robot.session.epoch(), old_epoch);
    let peer = link_addr(&robot);
    // The first console's commands, replayed from its address or the new one's.
    let replayer = UdpSocket::bind("127.0.0.1:0").unwrap();
    let refused_before = robot.refused.len();
    for d in &old_commands {
        replayer.send_to(d, robot.addr()).unwrap();
    }
    robot.socket.set_read_timeout(Some(Duration::from_millis(300))).unwrap();
    let mut buf = [0u8; 2048];
    let mut refused = Vec::new();
    while let Ok((n, from)) = robot.socket.recv_from(&mut buf) {
        if from == replayer.local_addr().unwrap() {
            refused.push(robot.session.open(&buf[..n], from, robot.now_ns()));
        }
    }
    assert_eq!(refused.len(), 20);
    assert!(
        refused.iter().all(|r| matches!(r, Err(Refusal::UnknownSession { .. }))),
        "{refused:?}"
    );
    assert_eq!(robot.session.peer(), Some(peer), "the stream was not redirected");
    assert_eq!(robot.refused.len(), refused_before);
    drop(second);
}

//! The ROS 2 robot link and mocap against a fake ros2_control robot written
//! on another DDS implementation (Eclipse Cyclone DDS, from Python:
//! `tests/ros2/fake_ros2_control.py`): discovery, names, types, CDR and QoS
//! must all agree for anything to move. All traffic stays on loopback: the
//! console's participant uses `discovery = "localhost"`, Cyclone DDS is
//! configured on 127.0.0.1. Each test has its own DDS domain, so tests
//! running side by side never see each other's topics.

use crate::common;

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::server::*;
use common::*;
use ilc_console::cli::hardware::safety_limits;
use ilc_console::clock::Pacing;
use ilc_console::control::Hardware;
use ilc_console::mocap::{Ros2Mocap, Ros2MocapConfig};
use ilc_console::robot::{LinkError, Ros2Link, Ros2LinkConfig, Ros2Mode, SafeLink};
use ilc_console::ros2::{Discovery, Participant, Reliability, Ros2Config};
use serde_json::Value;

use crate::robot_sim::{call, plan_and_approve, short_task, wait_trials};

const POSE_TOPIC: &str = "/vrpn_mocap/tool/pose";
const PERIOD_S: f64 = 1.0 / 120.0;

fn python() -> std::path::PathBuf {
    let venv = repo().join("target/test-venv/bin/python");
    std::env::var("ILC_TEST_PYTHON")
        .map(Into::into)
        .unwrap_or(if venv.exists() { venv } else { "python3".into() })
}

/// Whether Cyclone DDS's Python binding is there; when it is required
/// (`tests/run.sh` installs it) its absence fails the test.
fn cyclonedds_available() -> bool {
    let ok = Command::new(python())
        .args(["-c", "import cyclonedds.domain"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var_os("ILC_REQUIRE_CYCLONEDDS").is_none(),
            "Cyclone DDS's Python binding is missing from {}",
            python().display()
        );
        eprintln!("note: Cyclone DDS's Python binding is missing; the ROS 2 interop test is skipped");
    }
    ok
}

/// The fake robot process; its JSON events collected as they come.
struct Fake {
    child: Child,
    stdin: ChildStdin,
    events: Arc<Mutex<Vec<Value>>>,
    _dir: tempfile::TempDir,
}

impl Drop for Fake {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Fake {
    fn start(domain: u16, extra: &[&str]) -> Fake {
        let dir = tempfile::tempdir().unwrap();
        // Loopback only: multicast on 127.0.0.1 and the unicast peer there.
        let xml = write_temp(
            dir.path(),
            "cyclonedds.xml",
            r#"<CycloneDDS><Domain id="any"><General><Interfaces><NetworkInterface address="127.0.0.1" multicast="true"/></Interfaces></General><Discovery><Peers><Peer address="127.0.0.1"/></Peers><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>32</MaxAutoParticipantIndex></Discovery></Domain></CycloneDDS>"#,
        );
        let mut child = Command::new(python())
            .arg(repo().join("tests/ros2/fake_ros2_control.py"))
            .args(["--robot", repo().join("config/humanoid.toml").to_str().unwrap()])
            .args(["--domain", &domain.to_string()])
            .args(extra)
            .env("CYCLONEDDS_URI", format!("file://{}", xml.display()))
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        let stdin = child.stdin.take().unwrap();
        let stdout = child.stdout.take().unwrap();
        let events = Arc::new(Mutex::new(Vec::new()));
        let sink = events.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if let Ok(v) = serde_json::from_str::<Value>(&line) {
                    sink.lock().unwrap().push(v);
                }
            }
        });
        let fake = Fake {
            child,
            stdin,
            events,
            _dir: dir,
        };
        fake.wait_for("the fake robot up", Duration::from_secs(30), |e| e["event"] == "ready");
        fake
    }

    fn say(&mut self, command: &str) {
        writeln!(self.stdin, "{command}").unwrap();
        self.stdin.flush().unwrap();
    }

    fn events(&self, kind: &str) -> Vec<Value> {
        self.events
            .lock()
            .unwrap()
            .iter()
            .filter(|e| e["event"] == kind)
            .cloned()
            .collect()
    }

    fn wait_for(&self, what: &str, timeout: Duration, f: impl Fn(&Value) -> bool) -> Value {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(e) = self.events.lock().unwrap().iter().find(|e| f(e)) {
                return e.clone();
            }
            assert!(Instant::now() < deadline, "{what}: not within {timeout:?}");
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

fn participant(domain: u16) -> Participant {
    Participant::join(&Ros2Config {
        domain_id: Some(domain),
        discovery: Discovery::Localhost,
        peers: Vec::new(),
    })
    .unwrap()
}

fn link_config(mode: Ros2Mode) -> Ros2LinkConfig {
    let mut c: Ros2LinkConfig = toml::from_str("").unwrap();
    c.mode = mode;
    // The fake robot is Python on a shared two-core machine.
    c.silence_timeout_ms = 250.0;
    c.connect_timeout_s = 30.0;
    c
}

fn mocap_config(qos: Reliability) -> Ros2MocapConfig {
    Ros2MocapConfig {
        qos,
        rate_hz: 120.0,
        ..toml::from_str(&format!("pose_topic = \"{POSE_TOPIC}\"")).unwrap()
    }
}

fn open_link(p: &Participant, mode: Ros2Mode) -> Result<Ros2Link, LinkError> {
    let robot = humanoid();
    let joints = robot.model.joints().iter().map(|j| j.name.clone()).collect();
    let mut link = Ros2Link::open(p, &link_config(mode), joints, PERIOD_S)?;
    link.wait_connected(Duration::from_secs(30))?;
    Ok(link)
}

fn hardware(domain: u16, mode: Ros2Mode, mocap_qos: Reliability) -> Hardware {
    let p = participant(domain);
    let link = open_link(&p, mode).expect("the fake robot's joint states");
    let mocap = Ros2Mocap::open(&p, &mocap_config(mocap_qos)).unwrap();
    Hardware {
        link: Box::new(SafeLink::new(link, safety_limits(&humanoid()))),
        mocap: Box::new(mocap),
        pacing: Pacing::Realtime,
    }
}

async fn status_until(http: &reqwest::Client, base: &str, what: &str, f: impl Fn(&Value) -> bool) -> Value {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let (_, st) = call(http, base, "GET", "/api/status", None).await;
        if f(&st["hardware"]) {
            return st;
        }
        assert!(Instant::now() < deadline, "{what}: {st}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

async fn session(http: &reqwest::Client, base: &str, task: Value) -> u64 {
    call(http, base, "POST", "/api/control/take", None).await;
    let (s, session) = call(http, base, "POST", "/api/sessions", Some(task)).await;
    assert_eq!(s, 201, "{session}");
    session["id"].as_u64().unwrap()
}

fn rows(v: &Value) -> Vec<Vec<f64>> {
    serde_json::from_value(v.clone()).unwrap()
}

fn row(v: &Value) -> Vec<f64> {
    serde_json::from_value(v.clone()).unwrap()
}

/// Waits until the fake robot has seen `n` more commands than `before`.
async fn commands_seen(fake: &Fake, before: usize, n: usize) {
    let deadline = Instant::now() + Duration::from_secs(30);
    while fake.events("command").len() < before + n {
        assert!(Instant::now() < deadline, "the fake robot saw no commands");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// Waits until the fake robot is into the trial itself: past the settle
/// (a run of equal commands at the trial's first row) by 30 periods.
async fn into_the_trial(fake: &Fake) {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let c: Vec<Vec<f64>> = fake.events("command").iter().map(|c| row(&c["data"])).collect();
        let settled = c.windows(50).position(|w| w.iter().all(|r| *r == w[0]));
        if settled.is_some_and(|k| c.len() > k + 50 + 30 && c[c.len() - 1] != c[k]) {
            return;
        }
        assert!(Instant::now() < deadline, "the fake robot never got into the trial");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stream_mode_learns_against_a_cyclone_dds_robot_and_an_estop_holds_within_a_period() {
    if !cyclonedds_available() {
        return;
    }
    let domain = 101;
    let fake = Fake::start(domain, &[]);
    let dir = tempfile::tempdir().unwrap();
    let console = console_with(dir.path(), hardware(domain, Ros2Mode::Stream, Reliability::BestEffort));
    let base = spawn(console.clone()).await;
    let http = reqwest::Client::new();
    let st = status_until(&http, &base, "the controller discovered", |hw| {
        hw["link_not_ready"].is_null()
            && hw["mocap_health"]["topic"]["matched"].as_u64() >= Some(1)
            && hw["link_topics"][1]["rate_hz"].as_f64() > Some(60.0)
    })
    .await;
    let hw = &st["hardware"];
    assert_eq!(hw["link_security"], "unsecured_dds", "{hw}");
    let topics = hw["link_topics"].as_array().unwrap();
    assert_eq!(topics[0]["topic"], "/forward_position_controller/commands", "{hw}");
    assert_eq!(topics[0]["type_name"], "std_msgs/msg/Float64MultiArray", "{hw}");
    assert!(topics[0]["matched"].as_u64().unwrap() >= 1, "{hw}");
    assert_eq!(topics[1]["topic"], "/joint_states", "{hw}");
    assert!(topics[1]["matched"].as_u64().unwrap() >= 1, "{hw}");

    let id = session(&http, &base, short_task()).await;
    let mut e = Vec::new();
    for trial in 1..=3u64 {
        plan_and_approve(&http, &base, id, trial).await;
        let trials = wait_trials(&http, &base, id, trial as usize).await;
        let t = &trials[trial as usize - 1];
        assert_eq!(t["outcome"], "completed", "{t}");
        assert_eq!(t["learned_from"], true, "{t}");
        assert!(t["mocap_gap_fraction"].as_f64().unwrap() < 0.05, "{t}");
        e.push(t["e_norm"].as_f64().unwrap());
    }
    assert!(
        e[0] > 1e-3 && e[1] < e[0] && e[2] < e[1] && e[2] < e[0] / 3.0,
        "e_norm over ROS 2: {e:?}"
    );

    // What the fake controller received: trial 3's commands, every one, in
    // order, at the trial rate.
    let (_, data) = call(&http, &base, "GET", &format!("/api/sessions/{id}/trials/3"), None).await;
    let commanded = rows(&data["data"]["commanded"]);
    let seen = fake.events("command");
    let received: Vec<Vec<f64>> = seen.iter().map(|c| row(&c["data"])).collect();
    let start = received
        .windows(commanded.len())
        .position(|w| w == commanded.as_slice())
        .expect("trial 3's commands arrive whole and in order");
    let times: Vec<f64> = seen[start..start + commanded.len()]
        .iter()
        .map(|c| c["t"].as_f64().unwrap())
        .collect();
    let rate = (commanded.len() - 1) as f64 / (times[times.len() - 1] - times[0]);
    assert!((rate - 120.0).abs() < 12.0, "commands arrived at {rate:.1} Hz");

    // An e-stop mid-trial: the next command the controller sees holds the
    // measured position, within a period of the stop; then nothing moves.
    plan_and_approve(&http, &base, id, 4).await;
    let before = fake.events("command").len();
    commands_seen(&fake, before, 240).await;
    let sent = ilc_console::clock::unix_s_now();
    let (s, v) = call(&http, &base, "POST", "/api/estop", None).await;
    assert_eq!(s, 200, "{v}");
    let trials = wait_trials(&http, &base, id, 4).await;
    assert_eq!(trials[3]["outcome"], "aborted", "{}", trials[3]);
    tokio::time::sleep(Duration::from_millis(300)).await;
    let after: Vec<Value> = fake
        .events("command")
        .into_iter()
        .filter(|c| c["t"].as_f64().unwrap() >= sent)
        .collect();
    let hold = after.last().expect("a hold after the stop");
    assert!(after.len() <= 8, "commands went on after the stop: {}", after.len());
    let hold_s = hold["t"].as_f64().unwrap() - sent;
    // The fake looks for messages once per period itself.
    assert!(
        hold_s < 3.0 * PERIOD_S,
        "the hold arrived {:.1} ms after the stop",
        hold_s * 1e3
    );
    let (q, measured) = (row(&hold["data"]), row(&hold["measured"]));
    let gap = q.iter().zip(&measured).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(gap < 0.01, "the hold is the measured position (off by {gap:.4} rad)");
    // Every command after the stop (periods already in flight, then the
    // holds) arrived before the last hold, within 3 periods: nothing later.
    eprintln!(
        "ros2 stream: e_norm {e:?}, commands at {rate:.1} Hz, hold {:.1} ms after the stop",
        hold_s * 1e3
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn trajectory_mode_sends_the_approved_motion_whole_and_an_estop_stops_it() {
    if !cyclonedds_available() {
        return;
    }
    let domain = 102;
    let fake = Fake::start(domain, &[]);
    let dir = tempfile::tempdir().unwrap();
    let console = console_with(
        dir.path(),
        hardware(domain, Ros2Mode::Trajectory, Reliability::BestEffort),
    );
    let base = spawn(console.clone()).await;
    let http = reqwest::Client::new();
    status_until(&http, &base, "the trajectory controller discovered", |hw| {
        hw["link_not_ready"].is_null()
            && hw["link_topics"][0]["topic"] == "/joint_trajectory_controller/joint_trajectory"
    })
    .await;
    // The writing task: 10 s at 120 Hz, with its approach, about 200 KB.
    let id = session(&http, &base, serde_json::json!({"task": "lemniscate"})).await;
    plan_and_approve(&http, &base, id, 1).await;
    let trials = wait_trials(&http, &base, id, 1).await;
    assert_eq!(trials[0]["outcome"], "completed", "{}", trials[0]);
    let (_, data) = call(&http, &base, "GET", &format!("/api/sessions/{id}/trials/1"), None).await;
    let commanded = rows(&data["data"]["commanded"]);
    let sent = fake.events("trajectory");
    assert_eq!(sent.len(), 3, "the trajectory and the hold after it: {sent:?}");
    let t = &sent[0];
    let points = t["points"].as_u64().unwrap() as usize;
    assert!(
        points > commanded.len() + 120,
        "approach, settle, trial and tail: {points}"
    );
    assert!(t["bytes"].as_u64().unwrap() > 150_000, "{}", t["bytes"]);
    let joints: Vec<String> = humanoid().model.joints().iter().map(|j| j.name.clone()).collect();
    assert_eq!(t["joint_names"], serde_json::json!(joints));
    assert_eq!(row(&t["last"]), commanded[commanded.len() - 1]);
    assert!((t["last_time_s"].as_f64().unwrap() - points as f64 * PERIOD_S).abs() < 1e-6);
    // The robot followed the trajectory it was sent, period by period.
    let measured = rows(&data["data"]["measured_joints"]);
    let worst = commanded
        .iter()
        .zip(&measured)
        .flat_map(|(c, m)| c.iter().zip(m).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max);
    assert!(worst < 0.05, "tracking error {worst:.4} rad");
    // The hold after the trial: no points (stop here), then where it is.
    assert_eq!(sent[1]["points"], 0);
    assert_eq!(sent[2]["points"], 1);

    // An e-stop mid-trial: an empty trajectory within a period, then the
    // measured position.
    plan_and_approve(&http, &base, id, 2).await;
    fake.wait_for("the second trajectory", Duration::from_secs(30), |e| {
        e["event"] == "trajectory" && e["points"].as_u64() > Some(1000)
    });
    tokio::time::sleep(Duration::from_millis(3000)).await;
    let at = ilc_console::clock::unix_s_now();
    let (s, v) = call(&http, &base, "POST", "/api/estop", None).await;
    assert_eq!(s, 200, "{v}");
    let trials = wait_trials(&http, &base, id, 2).await;
    assert_eq!(trials[1]["outcome"], "aborted", "{}", trials[1]);
    let stop = fake.wait_for("the stop", Duration::from_secs(5), |e| {
        e["event"] == "trajectory" && e["t"].as_f64() >= Some(at) && e["points"] == 0
    });
    let stop_s = stop["t"].as_f64().unwrap() - at;
    assert!(
        stop_s < 3.0 * PERIOD_S,
        "the stop arrived {:.1} ms after the e-stop",
        stop_s * 1e3
    );
    let held = fake.wait_for("the held position", Duration::from_secs(5), |e| {
        e["event"] == "trajectory" && e["t"].as_f64() >= Some(at) && e["points"] == 1
    });
    let gap = row(&held["last"])
        .iter()
        .zip(row(&held["measured"]))
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(
        gap < 0.01,
        "the held position is where the robot is (off by {gap:.4} rad)"
    );
    eprintln!(
        "ros2 trajectory: {points} points, {} bytes, stop {:.1} ms after the e-stop",
        t["bytes"],
        stop_s * 1e3
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_missing_joint_or_controller_refuses_before_anything_moves() {
    if !cyclonedds_available() {
        return;
    }
    // A joint the config controls is not in /joint_states: refused by name.
    let renamed = Fake::start(103, &["--rename", "j23_r_elbow=r_elbow"]);
    let e = open_link(&participant(103), Ros2Mode::Stream).err().expect("refused");
    assert!(
        e.to_string().contains("joint `j23_r_elbow` is not in /joint_states"),
        "{e}"
    );
    assert!(e.to_string().contains("r_elbow"), "it says what the robot names: {e}");
    drop(renamed);

    // Nothing subscribes to the command topic: approval is refused, saying so.
    let fake = Fake::start(104, &["--no-controller"]);
    let dir = tempfile::tempdir().unwrap();
    let console = console_with(dir.path(), hardware(104, Ros2Mode::Stream, Reliability::BestEffort));
    let base = spawn(console.clone()).await;
    let http = reqwest::Client::new();
    let st = status_until(&http, &base, "the missing controller reported", |hw| {
        hw["link_alive"] == true && hw["link_not_ready"].is_string()
    })
    .await;
    let reason = st["hardware"]["link_not_ready"].as_str().unwrap().to_string();
    assert!(
        reason.contains("no controller is listening on /forward_position_controller/commands"),
        "{reason}"
    );
    assert_eq!(st["hardware"]["link_topics"][0]["matched"], 0);
    let id = session(&http, &base, short_task()).await;
    let (s, p) = call(&http, &base, "POST", &format!("/api/sessions/{id}/plan"), None).await;
    assert_eq!(s, 200, "{p}");
    let (s, v) = call(
        &http,
        &base,
        "POST",
        &format!("/api/sessions/{id}/approve"),
        Some(serde_json::json!({"plan_id": p["plan_id"]})),
    )
    .await;
    assert_eq!(s, 409, "{v}");
    assert!(v.to_string().contains("no controller is listening"), "{v}");
    let (_, st) = call(&http, &base, "GET", &format!("/api/sessions/{id}"), None).await;
    assert_eq!(st["state"], "pending_approval", "the plan is kept: {st}");
    assert_eq!(st["trials"].as_array().map(Vec::len), Some(0), "{st}");
    drop(fake);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn silent_joint_states_abort_the_trial_and_the_link_recovers_when_they_return() {
    if !cyclonedds_available() {
        return;
    }
    let domain = 105;
    let mut fake = Fake::start(domain, &[]);
    let dir = tempfile::tempdir().unwrap();
    let console = console_with(dir.path(), hardware(domain, Ros2Mode::Stream, Reliability::BestEffort));
    let base = spawn(console.clone()).await;
    let http = reqwest::Client::new();
    status_until(&http, &base, "the controller discovered", |hw| {
        hw["link_not_ready"].is_null()
    })
    .await;
    let id = session(&http, &base, short_task()).await;
    plan_and_approve(&http, &base, id, 1).await;
    into_the_trial(&fake).await;
    fake.say("silence");
    let trials = wait_trials(&http, &base, id, 1).await;
    let t = &trials[0];
    assert_eq!(t["outcome"], "aborted", "{t}");
    assert!(t["abort_reason"].as_str().unwrap().contains("silent"), "{t}");
    let (s, data) = call(&http, &base, "GET", &format!("/api/sessions/{id}/trials/1"), None).await;
    assert_eq!(s, 200);
    let samples = t["samples"].as_u64().unwrap();
    assert!(samples > 0, "{t}");
    assert_eq!(data["data"]["times_s"].as_array().unwrap().len() as u64, samples);
    status_until(&http, &base, "the link reported silent", |hw| hw["link_alive"] == false).await;
    // A hold needs a fresh measurement: nothing was sent back to where the
    // robot was when it fell silent (the controller keeps its last command).
    let seen = fake.events("command").len();
    let (_, st) = call(&http, &base, "GET", "/api/status", None).await;
    let ticks = st["hardware"]["idle_ticks"].as_u64().unwrap();
    status_until(&http, &base, "a few heartbeats while silent", |hw| {
        hw["idle_ticks"].as_u64().unwrap_or(0) >= ticks + 5
    })
    .await;
    assert_eq!(
        fake.events("command").len(),
        seen,
        "nothing is commanded while the robot is silent"
    );
    fake.say("resume");
    status_until(&http, &base, "the link alive again", |hw| hw["link_alive"] == true).await;
    plan_and_approve(&http, &base, id, 2).await;
    let trials = wait_trials(&http, &base, id, 2).await;
    assert_eq!(trials[1]["outcome"], "completed", "{}", trials[1]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_mocap_topic_with_the_wrong_qos_shows_in_health_and_is_refused_before_motion() {
    if !cyclonedds_available() {
        return;
    }
    let domain = 106;
    // The driver publishes best effort (sensor data); the console asks for reliable.
    let fake = Fake::start(domain, &["--pose-qos", "best_effort"]);
    let dir = tempfile::tempdir().unwrap();
    let console = console_with(dir.path(), hardware(domain, Ros2Mode::Stream, Reliability::Reliable));
    let base = spawn(console.clone()).await;
    let http = reqwest::Client::new();
    let st = status_until(&http, &base, "the QoS mismatch shown", |hw| {
        hw["link_not_ready"].is_null()
            && hw["mocap_health"]["topic"]["unmatched"]
                .as_array()
                .is_some_and(|u| !u.is_empty())
    })
    .await;
    let topic = &st["hardware"]["mocap_health"]["topic"];
    assert_eq!(topic["matched"], 0, "{topic}");
    assert!(
        topic["unmatched"][0].as_str().unwrap().contains("reliability"),
        "{topic}"
    );
    let id = session(&http, &base, short_task()).await;
    plan_and_approve(&http, &base, id, 1).await;
    let trials = wait_trials(&http, &base, id, 1).await;
    let t = &trials[0];
    assert_eq!(t["outcome"], "aborted", "{t}");
    assert!(
        t["abort_reason"].as_str().unwrap().contains("cannot be received"),
        "{t}"
    );
    assert_eq!(t["samples"], 0, "{t}");
    // Nothing moved: what reached the controller only held it where it was.
    for c in fake.events("command") {
        let gap = row(&c["data"])
            .iter()
            .zip(row(&c["measured"]))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(gap < 1e-3, "a command that moves the robot: {c}");
    }
}

/// A child process, killed with the test.
struct Process(Child);
impl Drop for Process {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// docs/ros2.md's walk-through: `robot-sim --ros2` and `serve` with the
/// example config, two processes talking ROS 2 only, and the console learns.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn robot_sim_ros2_and_the_example_config_run_the_whole_loop_over_ros2() {
    const TOKEN: &str = "ros2-walkthrough-operator-token";
    let domain = 107;
    let dir = tempfile::tempdir().unwrap();
    let example = std::fs::read_to_string(repo().join("config/humanoid-ros2.toml")).unwrap();
    assert!(example.contains("domain_id = 0\n"));
    let config = example
        .replace("domain_id = 0\n", &format!("domain_id = {domain}\n"))
        .replace("\"../assets/", &format!("\"{}/assets/", repo().display()));
    let config = write_temp(dir.path(), "humanoid-ros2.toml", &config);
    let _sim = Process(
        Command::new(env!("CARGO_BIN_EXE_ilc-console"))
            .args(["robot-sim", "--ros2", "--ros2-domain", &domain.to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap(),
    );
    let mut serve = Command::new(env!("CARGO_BIN_EXE_ilc-console"))
        .args(["serve", "--bind", "127.0.0.1:0", "--config"])
        .arg(&config)
        .arg("--data-dir")
        .arg(dir.path().join("data"))
        .env("ILC_OPERATOR_TOKEN", TOKEN)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let stdout = serve.stdout.take().unwrap();
    let _serve = Process(serve);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let mut printed = Vec::new();
    let base = loop {
        let line = rx
            .recv_timeout(Duration::from_secs(60))
            .expect("serve prints its address");
        if let Some(("console", b)) = crate::common::process::listening(&line) {
            break b;
        }
        printed.push(line);
    };
    while let Ok(line) = rx.recv_timeout(Duration::from_millis(500)) {
        printed.push(line);
    }
    assert!(
        printed.iter().any(|l| l.contains("plain DDS")),
        "serve warns of plain DDS: {printed:?}"
    );
    let http = reqwest::Client::new();
    let api = |method: &'static str, path: String, body: Option<Value>| {
        let (http, base) = (http.clone(), base.clone());
        async move {
            let mut req = http
                .request(method.parse().unwrap(), format!("{base}{path}"))
                .bearer_auth(TOKEN);
            if let Some(b) = body {
                req = req.json(&b);
            }
            let resp = req.send().await.unwrap();
            let s = resp.status().as_u16();
            (s, resp.json::<Value>().await.unwrap_or(Value::Null))
        }
    };
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let (_, st) = api("GET", "/api/status".into(), None).await;
        let hw = &st["hardware"];
        if hw["link_not_ready"].is_null() && hw["mocap_health"]["rate_hz"].as_f64() > Some(50.0) {
            assert!(hw["link"].as_str().unwrap().starts_with("ros2 stream"), "{hw}");
            break;
        }
        assert!(Instant::now() < deadline, "robot-sim --ros2 not discovered: {st}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    api("POST", "/api/control/take".into(), None).await;
    let (s, session) = api("POST", "/api/sessions".into(), Some(short_task())).await;
    assert_eq!(s, 201, "{session}");
    let id = session["id"].as_u64().unwrap();
    let mut e = Vec::new();
    for trial in 1..=2u64 {
        let (s, p) = api("POST", format!("/api/sessions/{id}/plan"), None).await;
        assert_eq!(s, 200, "{p}");
        let (s, v) = api(
            "POST",
            format!("/api/sessions/{id}/approve"),
            Some(serde_json::json!({"plan_id": p["plan_id"]})),
        )
        .await;
        assert_eq!(s, 202, "{v}");
        let deadline = Instant::now() + Duration::from_secs(60);
        let t = loop {
            let (_, st) = api("GET", format!("/api/sessions/{id}"), None).await;
            let trials = st["trials"].as_array().cloned().unwrap_or_default();
            if trials.len() as u64 >= trial && st["state"] != "executing" {
                break trials[trial as usize - 1].clone();
            }
            assert!(Instant::now() < deadline, "trial {trial}: {st}");
            tokio::time::sleep(Duration::from_millis(50)).await;
        };
        assert_eq!(t["outcome"], "completed", "{t}");
        e.push(t["e_norm"].as_f64().unwrap());
    }
    assert!(e[0] > 1e-3 && e[1] < e[0] / 3.0, "learning over ROS 2: {e:?}");
}

/// A ROS 2 config that cannot work is refused at load, naming the key
/// (or, for a value of a tagged section, the values it takes).
#[test]
fn bad_ros2_settings_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "[server.robot_link]\nkind = \"ros2\"\ncommand_topic = \"/a b\"\n",
            "command_topic",
        ),
        (
            "[server.robot_link]\nkind = \"ros2\"\nsilence_timeout_ms = 0\n",
            "silence_timeout_ms",
        ),
        (
            "[server.robot_link]\nkind = \"ros2\"\nmode = \"teleport\"\n",
            "expected `stream` or `trajectory`",
        ),
        (
            "[server.robot_link]\nkind = \"ros2\"\n[server.ros2]\ndomain_id = 300\n",
            "domain_id",
        ),
        (
            "[server.robot_link]\nkind = \"ros2\"\n[server.ros2]\npeers = [\"10.1.2.3\"]\n",
            "peers",
        ),
        ("[server.mocap]\nkind = \"ros2\"\n", "pose_topic"),
        (
            "[server.mocap]\nkind = \"ros2\"\npose_topic = \"/p\"\nqos = \"sometimes\"\n",
            "expected `reliable` or `best_effort`",
        ),
    ];
    for (i, (server, key)) in cases.iter().enumerate() {
        let path = write_temp(dir.path(), &format!("c{i}.toml"), &format!("[server]\n{server}"));
        let e = ilc_console::config::load_server(&path)
            .err()
            .unwrap_or_else(|| panic!("accepted: {server}"));
        assert!(e.to_string().contains(key), "{server} → {e}");
    }
    let ok = write_temp(
        dir.path(),
        "ok.toml",
        "[server.robot_link]\nkind = \"ros2\"\nmode = \"trajectory\"\n[server.mocap]\nkind = \"ros2\"\npose_topic = \"/vrpn_mocap/tool/pose\"\n[server.ros2]\ndomain_id = 3\ndiscovery = \"subnet\"\n",
    );
    let s = ilc_console::config::load_server(&ok).unwrap();
    assert_eq!(s.ros2.domain_id, Some(3));
    assert_eq!(s.ros2.discovery, Discovery::Subnet);
}

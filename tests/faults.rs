//! Faults injected through test doubles around the simulated robot: a panic
//! in the trial thread, a disk that refuses writes, non-finite measurements,
//! a robot reporting a fault, a robot moved while held, stale approvals and
//! the e-stop in every phase. Each ends the trial with a reason, leaves the
//! robot holding, and the console usable.

use crate::common;

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::server::*;
use ilc_console::access::{Principal, Role};
use ilc_console::clock::Pacing;
use ilc_console::console::Console;
use ilc_console::control::Hardware;
use ilc_console::error::ConsoleError;
use ilc_console::ids::SessionId;
use ilc_console::mocap::{MocapError, MocapFrame, MocapSource};
use ilc_console::recording::{OpenRecording, RecordingFile};
use ilc_console::robot::{JointState, LinkError, RobotLink, RobotStatus};
use ilc_console::session::SessionState;

/// What a test tells the doubles to do, and what they saw.
#[derive(Default)]
struct Faults {
    /// Panic on this send (1-based; 0: never). Cleared once it fired.
    panic_at_send: AtomicU64,
    /// Report `fault` status from this send on (0: never).
    fault_from_send: AtomicU64,
    /// Report a NaN joint from this send on (0: never).
    nan_joint_from_send: AtomicU64,
    /// Offset every measured joint by this much (the robot drifted while held).
    drift: Mutex<f64>,
    /// Deliver a NaN mocap pose from this poll on (0: never).
    nan_pose_from_poll: AtomicU64,
    /// Scale every mocap position by this (a units mistake); `None`: as measured.
    mocap_scale: Mutex<Option<f64>>,
    /// Move the first pose delivered at or after this poll by 1 m (a marker
    /// swap), once (0: never).
    jump_from_poll: AtomicU64,
    /// Turn every mocap pose by this, in the world (a registration mistake).
    mocap_turn: Mutex<Option<ilc_core::nalgebra::UnitQuaternion<f64>>>,
    /// Panic on this mocap poll (1-based; 0: never). Cleared once it fired.
    panic_at_poll: AtomicU64,
    /// Panic on the next state read, once (between trials: the idle heartbeat).
    panic_on_state: std::sync::atomic::AtomicBool,
    /// Every state read fails (a robot that has not answered yet).
    silent: std::sync::atomic::AtomicBool,
    sends: AtomicU64,
    holds: AtomicU64,
    polls: AtomicU64,
    /// When each hold arrived.
    hold_times: Mutex<Vec<Instant>>,
}

struct FaultyLink {
    inner: Box<dyn RobotLink>,
    faults: Arc<Faults>,
}

impl RobotLink for FaultyLink {
    fn joint_count(&self) -> usize {
        self.inner.joint_count()
    }
    fn period_s(&self) -> f64 {
        self.inner.period_s()
    }
    fn send(&mut self, seq: u64, positions: &[f64]) -> Result<(), LinkError> {
        let n = self.faults.sends.fetch_add(1, Ordering::SeqCst) + 1;
        if self.faults.panic_at_send.load(Ordering::SeqCst) == n {
            self.faults.panic_at_send.store(0, Ordering::SeqCst);
            panic!("injected panic at send {n}");
        }
        self.inner.send(seq, positions)
    }
    fn state(&mut self) -> Result<JointState, LinkError> {
        if self.faults.panic_on_state.swap(false, Ordering::SeqCst) {
            panic!("injected panic in a state read");
        }
        if self.faults.silent.load(Ordering::SeqCst) {
            return Err(LinkError::Silent { silent_ms: 1000.0 });
        }
        let mut s = self.inner.state()?;
        let n = self.faults.sends.load(Ordering::SeqCst);
        let from = |a: &AtomicU64| {
            let v = a.load(Ordering::SeqCst);
            v > 0 && n >= v
        };
        if from(&self.faults.fault_from_send) {
            s.status = RobotStatus::Fault;
        }
        if from(&self.faults.nan_joint_from_send) {
            s.positions[3] = f64::NAN;
        }
        let d = *self.faults.drift.lock().unwrap();
        for p in &mut s.positions {
            *p += d;
        }
        Ok(s)
    }
    fn hold(&mut self) -> Result<(), LinkError> {
        self.faults.holds.fetch_add(1, Ordering::SeqCst);
        self.faults.hold_times.lock().unwrap().push(Instant::now());
        self.inner.hold()
    }
}

struct FaultyMocap {
    inner: Box<dyn MocapSource>,
    faults: Arc<Faults>,
}

impl MocapSource for FaultyMocap {
    fn poll(&mut self) -> Result<Vec<MocapFrame>, MocapError> {
        let n = self.faults.polls.fetch_add(1, Ordering::SeqCst) + 1;
        if self.faults.panic_at_poll.load(Ordering::SeqCst) == n {
            self.faults.panic_at_poll.store(0, Ordering::SeqCst);
            panic!("injected panic at poll {n}");
        }
        let mut frames = self.inner.poll()?;
        if let Some(k) = *self.faults.mocap_scale.lock().unwrap() {
            for p in frames.iter_mut().filter_map(|f| f.pose.as_mut()) {
                p.translation.vector *= k;
            }
        }
        let jump = self.faults.jump_from_poll.load(Ordering::SeqCst);
        if jump > 0
            && n >= jump
            && let Some(p) = frames.iter_mut().find_map(|f| f.pose.as_mut())
        {
            p.translation.vector.x += 1.0;
            self.faults.jump_from_poll.store(0, Ordering::SeqCst);
        }
        if let Some(r) = *self.faults.mocap_turn.lock().unwrap() {
            for p in frames.iter_mut().filter_map(|f| f.pose.as_mut()) {
                *p = ilc_core::nalgebra::Isometry3::from_parts(ilc_core::nalgebra::Translation3::identity(), r) * *p;
            }
        }
        let from = self.faults.nan_pose_from_poll.load(Ordering::SeqCst);
        if from > 0 && n >= from {
            for f in &mut frames {
                if let Some(p) = &mut f.pose {
                    p.translation.vector.x = f64::NAN;
                }
            }
        }
        Ok(frames)
    }
    fn rate_hz(&self) -> f64 {
        self.inner.rate_hz()
    }
    fn idle(&mut self, duration_s: f64) {
        self.inner.idle(duration_s);
    }
}

/// A file that takes `budget` bytes and then refuses every write.
struct FailingFile {
    file: std::fs::File,
    budget: Arc<AtomicU64>,
}

impl std::io::Write for FailingFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let left = self.budget.load(Ordering::SeqCst);
        if left < buf.len() as u64 {
            return Err(std::io::Error::other("injected: no space left on device"));
        }
        self.budget.fetch_sub(buf.len() as u64, Ordering::SeqCst);
        self.file.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

impl std::io::Seek for FailingFile {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        self.file.seek(pos)
    }
}

impl RecordingFile for FailingFile {
    fn sync(&mut self) -> std::io::Result<()> {
        self.file.sync_data()
    }
}

fn faulty_hardware(pacing: Pacing) -> (Hardware, Arc<Faults>) {
    let faults = Arc::new(Faults::default());
    let sim = sim_hardware(pacing);
    (
        Hardware {
            link: Box::new(FaultyLink {
                inner: sim.link,
                faults: faults.clone(),
            }),
            mocap: Box::new(FaultyMocap {
                inner: sim.mocap,
                faults: faults.clone(),
            }),
            pacing,
        },
        faults,
    )
}

fn alice() -> Principal {
    Principal {
        name: "alice".into(),
        role: Role::Operator,
    }
}

fn viewer() -> Principal {
    Principal {
        name: "victor".into(),
        role: Role::Viewer,
    }
}

/// A glass session with control taken.
fn session(console: &Arc<Console>) -> u64 {
    console.access.take_control(&alice(), None).unwrap();
    let req = serde_json::from_value(serde_json::json!({"task": "glass", "max_trials": 30})).unwrap();
    (console.create_session(&alice(), req).unwrap().id).0
}

/// Plans and approves the next trial, waits for it to be booked, returns its row.
fn run_trial(console: &Arc<Console>, id: u64) -> ilc_console::session::TrialMeta {
    let preview = console.plan(&alice(), SessionId(id)).unwrap();
    console
        .approve(&alice(), SessionId(id), Some(&preview.plan_id), false)
        .unwrap();
    assert!(console.wait_idle(), "the trial was booked");
    console.sessions.trials(SessionId(id)).unwrap().last().unwrap().clone()
}

/// Blocks until the trial streams sample `index` (seen on the event bus).
fn wait_for_sample(events: &mut tokio::sync::broadcast::Receiver<Arc<ilc_console::events::Published>>, index: u64) {
    let end = Instant::now() + Duration::from_secs(30);
    loop {
        assert!(Instant::now() < end, "no live sample {index} within 30 s");
        match events.try_recv() {
            Ok(published) => {
                let e: serde_json::Value = serde_json::from_str(&published.json).unwrap();
                if e["type"] == "sample" && e["index"].as_u64().unwrap() >= index {
                    return;
                }
            }
            Err(tokio::sync::broadcast::error::TryRecvError::Empty) => std::thread::sleep(Duration::from_millis(2)),
            Err(e) => panic!("event bus: {e}"),
        }
    }
}

fn wait_until(what: &str, deadline: Duration, mut f: impl FnMut() -> bool) {
    let end = Instant::now() + deadline;
    while !f() {
        assert!(Instant::now() < end, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn a_panic_in_the_trial_thread_fails_the_trial_holds_and_the_console_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let (hw, faults) = faulty_hardware(Pacing::Fast);
    let console = console_with(dir.path(), hw);
    let id = session(&console);
    // From where trial 1 left the robot (the end of the glass line), trial
    // 2's approach back to its start and the settle take about 450 sends
    // (deterministic: seeded simulator, fast pacing): panic inside the trial.
    assert_eq!(run_trial(&console, id).outcome.as_str(), "completed");
    let sends = faults.sends.load(Ordering::SeqCst);
    faults.panic_at_send.store(sends + 900, Ordering::SeqCst);
    let holds_before = faults.holds.load(Ordering::SeqCst);
    let t = run_trial(&console, id);
    assert_eq!(t.outcome.as_str(), "failed");
    assert!(t.abort_reason.as_deref().unwrap().contains("injected panic"), "{t:?}");
    assert!(!t.learned_from);
    assert!(t.samples > 100 && t.samples < 721, "{}", t.samples);
    assert!(
        faults.holds.load(Ordering::SeqCst) > holds_before,
        "the robot was told to hold"
    );
    assert!(!console.control.busy());
    assert_eq!(console.sessions.view(SessionId(id)).unwrap().state, SessionState::Ready);
    // The e-stop still works and resets; the next trial runs normally.
    console.emergency_stop(&viewer());
    console.reset_emergency_stop(&alice()).unwrap();
    let t3 = run_trial(&console, id);
    assert_eq!(t3.trial, 3);
    assert_eq!(t3.outcome.as_str(), "completed");
    let kinds: Vec<String> = console
        .sessions
        .journal_entries(Some(id), 100)
        .unwrap()
        .into_iter()
        .map(|r| r.kind)
        .collect();
    assert_eq!(kinds.iter().filter(|k| *k == "trial_ended").count(), 3, "{kinds:?}");
}

#[test]
fn a_disk_that_refuses_writes_fails_the_trial_and_the_session_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let budget = Arc::new(AtomicU64::new(u64::MAX));
    let b = budget.clone();
    let open: OpenRecording = Arc::new(move |path: &std::path::Path| {
        Ok(Box::new(FailingFile {
            file: std::fs::File::create(path)?,
            budget: b.clone(),
        }) as Box<dyn RecordingFile>)
    });
    let mut options = options(dir.path());
    options.open_recording = open;
    let console = Console::new(options, sim_hardware(Pacing::Realtime)).unwrap();
    let id = session(&console);
    // The header and schemas fit; the first chunk of samples does not.
    budget.store(6_000, Ordering::SeqCst);
    let t = run_trial(&console, id);
    assert_eq!(t.outcome.as_str(), "failed", "{t:?}");
    assert!(t.abort_reason.as_deref().unwrap().contains("recording failed"), "{t:?}");
    assert!(
        t.samples < 721,
        "the trial stopped when the recording failed: {} samples",
        t.samples
    );
    assert!(!t.learned_from);
    // Writes work again: the next trial records and completes.
    budget.store(u64::MAX, Ordering::SeqCst);
    assert_eq!(run_trial(&console, id).outcome.as_str(), "completed");
    let bytes = std::fs::read(console.sessions.trial_recording(SessionId(id), 2).unwrap()).unwrap();
    assert!(mcap::Summary::read(&bytes).unwrap().is_some());
}

#[test]
fn non_finite_measurements_fail_the_trial_instead_of_reaching_the_learner() {
    let dir = tempfile::tempdir().unwrap();
    let (hw, faults) = faulty_hardware(Pacing::Fast);
    let console = console_with(dir.path(), hw);
    let id = session(&console);
    faults.nan_pose_from_poll.store(50, Ordering::SeqCst);
    let t = run_trial(&console, id);
    assert_eq!(t.outcome.as_str(), "failed");
    assert!(
        t.abort_reason.as_deref().unwrap().contains("non-finite mocap pose"),
        "{t:?}"
    );
    assert!(t.e_norm.is_none() && !t.learned_from);
    faults.nan_pose_from_poll.store(0, Ordering::SeqCst);
    let sends = faults.sends.load(Ordering::SeqCst);
    faults.nan_joint_from_send.store(sends + 300, Ordering::SeqCst);
    let t = run_trial(&console, id);
    assert_eq!(t.outcome.as_str(), "failed");
    assert!(
        t.abort_reason
            .as_deref()
            .unwrap()
            .contains("non-finite joint measurement"),
        "{t:?}"
    );
    faults.nan_joint_from_send.store(0, Ordering::SeqCst);
    assert_eq!(run_trial(&console, id).outcome.as_str(), "completed");
}

#[test]
fn a_fault_reported_by_the_robot_aborts_the_trial_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let (hw, faults) = faulty_hardware(Pacing::Realtime);
    let console = console_with(dir.path(), hw);
    let id = session(&console);
    let mut events = console.events().subscribe();
    let preview = console.plan(&alice(), SessionId(id)).unwrap();
    console
        .approve(&alice(), SessionId(id), Some(&preview.plan_id), false)
        .unwrap();
    wait_for_sample(&mut events, 30);
    let sends = faults.sends.load(Ordering::SeqCst);
    faults.fault_from_send.store(sends + 1, Ordering::SeqCst);
    assert!(console.wait_idle());
    let t = console.sessions.trials(SessionId(id)).unwrap()[0].clone();
    assert_eq!(t.outcome.as_str(), "aborted");
    assert_eq!(t.abort_reason.as_deref(), Some("the robot reports a fault"));
    assert!(t.samples > 0 && t.samples < 721);
}

#[test]
fn a_robot_moved_while_held_is_refused_before_anything_moves() {
    let dir = tempfile::tempdir().unwrap();
    let (hw, faults) = faulty_hardware(Pacing::Fast);
    let mut options = options(dir.path());
    options.exec.held_settle_s = 0.0;
    let console = Console::new(options, hw).unwrap();
    let id = session(&console);
    assert_eq!(run_trial(&console, id).outcome.as_str(), "completed");
    // The control thread takes the held position at its next heartbeat.
    let ticks = console.control.status().idle_ticks;
    wait_until("a heartbeat after the trial", Duration::from_secs(5), || {
        console.control.status().idle_ticks > ticks
    });
    *faults.drift.lock().unwrap() = 0.2;
    let sends = faults.sends.load(Ordering::SeqCst);
    let t = run_trial(&console, id);
    assert_eq!(t.outcome.as_str(), "aborted");
    assert!(t.abort_reason.as_deref().unwrap().starts_with("start refused"), "{t:?}");
    assert_eq!(t.samples, 0);
    assert_eq!(faults.sends.load(Ordering::SeqCst), sends, "not one command was sent");
}

#[test]
fn an_approval_is_bound_to_the_exact_plan() {
    let dir = tempfile::tempdir().unwrap();
    let console = console(dir.path());
    let id = session(&console);
    let first = console.plan(&alice(), SessionId(id)).unwrap();
    console
        .approve(&alice(), SessionId(id), Some(&first.plan_id), false)
        .unwrap();
    assert!(console.wait_idle());
    // Trial 2's command is another command: trial 1's id does not approve it.
    let second = console.plan(&alice(), SessionId(id)).unwrap();
    assert_ne!(first.plan_id, second.plan_id);
    let stale = console
        .approve(&alice(), SessionId(id), Some(&first.plan_id), false)
        .unwrap_err();
    assert!(
        matches!(stale, ilc_console::error::ConsoleError::StalePlan { .. }),
        "{stale}"
    );
    assert!(matches!(
        console.approve(&alice(), SessionId(id), None, false).unwrap_err(),
        ilc_console::error::ConsoleError::MissingPlanId { .. }
    ));
    assert!(!console.control.busy(), "nothing ran");
    // plan -> reject -> change gamma -> plan: gamma acts on the next update,
    // so the command and its id are the same; the id names a command, not an event.
    console
        .reject(&alice(), SessionId(id), Some("check gamma".into()))
        .unwrap();
    let patch = serde_json::from_value(serde_json::json!({"gamma": 0.6})).unwrap();
    console.update_settings(&alice(), SessionId(id), patch).unwrap();
    let again = console.plan(&alice(), SessionId(id)).unwrap();
    assert_eq!(again.plan_id, second.plan_id);
    console
        .approve(&alice(), SessionId(id), Some(&again.plan_id), false)
        .unwrap();
    assert!(console.wait_idle());
    let t = console.sessions.trials(SessionId(id)).unwrap()[1].clone();
    assert_eq!(t.plan_id.as_ref(), Some(&again.plan_id));
    // Trial 3's plan, after the gamma change took effect, differs again.
    let third = console.plan(&alice(), SessionId(id)).unwrap();
    assert_ne!(third.plan_id, again.plan_id);
    let v = console.sessions.view(SessionId(id)).unwrap();
    assert_eq!(v.rejected[0].plan_id.as_ref(), Some(&second.plan_id));
    let approvals: Vec<_> = console
        .sessions
        .journal_entries(Some(id), 100)
        .unwrap()
        .into_iter()
        .filter(|r| r.kind == "approved")
        .collect();
    assert_eq!(approvals.len(), 2);
    assert_eq!(approvals[1].detail["plan_id"], again.plan_id.as_str());
    assert_eq!(approvals[1].actor, "alice");
}

/// E-stop in each phase: nothing moves afterwards, and the hold reaches the
/// robot within a few control periods of the request.
#[test]
fn the_estop_works_while_planning_pending_approaching_and_tracking() {
    let dir = tempfile::tempdir().unwrap();
    let (hw, faults) = faulty_hardware(Pacing::Realtime);
    let console = console_with(dir.path(), hw);
    let id = session(&console);
    let period = Duration::from_secs_f64(1.0 / 120.0);
    let holds_within = |before: u64, from: Instant| {
        wait_until("a hold", Duration::from_secs(2), || {
            faults.holds.load(Ordering::SeqCst) > before
        });
        let t = *faults.hold_times.lock().unwrap().last().unwrap();
        t.saturating_duration_since(from)
    };

    // While planning: the plan completes, but cannot be approved.
    let c = console.clone();
    let planning = std::thread::spawn(move || c.plan(&alice(), SessionId(id)));
    let before = faults.holds.load(Ordering::SeqCst);
    let at = Instant::now();
    console.emergency_stop(&viewer());
    let delay = holds_within(before, at);
    assert!(delay < 3 * period, "hold {delay:?} after the e-stop while planning");
    let preview = planning.join().unwrap().unwrap();
    let refused = console
        .approve(&alice(), SessionId(id), Some(&preview.plan_id), false)
        .unwrap_err();
    assert_eq!(
        refused,
        ilc_console::error::ConsoleError::Control(ilc_console::control::ControlError::EstopLatched)
    );
    console.reset_emergency_stop(&alice()).unwrap();

    // While pending.
    let before = faults.holds.load(Ordering::SeqCst);
    let at = Instant::now();
    console.emergency_stop(&viewer());
    let delay = holds_within(before, at);
    assert!(delay < 3 * period, "hold {delay:?} after the e-stop while pending");
    assert!(
        console
            .approve(&alice(), SessionId(id), Some(&preview.plan_id), false)
            .is_err()
    );
    console.reset_emergency_stop(&alice()).unwrap();

    // During the move to the start pose (the approach lasts at least 1 s).
    let sends = faults.sends.load(Ordering::SeqCst);
    console
        .approve(&alice(), SessionId(id), Some(&preview.plan_id), false)
        .unwrap();
    wait_until("the approach", Duration::from_secs(5), || {
        faults.sends.load(Ordering::SeqCst) > sends + 10
    });
    let before = faults.holds.load(Ordering::SeqCst);
    let at = Instant::now();
    console.emergency_stop(&viewer());
    let delay = holds_within(before, at);
    assert!(
        delay < 3 * period,
        "hold {delay:?} after the e-stop during the approach"
    );
    assert!(console.wait_idle());
    let t = console.sessions.trials(SessionId(id)).unwrap()[0].clone();
    assert_eq!(t.outcome.as_str(), "aborted");
    assert_eq!(t.abort_reason.as_deref(), Some("emergency stop"));
    assert_eq!(t.samples, 0, "stopped before the trial itself");
    console.reset_emergency_stop(&alice()).unwrap();

    // During the trial.
    let mut events = console.events().subscribe();
    let preview = console.plan(&alice(), SessionId(id)).unwrap();
    console
        .approve(&alice(), SessionId(id), Some(&preview.plan_id), false)
        .unwrap();
    wait_for_sample(&mut events, 30);
    let before = faults.holds.load(Ordering::SeqCst);
    let at = Instant::now();
    console.emergency_stop(&viewer());
    let delay = holds_within(before, at);
    assert!(delay < 3 * period, "hold {delay:?} after the e-stop during the trial");
    assert!(console.wait_idle());
    let t = console.sessions.trials(SessionId(id)).unwrap()[1].clone();
    assert_eq!(t.outcome.as_str(), "aborted");
    assert!(t.samples > 0 && t.samples < 721, "{}", t.samples);
    let ms = console.control.last_estop_to_hold_ms().unwrap();
    assert!(ms < 3.0 * 1000.0 / 120.0, "{ms} ms from e-stop to hold");
    wait_until("the e-stops journalled", Duration::from_secs(5), || {
        console
            .sessions
            .journal_entries(None, 1000)
            .unwrap()
            .iter()
            .filter(|r| r.kind == "emergency_stop")
            .count()
            == 4
    });
}

#[test]
fn a_failed_bookkeeping_never_wedges_the_console() {
    // The data folder's session directory is replaced by a file while a
    // trial runs: the trial data cannot be stored, so the trial ends failed,
    // and the console stays usable (e-stop reset included).
    let dir = tempfile::tempdir().unwrap();
    let console = console_with(dir.path(), sim_hardware(Pacing::Realtime));
    let id = session(&console);
    let preview = console.plan(&alice(), SessionId(id)).unwrap();
    console
        .approve(&alice(), SessionId(id), Some(&preview.plan_id), false)
        .unwrap();
    let session_dir = dir.path().join(format!("sessions/{id:06}"));
    wait_until("the recording", Duration::from_secs(5), || {
        session_dir.join("trial-001.mcap").exists()
    });
    // Make `trial-001.json` impossible to create: a directory of that name.
    std::fs::create_dir_all(session_dir.join("trial-001.json")).unwrap();
    std::fs::create_dir_all(session_dir.join("trial-001.tmp")).unwrap();
    console.emergency_stop(&viewer());
    assert!(console.wait_idle());
    let t = console.sessions.trials(SessionId(id)).unwrap()[0].clone();
    assert_eq!(t.outcome.as_str(), "failed", "{t:?}");
    assert!(t.abort_reason.as_deref().unwrap().contains("not stored"), "{t:?}");
    console.reset_emergency_stop(&alice()).unwrap();
    assert_eq!(console.sessions.view(SessionId(id)).unwrap().state, SessionState::Ready);
    assert!(!console.control.busy());
}

#[test]
fn a_session_that_fails_to_restore_is_listed_with_its_reason_and_its_id_is_never_reused() {
    let dir = tempfile::tempdir().unwrap();
    {
        let console = console(dir.path());
        let id = session(&console);
        assert_eq!(id, 1);
        assert_eq!(run_trial(&console, id).outcome.as_str(), "completed");
    }
    // The stored manifest is damaged (a bad disk, a hand edit).
    let db = rusqlite::Connection::open(dir.path().join("journal.db")).unwrap();
    db.execute(
        "UPDATE sessions SET manifest = '{\"id\": 1, \"garbage\": true}' WHERE id = 1",
        [],
    )
    .unwrap();
    drop(db);
    let console = console(dir.path());
    let failures = console.sessions.restore_failures();
    assert_eq!(failures.len(), 1);
    assert_eq!(failures[0].session, SessionId(1));
    assert!(failures[0].reason.contains("does not parse"), "{}", failures[0].reason);
    assert!(console.sessions.views().is_empty());
    // The next session does not take the damaged one's id (or its files).
    assert_eq!(session(&console), 2);
    assert!(dir.path().join("sessions/000001/trial-001.mcap").exists());
    let journalled = console
        .sessions
        .journal_entries(Some(1), 100)
        .unwrap()
        .into_iter()
        .any(|r| r.kind == "restore_failed");
    assert!(journalled);
}

#[test]
fn a_stored_session_that_breaks_a_new_bound_is_loaded_read_only_with_a_note() {
    let dir = tempfile::tempdir().unwrap();
    // A 4 s custom task, accepted and run under the default bounds.
    let points: Vec<[f64; 8]> = (0..5)
        .map(|i| {
            let f = std::f64::consts::FRAC_1_SQRT_2;
            [i as f64, 0.35 + 0.02 * i as f64, -0.24, 1.10, f, 0.0, f, 0.0]
        })
        .collect();
    {
        let console = console(dir.path());
        console.access.take_control(&alice(), None).unwrap();
        let req = serde_json::from_value(serde_json::json!({"task": "custom", "points": points})).unwrap();
        let id = console.create_session(&alice(), req).unwrap().id;
        assert_eq!(run_trial(&console, id.0).outcome.as_str(), "completed");
        session(&console); // and a glass session, which stays runnable
    }
    // The console restarts with a stricter bound: tasks of at most 2 s.
    let mut options = options(dir.path());
    options.limits.max_task_duration_s = 2.0;
    let console = Console::new(options, sim_hardware(Pacing::Fast)).unwrap();
    assert!(
        console.sessions.restore_failures().is_empty(),
        "{:?}",
        console.sessions.restore_failures()
    );
    let sessions = console.sessions.views();
    assert_eq!(sessions.len(), 2, "nothing is dropped");
    let stored = console.sessions.view(SessionId(1)).unwrap();
    assert_eq!(stored.state, SessionState::ReadOnly);
    let note = stored.read_only.clone().unwrap();
    assert!(note.contains("max_task_duration_s") && note.contains("4 s"), "{note}");
    assert_eq!(stored.trials.len(), 1, "its trials are still listed");
    assert!(console.sessions.view(SessionId(2)).unwrap().read_only.is_none());
    // Shown, never run: every action refuses with the note.
    console.access.take_control(&alice(), None).unwrap();
    match console.plan(&alice(), SessionId(1)) {
        Err(ConsoleError::ReadOnly {
            session: SessionId(1),
            note: n,
        }) => assert_eq!(n, note),
        other => panic!("plan on a read-only session: {other:?}"),
    }
    // Its recording can still be fetched, and the other session runs.
    assert!(console.sessions.trial_recording(SessionId(1), 1).unwrap().is_file());
    assert_eq!(run_trial(&console, 2).outcome.as_str(), "completed");
    let journalled = console
        .sessions
        .journal_entries(Some(1), 100)
        .unwrap()
        .into_iter()
        .any(|r| r.kind == "restore_failed" && r.detail["read_only"] == true);
    assert!(journalled, "the read-only load is journalled");
}

#[test]
fn mocap_in_millimetres_or_misregistered_is_refused_before_anything_moves() {
    let dir = tempfile::tempdir().unwrap();
    let (hw, faults) = faulty_hardware(Pacing::Fast);
    let console = console_with(dir.path(), hw);
    let id = session(&console);
    // Motive streams millimetres; the console expects metres.
    *faults.mocap_scale.lock().unwrap() = Some(1000.0);
    let sends_before = faults.sends.load(Ordering::SeqCst);
    let t = run_trial(&console, id);
    assert_eq!(t.outcome.as_str(), "aborted", "{t:?}");
    let reason = t.abort_reason.clone().unwrap();
    assert!(
        reason.contains("start refused") && reason.contains("likely cause: units"),
        "{reason}"
    );
    assert_eq!(t.samples, 0, "nothing of the trial ran");
    // Only "stay where you are" was sent while the check waited for mocap:
    // at most its window, and no approach.
    let sent = faults.sends.load(Ordering::SeqCst) - sends_before;
    assert!(sent <= 30, "{sent} commands before the refusal");
    assert!(!t.learned_from && t.e_norm.is_none());
    // A mocap world left Y-up (Motive's default) while the robot is Z-up.
    *faults.mocap_scale.lock().unwrap() = None;
    *faults.mocap_turn.lock().unwrap() = Some(ilc_core::nalgebra::UnitQuaternion::from_euler_angles(
        std::f64::consts::FRAC_PI_2,
        0.0,
        0.0,
    ));
    let t = run_trial(&console, id);
    let reason = t.abort_reason.clone().unwrap();
    assert!(reason.contains("likely cause: registration"), "{reason}");
    assert_eq!(t.samples, 0);
    // With units and registration right, the same session runs.
    *faults.mocap_turn.lock().unwrap() = None;
    assert_eq!(run_trial(&console, id).outcome.as_str(), "completed");
}

#[test]
fn the_tool_check_lets_uncalibrated_robots_learn() {
    // The check is for gross mistakes: the simulated robots' model errors
    // (several centimetres, and more with the paper's pot miscalibration)
    // must pass it, or ILC could never start on them.
    for (scenario, seed) in [
        (ilc_console::sim::Scenario::Identified, 2),
        (ilc_console::sim::Scenario::PotMiscalibration, 1),
        (ilc_console::sim::Scenario::PotMiscalibration, 3),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let console = console_with(dir.path(), sim_hardware_with(Pacing::Fast, scenario, seed));
        console.access.take_control(&alice(), None).unwrap();
        for task in ["glass", "lemniscate"] {
            let req = serde_json::from_value(serde_json::json!({"task": task})).unwrap();
            let id = console.create_session(&alice(), req).unwrap().id;
            let t = run_trial(&console, id.0);
            assert_eq!(
                t.outcome.as_str(),
                "completed",
                "{scenario:?} seed {seed} {task}: {t:?}"
            );
        }
    }
}

#[test]
fn recording_times_are_the_trials_own_wall_clock_times() {
    // A real-time trial: every recorded `log_time` is the sample's place on
    // the trial's timeline in Unix time (the first command period's start
    // plus index × period), inside the wall-clock interval around the trial;
    // `publish_time` is when the console wrote it, never before.
    let dir = tempfile::tempdir().unwrap();
    let console = console_with(dir.path(), sim_hardware(Pacing::Realtime));
    let id = session(&console);
    let unix_ns = || {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos() as u64
    };
    let preview = console.plan(&alice(), SessionId(id)).unwrap();
    let before = unix_ns();
    console
        .approve(&alice(), SessionId(id), Some(&preview.plan_id), false)
        .unwrap();
    assert!(console.wait_idle());
    let after = unix_ns();
    let t = console.sessions.trials(SessionId(id)).unwrap()[0].clone();
    assert_eq!(t.outcome.as_str(), "completed", "{t:?}");
    let bytes = std::fs::read(dir.path().join(format!("sessions/{id:06}/trial-001.mcap"))).unwrap();
    let mut commanded = Vec::new();
    let mut measured_pose = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert!(
            m.publish_time + 1_000_000 >= m.log_time,
            "{}: published {} before its sample at {}",
            m.channel.topic,
            m.publish_time,
            m.log_time
        );
        match m.channel.topic.as_str() {
            "/joints/commanded" => commanded.push((m.log_time, m.publish_time)),
            "/tool/measured" => measured_pose.push(m.log_time),
            _ => {}
        }
    }
    assert_eq!(commanded.len(), t.samples);
    let period_ns = 1e9 / 120.0;
    let (first, last) = (commanded[0].0, commanded[commanded.len() - 1].0);
    // The approach (≥ 1 s) and settle (0.5 s) come before the first sample.
    assert!(
        first > before + 1_400_000_000,
        "first sample {} ms after the approval",
        (first - before) / 1_000_000
    );
    assert!(first < before + 10_000_000_000);
    assert!(last < after, "the last sample is stamped after the trial ended");
    for (j, (log, _)) in commanded.iter().enumerate() {
        // In integers: a Unix time in ns is beyond f64's exact range.
        let expected = first + (j as f64 * period_ns) as u64;
        assert!(log.abs_diff(expected) <= 1, "sample {j}: {log} vs {expected}");
    }
    // Written live, in order, and before the recording was read. (How soon
    // after its sample depends on the load; a time bound would make this a
    // timed test, which the full suite on two cores makes flaky.)
    assert!(commanded.windows(2).all(|w| w[0].1 <= w[1].1), "publish times go back");
    let read = unix_ns();
    assert!(commanded.iter().all(|(_, publish)| *publish <= read));
    // Mocap poses sit on the same timeline.
    assert!(!measured_pose.is_empty());
    assert!(measured_pose.iter().all(|&ns| ns >= first && ns <= last));
}

#[test]
fn a_mocap_pose_that_jumps_beyond_the_joints_speeds_is_marked_invalid() {
    let dir = tempfile::tempdir().unwrap();
    let (hw, faults) = faulty_hardware(Pacing::Fast);
    let console = console_with(dir.path(), hw);
    let id = session(&console);
    let clean = run_trial(&console, id);
    assert_eq!(console.control.status().last_mocap_jumps, 0);
    // Mid-trial, one frame jumps 1 m (a marker swap): far beyond what the
    // arm can move in one mocap period.
    faults
        .jump_from_poll
        .store(faults.polls.load(Ordering::SeqCst) + 300, Ordering::SeqCst);
    let t = run_trial(&console, id);
    assert_eq!(t.outcome.as_str(), "completed", "{t:?}");
    assert_eq!(faults.jump_from_poll.load(Ordering::SeqCst), 0, "the jump was injected");
    let hw = console.control.status();
    assert_eq!(hw.last_mocap_jumps, 1, "{hw:?}");
    // The learner never saw it: the error stays that of a clean trial, not
    // one with a metre in it.
    assert!(t.learned_from);
    assert!(
        t.max_position_error_m.unwrap() < clean.max_position_error_m.unwrap() + 0.05,
        "{t:?}"
    );
}

#[test]
fn a_registration_capture_stops_at_the_estop_and_a_panic_in_it_holds_the_robot() {
    let dir = tempfile::tempdir().unwrap();
    // Real-time pacing: a capture takes its whole half-second window.
    let (hw, faults) = faulty_hardware(Pacing::Realtime);
    let console = console_with(dir.path(), hw);
    console.access.take_control(&alice(), None).unwrap();
    assert_eq!(console.capture_registration_pose(&alice()).unwrap().poses, 1);
    let window = faults.polls.load(Ordering::SeqCst);

    // An e-stop a few periods into a capture ends it at once.
    let before = faults.polls.load(Ordering::SeqCst);
    let capturing = {
        let console = console.clone();
        std::thread::spawn(move || console.capture_registration_pose(&alice()))
    };
    wait_until("the capture polls", Duration::from_secs(10), || {
        faults.polls.load(Ordering::SeqCst) > before + 5
    });
    console.emergency_stop(&viewer());
    let err = capturing.join().unwrap().unwrap_err().to_string();
    assert!(err.contains("emergency stop"), "{err}");
    let polled = faults.polls.load(Ordering::SeqCst) - before;
    assert!(polled < window / 2, "{polled} polls of a {window}-poll window");
    wait_until("the e-stop's hold", Duration::from_secs(5), || {
        console.control.last_estop_to_hold_ms().is_some()
    });
    assert_eq!(console.registration.view().poses, 1, "nothing half-captured was kept");
    console.reset_emergency_stop(&alice()).unwrap();

    // A joint sensor reading NaN is refused, not averaged into the solve.
    *faults.drift.lock().unwrap() = f64::NAN;
    let err = console.capture_registration_pose(&alice()).unwrap_err().to_string();
    assert!(err.contains("non-finite"), "{err}");
    *faults.drift.lock().unwrap() = 0.0;
    assert_eq!(console.registration.view().poses, 1);

    // A panic inside a capture holds the robot, and the control thread
    // (which carries the e-stop) goes on.
    let holds = faults.holds.load(Ordering::SeqCst);
    faults
        .panic_at_poll
        .store(faults.polls.load(Ordering::SeqCst) + 3, Ordering::SeqCst);
    let err = console.capture_registration_pose(&alice()).unwrap_err().to_string();
    assert!(err.contains("injected panic"), "{err}");
    assert!(
        faults.holds.load(Ordering::SeqCst) > holds,
        "the robot was told to hold"
    );
    assert_eq!(console.capture_registration_pose(&alice()).unwrap().poses, 2);
    let trips = faults.holds.load(Ordering::SeqCst);
    console.emergency_stop(&viewer());
    wait_until("the e-stop's hold after the panic", Duration::from_secs(5), || {
        faults.holds.load(Ordering::SeqCst) > trips
    });
}

/// Approve and abort sent together, the abort 0, 1 or 3 ms after: however
/// they interleave, the trial never runs to its end. Either the abort drops
/// the plan first (the approval is then refused) or the trial stops early.
#[test]
fn an_abort_sent_while_a_trial_starts_stops_that_trial() {
    for delay_ms in [0u64, 1, 3, 0, 1, 3] {
        let dir = tempfile::tempdir().unwrap();
        let console = Console::new(options(dir.path()), sim_hardware(Pacing::Realtime)).unwrap();
        let id = session(&console);
        let preview = console.plan(&alice(), SessionId(id)).unwrap();
        let approving = {
            let console = console.clone();
            let plan_id = preview.plan_id.clone();
            std::thread::spawn(move || console.approve(&alice(), SessionId(id), Some(&plan_id), false))
        };
        std::thread::sleep(Duration::from_millis(delay_ms));
        let aborted = console.abort(&alice(), SessionId(id));
        let approved = approving.join().unwrap();
        assert!(
            aborted.is_ok(),
            "delay {delay_ms} ms: the abort was refused: {aborted:?}"
        );
        assert!(console.wait_idle(), "delay {delay_ms} ms: the trial was booked");
        let trials = console.sessions.trials(SessionId(id)).unwrap();
        match approved {
            Ok(()) => {
                let t = trials.last().expect("an approved trial is listed");
                assert_eq!(
                    t.outcome.as_str(),
                    "aborted",
                    "delay {delay_ms} ms: the abort was acknowledged and the trial ran on: {t:?}"
                );
                assert!(
                    t.samples < preview.samples,
                    "delay {delay_ms} ms: {} samples",
                    t.samples
                );
            }
            Err(e) => {
                // The abort dropped the plan before the approval took it.
                assert!(matches!(e, ConsoleError::NothingPending(_)), "delay {delay_ms} ms: {e}");
                assert!(trials.is_empty(), "delay {delay_ms} ms: {trials:?}");
                assert_eq!(console.sessions.view(SessionId(id)).unwrap().rejected.len(), 1);
            }
        }
        console.shutdown(Duration::from_secs(10));
    }
}

/// A crash after the bookkeeping wrote a trial's data file but before it
/// committed the trial's end: recovery keeps that file as it is (every
/// sample and pose), never rebuilding it from the recording.
#[test]
fn recovery_never_overwrites_a_trial_the_bookkeeping_wrote_whole() {
    use ilc_console::journal::{Entry, EntryKind, Journal};
    use ilc_console::session::InFlight;
    let dir = tempfile::tempdir().unwrap();
    let (id, samples, data_file) = {
        let console = common::server::console(dir.path());
        let id = session(&console);
        let t = run_trial(&console, id);
        assert_eq!(t.outcome.as_str(), "completed");
        console.shutdown(Duration::from_secs(10));
        let file = dir.path().join(format!("sessions/{id:06}/trial-001.json"));
        (id, t.samples, std::fs::read(&file).unwrap())
    };
    // The state a crash between the data file and the commit leaves.
    {
        let journal = Journal::open(dir.path()).unwrap();
        let (_, manifest) = journal
            .sessions::<ilc_console::session::Manifest>()
            .unwrap()
            .into_iter()
            .find(|(i, _)| *i == SessionId(id))
            .unwrap();
        let mut manifest = manifest.unwrap();
        let t = manifest.trials.pop().unwrap();
        manifest.in_flight = Some(InFlight {
            trial: 1,
            plan_id: t.plan_id.clone().unwrap(),
            approved_by: t.approved_by.clone(),
            approved_at_unix_s: t.approved_at_unix_s,
            learn_despite_gaps: false,
        });
        journal
            .commit(
                &manifest,
                &Entry::new(EntryKind::TrialStarted, "test")
                    .session(SessionId(id))
                    .trial(1),
            )
            .unwrap();
    }
    let console = common::server::console(dir.path());
    let t = console.sessions.trials(SessionId(id)).unwrap()[0].clone();
    assert_eq!(t.outcome.as_str(), "interrupted", "{t:?}");
    assert_eq!(t.samples, samples);
    let file = dir.path().join(format!("sessions/{id:06}/trial-001.json"));
    assert_eq!(std::fs::read(&file).unwrap(), data_file, "the data file is untouched");
    let (data, _, _) = console.sessions.trial_data(SessionId(id), 1).unwrap();
    assert_eq!(data.times_s.len(), samples);
    assert_eq!(data.measured_poses.map(|p| p.len()), Some(samples), "every pose kept");
    let row = console
        .sessions
        .journal_kind(Some(id), EntryKind::TrialInterrupted, 10)
        .unwrap()
        .pop()
        .unwrap();
    assert_eq!(row.detail["poses_recovered"], samples);
    assert_eq!(row.detail["data_file_kept"], true);
    console.shutdown(Duration::from_secs(10));
}

/// A panic in the idle heartbeat (a backend's state read between trials)
/// holds the robot and leaves the control thread running: the next trial
/// runs, and the e-stop still holds at once.
#[test]
fn a_panic_in_the_idle_heartbeat_holds_and_the_control_thread_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let (hw, faults) = faulty_hardware(Pacing::Fast);
    let console = Console::new(options(dir.path()), hw).unwrap();
    let id = session(&console);
    let ticks = console.control.status().idle_ticks;
    let holds = faults.holds.load(Ordering::SeqCst);
    faults.panic_on_state.store(true, Ordering::SeqCst);
    let deadline = Instant::now() + Duration::from_secs(10);
    while faults.panic_on_state.load(Ordering::SeqCst) || console.control.status().idle_ticks < ticks + 2 {
        assert!(Instant::now() < deadline, "the idle heartbeat stopped after the panic");
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(faults.holds.load(Ordering::SeqCst) > holds, "the panic held the robot");
    assert_eq!(run_trial(&console, id).outcome.as_str(), "completed");
    let before = faults.holds.load(Ordering::SeqCst);
    console.emergency_stop(&alice());
    let deadline = Instant::now() + Duration::from_secs(2);
    while faults.holds.load(Ordering::SeqCst) == before {
        assert!(Instant::now() < deadline, "no hold after the e-stop");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A trial whose recording cannot even be created never starts: the
/// approval is refused, the plan waits again, the robot is free, and the
/// journal says so, so a restart books no trial that never ran.
#[test]
fn a_trial_that_cannot_start_is_stored_as_not_started() {
    use ilc_console::journal::EntryKind;
    let dir = tempfile::tempdir().unwrap();
    let (id, folder) = {
        let console = Console::new(options(dir.path()), sim_hardware(Pacing::Fast)).unwrap();
        let id = session(&console);
        let preview = console.plan(&alice(), SessionId(id)).unwrap();
        // A file where the session's folder goes: the recording cannot be made.
        let folder = dir.path().join(format!("sessions/{id:06}"));
        assert!(!folder.exists());
        std::fs::write(&folder, b"in the way").unwrap();
        let refused = console
            .approve(&alice(), SessionId(id), Some(&preview.plan_id), false)
            .unwrap_err();
        assert!(refused.to_string().contains("cannot create"), "{refused}");
        assert_eq!(
            console.sessions.view(SessionId(id)).unwrap().state,
            SessionState::PendingApproval
        );
        assert!(!console.control.busy(), "the robot is free again");
        let rows = console
            .sessions
            .journal_kind(Some(id), EntryKind::TrialNotStarted, 10)
            .unwrap();
        assert_eq!(rows.len(), 1, "{rows:?}");
        console.shutdown(Duration::from_secs(10));
        (id, folder)
    };
    std::fs::remove_file(&folder).unwrap();
    let console = Console::new(options(dir.path()), sim_hardware(Pacing::Fast)).unwrap();
    assert!(
        console.sessions.trials(SessionId(id)).unwrap().is_empty(),
        "no trial was booked for the start that failed"
    );
    console.access.take_control(&alice(), None).unwrap();
    assert_eq!(run_trial(&console, id).outcome.as_str(), "completed");
}

/// The start-state check never skips: with nothing known of where the
/// robot holds (it has not answered), a trial is refused before any command.
#[test]
fn a_trial_never_starts_without_knowing_where_the_robot_holds() {
    let dir = tempfile::tempdir().unwrap();
    let (hw, faults) = faulty_hardware(Pacing::Fast);
    faults.silent.store(true, Ordering::SeqCst);
    let console = Console::new(options(dir.path()), hw).unwrap();
    let id = session(&console);
    let t = run_trial(&console, id);
    assert_eq!(t.outcome.as_str(), "aborted", "{t:?}");
    assert!(
        t.abort_reason
            .as_deref()
            .unwrap()
            .contains("where the robot holds is unknown"),
        "{t:?}"
    );
    assert_eq!(faults.sends.load(Ordering::SeqCst), 0, "nothing was commanded");
    // Once it answers, trials run.
    faults.silent.store(false, Ordering::SeqCst);
    assert_eq!(run_trial(&console, id).outcome.as_str(), "completed");
}

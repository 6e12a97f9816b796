//! The console: sessions and their phases, approvals, trials, restore.
//!
//! Locks, and why none is slow for a handler:
//! - `sessions` (the map) and each session's `core` (manifest, phase) guard
//!   plain data; they are held only to copy or change it.
//! - each session's `learner` is held while the law, the IK or a replay
//!   runs, on blocking threads only; handlers that read never take it.
//! - each session's `write` serialises a mutation with its journal commit
//!   (which fsyncs), so commits land in order; readers never take it.
//! - the e-stop takes none of them (see `interlock`).

use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Duration;

use ilc_core::ilc::StopReason;
use ilc_core::kinematics::Pose;
use ilc_core::nalgebra::{Quaternion, Translation3, UnitQuaternion};
use ilc_core::tasks::Trajectory;
use serde::Serialize;

use super::error::ConsoleError;
use super::events::{Event, EventBus};
use super::hardware::{Hardware, HardwareStatus};
use super::interlock::{Interlock, StopRequest};
use super::journal::{Entry, EntryKind, Journal, JournalRow};
use super::manifest::{Change, InFlight, Manifest, Outcome, Rejection, SettingsSpec, TaskSpec, TrialMeta};
use super::phase::{Phase, PlanId, SessionState};
use super::preview::Preview;
use super::runner::{self, TrialJob, TrialRunner};
use super::settings::{CreateSession, SettingsPatch, TaskName, check_points, settings_from, spec_for, validate_spec};
use crate::access::{ControlLease, Principal, Role, Takeover, Tickets, TokenStore};
use crate::config::{InputLimits, LoadedRobot};
use crate::learning::{PlannedCommand, Session, custom_task, load_task};
use crate::mocap::AlignedPoses;
use crate::recording::{
    LiveRecording, LogLevel, LogLine, OpenRecording, RecordedRobot, RecordingHeader, RecordingTail, SessionStore,
    TrialData, open_file, recover, settings_metadata,
};
use crate::registration::{MAX_POSES, RegistrationView};
use crate::trial::{ExecOptions, Fault, RealtimeRequest, StopCause, TrialOutcome, TrialRecord};
use ilc_core::registration::HeldPose;

pub(super) type Result<T> = std::result::Result<T, ConsoleError>;

pub(super) fn now_unix_s() -> f64 {
    crate::trial::unix_ns_now() as f64 / 1e9
}

pub(super) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

pub struct ConsoleOptions {
    pub robot: LoadedRobot,
    pub data_dir: PathBuf,
    pub tokens: TokenStore,
    pub control_rate_hz: f64,
    pub exec: ExecOptions,
    pub realtime: RealtimeRequest,
    /// Bounds on requests.
    pub limits: InputLimits,
    /// Another operator may take control from a holder idle this long.
    pub control_idle_takeover: Duration,
    /// Where recordings are written (a test double can fail).
    pub open_recording: OpenRecording,
    /// The mocap world's vertical axis, for the registration's settings.
    pub mocap_up_axis: crate::mocap::natnet::UpAxis,
}

impl ConsoleOptions {
    pub fn new(robot: LoadedRobot, data_dir: PathBuf, tokens: TokenStore) -> ConsoleOptions {
        ConsoleOptions {
            robot,
            data_dir,
            tokens,
            control_rate_hz: 120.0,
            exec: ExecOptions::default(),
            realtime: RealtimeRequest::default(),
            limits: InputLimits::default(),
            control_idle_takeover: Duration::from_secs(300),
            open_recording: open_file(),
            mocap_up_axis: Default::default(),
        }
    }
}

/// A plan awaiting approval.
pub(super) struct Pending {
    pub planned: PlannedCommand,
    pub preview: Preview,
}

/// What the learner knows that views show, cached so views never lock it.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct LearnerView {
    pub best: Option<(usize, f64)>,
    pub stopped: Option<StopReason>,
}

pub(super) struct SessionCore {
    pub manifest: Manifest,
    pub phase: Phase<Pending>,
    pub learned: LearnerView,
}

pub(super) struct SessionEntry {
    pub write: Mutex<()>,
    pub core: Mutex<SessionCore>,
    pub learner: Mutex<Session>,
    pub reference: Arc<Trajectory>,
}

/// A session that could not be restored, and why.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct RestoreFailure {
    pub session: u64,
    pub reason: String,
}

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct SessionView {
    pub id: u64,
    pub state: SessionState,
    pub task: String,
    pub robot: String,
    pub created_unix_s: f64,
    pub created_by: String,
    pub settings: SettingsSpec,
    pub changes: Vec<Change>,
    /// Operator notes, oldest first.
    pub notes: Vec<super::notes::Note>,
    pub trials: Vec<TrialMeta>,
    pub rejected: Vec<Rejection>,
    pub best_trial: Option<usize>,
    pub best_e_norm: Option<f64>,
    pub stopped_because: Option<String>,
    pub next_trial: usize,
    pub samples: usize,
    pub sample_period_s: f64,
    /// The plan awaiting approval, if any.
    pub pending_plan_id: Option<String>,
    /// The trial on the robot and its plan id, if one runs.
    pub executing: Option<(usize, String)>,
    /// Why this stored session is only shown, never run: it breaks a bound
    /// of this console's configuration (a task longer than
    /// `max_task_duration_s`, say). `None` for a session that can run.
    pub read_only: Option<String>,
}

pub type TrialView = TrialMeta;

/// A stored session loaded for reading only: its manifest, nothing built
/// from it (a task beyond the bounds is never resampled).
pub(super) struct ReadOnlySession {
    pub manifest: Manifest,
    pub note: String,
}

/// "A trial is on the robot or being booked": one at a time.
#[derive(Default)]
struct Activity {
    busy: Mutex<bool>,
    idle: Condvar,
}

/// Held while a trial runs or is booked; its drop (even in a panic, even if
/// the bookkeeping never ran) frees the robot for the next trial.
pub(super) struct ActivityToken(Arc<Activity>);

impl Drop for ActivityToken {
    fn drop(&mut self) {
        *lock(&self.0.busy) = false;
        self.0.idle.notify_all();
    }
}

impl Activity {
    fn begin(self: &Arc<Self>) -> Option<ActivityToken> {
        let mut b = lock(&self.busy);
        if *b {
            return None;
        }
        *b = true;
        Some(ActivityToken(self.clone()))
    }
    fn busy(&self) -> bool {
        *lock(&self.busy)
    }
    fn wait_idle(&self, deadline: Duration) -> bool {
        let b = lock(&self.busy);
        let (b, _) = self
            .idle
            .wait_timeout_while(b, deadline, |busy| *busy)
            .unwrap_or_else(|e| e.into_inner());
        !*b
    }
}

pub struct Console {
    pub(super) robot: LoadedRobot,
    pub(super) store: SessionStore,
    pub(super) journal: Arc<Journal>,
    /// To the one journal writer thread: entries that must not wait for an fsync, in order.
    journal_tx: std::sync::mpsc::Sender<Entry>,
    tokens: TokenStore,
    tickets: Tickets,
    pub(super) lease: ControlLease,
    pub(super) events: EventBus,
    interlock: Arc<Interlock>,
    runner: TrialRunner,
    pub(super) sessions: Mutex<BTreeMap<u64, Arc<SessionEntry>>>,
    read_only: BTreeMap<u64, ReadOnlySession>,
    restore_failures: Vec<RestoreFailure>,
    pub(super) rate_hz: f64,
    activity: Arc<Activity>,
    limits: InputLimits,
    open_recording: OpenRecording,
    /// Held poses captured for mocap registration (at most [`MAX_POSES`]).
    registration: Mutex<Vec<HeldPose>>,
    mocap_up_axis: crate::mocap::natnet::UpAxis,
    /// Calibrated models, and the one new sessions use (id, loaded).
    pub(super) models: super::models::ModelStore,
    pub(super) active_model: Mutex<(Option<u32>, Arc<LoadedRobot>)>,
    /// Held while a calibration picks its id and writes its folder.
    pub(super) model_writer: Mutex<()>,
    /// The offline tuning sweep running or last run.
    pub(super) sweep: Mutex<Option<super::sweeps::SweepJob>>,
    /// Created on the first plot request and kept warm; `Err` says why not.
    pub(super) renderer: Mutex<Option<std::result::Result<Arc<ilc_plot::Renderer>, String>>>,
}

/// What a trial's recording logs: its approval, the notes written since the
/// previous trial ended (`since`, Unix s) or about this trial, and why it
/// stopped early.
fn trial_logs(
    ctx: &TrialContext,
    trial: usize,
    notes: &[super::notes::Note],
    since: f64,
    stopped: Option<&str>,
) -> Vec<LogLine> {
    let ns = |unix_s: f64| (unix_s.max(0.0) * 1e9) as u64;
    let now = now_unix_s();
    let mut logs = vec![LogLine {
        unix_ns: ns(ctx.approved_at_unix_s),
        level: LogLevel::Info,
        name: "approval".into(),
        message: format!("trial {trial} approved by {} (plan {})", ctx.approved_by, ctx.plan_id.0),
    }];
    for n in notes {
        if n.trial == Some(trial) || (n.at_unix_s > since && n.at_unix_s <= now) {
            logs.push(LogLine {
                unix_ns: ns(n.at_unix_s),
                level: LogLevel::Info,
                name: "note".into(),
                message: format!("{}: {}", n.by, n.text),
            });
        }
    }
    if let Some(reason) = stopped {
        // The interlock's own text for an e-stop (trial stop causes carry text).
        let estop = reason == StopRequest::EmergencyStop.describe();
        logs.push(LogLine {
            unix_ns: ns(now),
            level: if estop { LogLevel::Error } else { LogLevel::Warning },
            name: if estop { "estop" } else { "stop" }.into(),
            message: format!("trial {trial} stopped: {reason}"),
        });
    }
    logs.sort_by_key(|l| l.unix_ns);
    logs
}

pub(super) fn record_from(data: &TrialData, outcome: Outcome) -> TrialRecord {
    let poses = data.measured_poses.as_ref().map(|p| AlignedPoses {
        poses: p
            .iter()
            .map(|r| {
                // Rebuilt bit for bit (no renormalisation), so that replay is exact.
                Pose::from_parts(
                    Translation3::new(r[0], r[1], r[2]),
                    UnitQuaternion::new_unchecked(Quaternion::new(r[6], r[3], r[4], r[5])),
                )
            })
            .collect(),
        gap: data.mocap_gap.clone().unwrap_or_else(|| vec![false; p.len()]),
    });
    let samples = data.times_s.len();
    let reason = data.aborted.clone().unwrap_or_default();
    TrialRecord {
        times_s: data.times_s.clone(),
        commanded: data.commanded.clone(),
        measured_joints: data.measured_joints.clone(),
        poses,
        mocap_frames: data.mocap_frames,
        invalid_mocap_frames: data.invalid_mocap_frames,
        // Counted among the invalid frames; not stored on its own.
        rejected_mocap_jumps: 0,
        started_unix_ns: 0,
        outcome: match (outcome, &data.aborted) {
            (Outcome::Completed, None) => TrialOutcome::Completed,
            (Outcome::Failed, _) => TrialOutcome::Failed {
                fault: Fault::Recorded(reason),
                samples,
            },
            _ => TrialOutcome::Aborted {
                cause: StopCause::Recorded(reason),
                samples,
            },
        },
    }
}

pub(super) fn pose_row(p: &Pose) -> [f64; 7] {
    let t = p.translation.vector;
    let q = p.rotation.coords;
    [t.x, t.y, t.z, q.x, q.y, q.z, q.w]
}

fn view(core: &SessionCore, reference: &Trajectory) -> SessionView {
    SessionView {
        state: core.phase.state(),
        best_trial: core.learned.best.map(|b| b.0),
        best_e_norm: core.learned.best.map(|b| b.1),
        stopped_because: core
            .phase
            .converged()
            .or(core.learned.stopped)
            .map(|r| r.as_str().into()),
        samples: reference.len(),
        sample_period_s: reference.sample_period_s,
        pending_plan_id: core.phase.pending().map(|(_, id)| id.0.clone()),
        executing: core.phase.executing().map(|(trial, id)| (trial, id.0.clone())),
        ..stored_view(&core.manifest, core.phase.state())
    }
}

/// What a read-only session shows: its manifest as stored.
fn read_only_view(r: &ReadOnlySession) -> SessionView {
    SessionView {
        read_only: Some(r.note.clone()),
        ..stored_view(&r.manifest, SessionState::ReadOnly)
    }
}

/// The view of a manifest alone: nothing learned, nothing pending.
fn stored_view(m: &Manifest, state: SessionState) -> SessionView {
    SessionView {
        id: m.id,
        state,
        task: m.task.name().into(),
        robot: m.robot.clone(),
        created_unix_s: m.created_unix_s,
        created_by: m.created_by.clone(),
        settings: m.current.clone(),
        changes: m.changes.clone(),
        notes: m.notes.clone(),
        trials: m.trials.clone(),
        rejected: m.rejected.clone(),
        best_trial: None,
        best_e_norm: None,
        stopped_because: None,
        next_trial: m.trials.len() + 1,
        samples: 0,
        sample_period_s: 0.0,
        pending_plan_id: None,
        executing: None,
        read_only: None,
    }
}

fn learned(learning: &Session) -> LearnerView {
    LearnerView {
        best: learning.best(),
        stopped: learning.stopped(),
    }
}

/// What the bookkeeping of one trial needs.
struct TrialContext {
    session: u64,
    entry: Arc<SessionEntry>,
    planned: Arc<Pending>,
    plan_id: PlanId,
    approved_by: String,
    approved_at_unix_s: f64,
    learn_despite_gaps: bool,
    /// Taken when the recording is closed.
    recording: Mutex<Option<Arc<LiveRecording>>>,
    period_s: f64,
    _token: ActivityToken,
}

impl Console {
    /// Opens the journal and restores every stored session by replaying its
    /// trials; trials a crash interrupted are recovered first.
    pub fn new(options: ConsoleOptions, hardware: Hardware) -> std::result::Result<Arc<Console>, String> {
        std::fs::create_dir_all(&options.data_dir)
            .map_err(|e| format!("cannot create {}: {e}", options.data_dir.display()))?;
        let store = SessionStore::open(&options.data_dir).map_err(|e| e.to_string())?;
        let journal = Arc::new(Journal::open(&options.data_dir).map_err(|e| e.to_string())?);
        let status = HardwareStatus {
            link: hardware.link.describe(),
            mocap: hardware.mocap.describe(),
            control_rate_hz: options.control_rate_hz,
            mocap_rate_hz: hardware.mocap.rate_hz(),
            pacing: format!("{:?}", hardware.pacing).to_lowercase(),
            ..HardwareStatus::default()
        };
        let journal_tx = {
            let (tx, rx) = std::sync::mpsc::channel::<Entry>();
            let journal = journal.clone();
            // Ends when the console (the only sender) is dropped, after writing what is queued.
            std::thread::Builder::new()
                .name("journal".into())
                .spawn(move || {
                    for entry in rx {
                        if let Err(e) = journal.append(&entry) {
                            tracing::error!(error = %e, kind = ?entry.kind, "journal entry lost");
                        }
                    }
                })
                .map_err(|e| format!("cannot start the journal writer: {e}"))?;
            tx
        };
        let channel = runner::channel();
        let interlock = Arc::new(Interlock::new(runner::waker(&channel.0)));
        let runner = TrialRunner::start(
            hardware,
            interlock.clone(),
            options.exec.clone(),
            options.realtime,
            status,
            channel,
        )
        .map_err(|e| format!("cannot start the control thread: {e}"))?;
        let models = super::models::ModelStore::open(&options.data_dir)?;
        let active = match models.active() {
            None => (None, Arc::new(options.robot.clone())),
            Some(id) => match super::models::load_model(&models, &options.robot, id) {
                Ok(m) => (Some(id), Arc::new(m)),
                Err(e) => {
                    // Loudly, and with the config's own model: never a half-loaded one.
                    tracing::error!(model = id, error = %e, "the active model cannot be loaded; new sessions use the robot config's");
                    (None, Arc::new(options.robot.clone()))
                }
            },
        };
        let mut console = Console {
            models,
            active_model: Mutex::new(active),
            model_writer: Mutex::new(()),
            sweep: Mutex::new(None),
            robot: options.robot,
            store,
            journal,
            journal_tx,
            tokens: options.tokens,
            tickets: Tickets::default(),
            lease: ControlLease::new(options.control_idle_takeover),
            events: EventBus::new(4096),
            interlock,
            runner,
            sessions: Mutex::new(BTreeMap::new()),
            read_only: BTreeMap::new(),
            restore_failures: Vec::new(),
            rate_hz: options.control_rate_hz,
            activity: Arc::new(Activity::default()),
            limits: options.limits,
            open_recording: options.open_recording,
            registration: Mutex::new(Vec::new()),
            mocap_up_axis: options.mocap_up_axis,
            renderer: Mutex::new(None),
        };
        let stored = console.journal.sessions().map_err(|e| e.to_string())?;
        for (id, manifest) in stored {
            // A session whose stored task or settings break this console's
            // bounds is kept, for reading only, with the reason.
            let manifest = match manifest.map(|m| {
                let broken = console.check_bounds(&m).err();
                (m, broken)
            }) {
                Ok((m, Some(e))) => {
                    let note = format!("read-only: it breaks a bound of this console ({e})");
                    tracing::warn!(session = id, %note, "session loaded read-only");
                    let entry = Entry::new(EntryKind::RestoreFailed, "console")
                        .session(id)
                        .detail(serde_json::json!({"reason": note, "read_only": true}));
                    if let Err(e) = console.journal.append(&entry) {
                        tracing::error!(error = %e, "read-only load not journalled");
                    }
                    console.read_only.insert(id, ReadOnlySession { manifest: m, note });
                    continue;
                }
                other => other.map(|(m, _)| m),
            };
            let restored = manifest.and_then(|m| console.restore(m).map_err(|e| e.to_string()));
            match restored {
                Ok(entry) => {
                    lock(&console.sessions).insert(id, Arc::new(entry));
                }
                Err(reason) => {
                    tracing::error!(session = id, %reason, "session not restored");
                    let entry = Entry::new(EntryKind::RestoreFailed, "console")
                        .session(id)
                        .detail(serde_json::json!({"reason": reason}));
                    if let Err(e) = console.journal.append(&entry) {
                        tracing::error!(error = %e, "restore failure not journalled");
                    }
                    console.restore_failures.push(RestoreFailure { session: id, reason });
                }
            }
        }
        Ok(Arc::new(console))
    }

    /// Sessions that could not be restored, with the reason.
    pub fn restore_failures(&self) -> &[RestoreFailure] {
        &self.restore_failures
    }

    fn reference(&self, task: &TaskSpec) -> Result<Trajectory> {
        match task {
            TaskSpec::Builtin { name } => load_task(&self.robot, name, self.rate_hz)
                .map(|(t, _)| t)
                .map_err(|e| ConsoleError::invalid("task", e)),
            TaskSpec::Custom { points, .. } => {
                custom_task(points, self.rate_hz).map_err(|e| ConsoleError::invalid("points", e))
            }
        }
    }

    /// Books a trial that was running when the console died: the recording
    /// is repaired and read back, and the trial listed as `interrupted`.
    fn recover_in_flight(&self, manifest: &mut Manifest, f: InFlight) -> Result<()> {
        let path = self.store.trial_mcap(manifest.id, f.trial);
        let recovered = if path.exists() {
            recover(&path).map_err(ConsoleError::Storage)?
        } else {
            crate::recording::Recovered {
                messages: 0,
                samples: Vec::new(),
                was_complete: false,
            }
        };
        let first_ns = recovered.samples.first().map_or(0, |s| s.0);
        let reason = "interrupted: the console stopped during the trial".to_string();
        let data = TrialData {
            trial: f.trial,
            times_s: recovered
                .samples
                .iter()
                .map(|s| (s.0 - first_ns) as f64 / 1e9)
                .collect(),
            commanded: recovered.samples.iter().map(|s| s.1.clone()).collect(),
            measured_joints: recovered.samples.iter().map(|s| s.2.clone()).collect(),
            measured_poses: None,
            mocap_gap: None,
            mocap_frames: 0,
            invalid_mocap_frames: 0,
            aborted: Some(reason.clone()),
        };
        self.store.save_trial(manifest.id, &data)?;
        let samples = data.times_s.len();
        manifest.trials.push(TrialMeta {
            trial: f.trial,
            approved_by: f.approved_by.clone(),
            approved_at_unix_s: f.approved_at_unix_s,
            plan_id: Some(f.plan_id.clone()),
            outcome: Outcome::Interrupted,
            abort_reason: Some(reason),
            learned_from: false,
            learn_despite_gaps: f.learn_despite_gaps,
            e_norm: None,
            max_position_error_m: None,
            max_orientation_error_rad: None,
            ik_seconds: 0.0,
            ik_failures: 0,
            mocap_gap_fraction: 1.0,
            samples,
            recording_error: None,
        });
        let entry = Entry::new(EntryKind::TrialInterrupted, "console")
            .session(manifest.id)
            .trial(f.trial)
            .detail(serde_json::json!({
                "approved_by": f.approved_by, "plan_id": f.plan_id,
                "samples_recovered": samples, "messages_recovered": recovered.messages,
            }));
        self.journal.commit(manifest, &entry)?;
        tracing::warn!(
            session = manifest.id,
            trial = f.trial,
            samples,
            "recovered a trial the console was running when it stopped"
        );
        Ok(())
    }

    /// The bounds a new session must meet, checked on a stored one without
    /// building anything large from it.
    fn check_bounds(&self, manifest: &Manifest) -> Result<()> {
        let duration = match &manifest.task {
            TaskSpec::Custom { points, .. } => {
                check_points(&self.limits, points)?;
                match (points.first(), points.last()) {
                    (Some(a), Some(b)) => b[0] - a[0],
                    _ => 0.0,
                }
            }
            builtin => {
                let r = self.reference(builtin)?;
                r.len() as f64 * r.sample_period_s
            }
        };
        validate_spec(&manifest.current, self.rate_hz, duration)
    }

    fn restore(&self, mut manifest: Manifest) -> Result<SessionEntry> {
        if let Some(f) = manifest.in_flight.take() {
            self.recover_in_flight(&mut manifest, f)?;
        }
        let reference = self.reference(&manifest.task)?;
        let model = self.model_for(manifest.model)?;
        let mut learning = Session::new(model.solver(), reference.clone(), settings_from(&manifest.initial)?)
            .map_err(|e| ConsoleError::Internal(e.to_string()))?;
        let mut spec = manifest.initial.clone();
        for meta in &manifest.trials {
            for c in manifest.changes.iter().filter(|c| c.before_trial == meta.trial) {
                c.change.apply(&mut spec, &mut learning)?;
            }
            let planned = learning.plan().map_err(|e| ConsoleError::PlanRefused(e.to_string()))?;
            let record = match self.store.load_trial(manifest.id, meta.trial) {
                Ok(data) => record_from(&data, meta.outcome),
                // A trial that failed before its data reached the disk.
                Err(_) if meta.outcome == Outcome::Failed => TrialRecord::failed(Fault::Recorded("no data".into())),
                Err(e) => return Err(e.into()),
            };
            learning
                .complete(&planned, &record, meta.learn_despite_gaps)
                .map_err(|e| ConsoleError::Internal(e.to_string()))?;
        }
        let next = manifest.trials.len() + 1;
        for c in manifest.changes.iter().filter(|c| c.before_trial >= next) {
            c.change.apply(&mut spec, &mut learning)?;
        }
        let learned = learned(&learning);
        let phase = match learned.stopped {
            Some(r) => Phase::Converged(r),
            None => Phase::Ready,
        };
        Ok(SessionEntry {
            write: Mutex::new(()),
            core: Mutex::new(SessionCore {
                manifest,
                phase,
                learned,
            }),
            learner: Mutex::new(learning),
            reference: Arc::new(reference),
        })
    }

    // ----- authentication and control -----

    pub fn authenticate(&self, token: &str) -> Option<Principal> {
        self.tokens.authenticate(token)
    }

    pub fn events(&self) -> &EventBus {
        &self.events
    }

    /// Hands `entry` to the journal writer thread: for callers on the async
    /// runtime (the e-stop among them) whose action must not wait for an fsync.
    fn journal_later(&self, entry: Entry) {
        if let Err(e) = self.journal_tx.send(entry) {
            tracing::error!(kind = ?e.0.kind, "the journal writer has stopped; entry lost");
        }
    }

    /// Takes control: free, from a holder idle beyond the limit, or with
    /// `force` (a reason) from anyone. Takeovers are journalled and broadcast.
    pub fn take_control(&self, p: &Principal, force: Option<&str>) -> Result<Takeover> {
        let how = self.lease.take(p, force)?;
        let (previous, reason) = match &how {
            Takeover::Free => (None, None),
            Takeover::FromIdle { previous } => (Some(previous.clone()), Some("the holder was idle".to_string())),
            Takeover::Forced { previous, reason } => (Some(previous.clone()), Some(reason.clone())),
        };
        if previous.is_some() {
            tracing::warn!(by = %p.name, ?previous, ?reason, "control taken over");
        }
        self.journal_later(
            Entry::new(EntryKind::ControlTaken, p.name.clone())
                .detail(serde_json::json!({"taken_from": previous, "reason": reason})),
        );
        self.events.publish(&Event::Control {
            holder: Some(p.name.clone()),
            taken_from: previous,
            reason,
        });
        Ok(how)
    }

    /// A single-use WebSocket ticket for `p`.
    pub fn ws_ticket(&self, p: &Principal) -> String {
        self.tickets.issue(p)
    }

    /// The caller behind a WebSocket ticket (spent by this call).
    pub fn redeem_ticket(&self, ticket: &str) -> Option<Principal> {
        self.tickets.redeem(ticket)
    }

    pub fn release_control(&self, p: &Principal) -> Result<()> {
        self.lease.release(p)?;
        self.journal_later(Entry::new(EntryKind::ControlReleased, p.name.clone()));
        self.events.publish(&Event::Control {
            holder: None,
            taken_from: None,
            reason: None,
        });
        Ok(())
    }

    pub fn control_holder(&self) -> Option<String> {
        self.lease.holder()
    }

    // ----- emergency stop -----

    /// Stops any trial at once and latches until an operator resets it.
    /// Honoured from any authenticated caller. Touches only atomics and a
    /// channel: the control thread sends the hold within one period.
    pub fn emergency_stop(&self, p: &Principal) {
        self.interlock.trip(StopRequest::EmergencyStop);
        self.events.publish(&Event::EmergencyStop {
            by: p.name.clone(),
            latched: true,
        });
        self.journal_later(Entry::new(EntryKind::EmergencyStop, p.name.clone()));
    }

    pub fn reset_emergency_stop(&self, p: &Principal) -> Result<()> {
        self.lease.require(p)?;
        if self.interlock.shutting_down() {
            return Err(ConsoleError::ShuttingDown);
        }
        if self.activity.busy() {
            return Err(ConsoleError::TrialStopping);
        }
        self.interlock.reset();
        self.journal_later(Entry::new(EntryKind::EmergencyStopReset, p.name.clone()));
        self.events.publish(&Event::EmergencyStop {
            by: p.name.clone(),
            latched: false,
        });
        Ok(())
    }

    pub fn estop_latched(&self) -> bool {
        self.interlock.latched()
    }

    /// From the newest e-stop to the hold the control thread sent for it (ms).
    pub fn last_estop_to_hold_ms(&self) -> Option<f64> {
        self.interlock.last_trip_to_hold_ms()
    }

    // ----- sessions -----

    pub(super) fn entry(&self, id: u64) -> Result<Arc<SessionEntry>> {
        if let Some(r) = self.read_only.get(&id) {
            return Err(ConsoleError::ReadOnly {
                session: id,
                note: r.note.clone(),
            });
        }
        lock(&self.sessions)
            .get(&id)
            .cloned()
            .ok_or(ConsoleError::NoSession(id))
    }

    /// Whether session `id` (runnable or read-only) recorded `trial`:
    /// checked in place, since a manifest may hold 100 000 task rows and
    /// callers run on the async runtime.
    pub(super) fn has_stored_trial(&self, id: u64, trial: usize) -> Result<bool> {
        let has = |m: &Manifest| m.trials.iter().any(|t| t.trial == trial);
        match self.read_only.get(&id) {
            Some(r) => Ok(has(&r.manifest)),
            None => Ok(has(&lock(&self.entry(id)?.core).manifest)),
        }
    }

    pub fn sessions(&self) -> Vec<SessionView> {
        let entries: Vec<_> = lock(&self.sessions).values().cloned().collect();
        let mut views: Vec<SessionView> = entries.iter().map(|e| view(&lock(&e.core), &e.reference)).collect();
        views.extend(self.read_only.values().map(read_only_view));
        views.sort_by_key(|v| v.id);
        views
    }

    pub fn session_count(&self) -> usize {
        lock(&self.sessions).len()
    }

    pub fn session(&self, id: u64) -> Result<SessionView> {
        if let Some(r) = self.read_only.get(&id) {
            return Ok(read_only_view(r));
        }
        let e = self.entry(id)?;
        Ok(view(&lock(&e.core), &e.reference))
    }

    pub fn journal_entries(&self, session: Option<u64>, limit: usize) -> Result<Vec<JournalRow>> {
        Ok(self.journal.entries(session, None, limit)?)
    }

    /// Entries of one kind (for example the audit log), oldest first.
    pub fn journal_kind(&self, session: Option<u64>, kind: EntryKind, limit: usize) -> Result<Vec<JournalRow>> {
        Ok(self.journal.entries(session, Some(kind), limit)?)
    }

    /// Records an authenticated write through the API (off the caller's thread).
    pub fn audit(&self, who: &Principal, method: &str, path: &str, status: u16) {
        // `/api/sessions/{id}/…` belongs to that session.
        let session = path
            .strip_prefix("/api/sessions/")
            .and_then(|rest| rest.split('/').next())
            .and_then(|id| id.parse::<u64>().ok());
        let mut entry = Entry::new(EntryKind::Audit, who.name.clone()).detail(serde_json::json!({
            "method": method, "path": path, "status": status, "role": who.role,
        }));
        entry.session = session;
        self.journal_later(entry);
    }

    pub fn create_session(&self, p: &Principal, req: CreateSession) -> Result<SessionView> {
        self.lease.require(p)?;
        let task = match (req.task, &req.points) {
            (TaskName::Lemniscate | TaskName::Glass, None) => TaskSpec::Builtin {
                name: req.task.as_str().into(),
            },
            (TaskName::Custom, Some(points)) => {
                check_points(&self.limits, points)?;
                TaskSpec::Custom {
                    name: "custom".into(),
                    points: points.clone(),
                }
            }
            (TaskName::Custom, None) => return Err(ConsoleError::invalid("points", "a custom task needs `points`")),
            (builtin, Some(_)) => {
                return Err(ConsoleError::invalid(
                    "points",
                    format!(
                        "only a custom task takes `points`; `{}` comes from the robot config",
                        builtin.as_str()
                    ),
                ));
            }
        };
        let spec = spec_for(&req)?;
        let reference = self.reference(&task)?;
        validate_spec(&spec, self.rate_hz, reference.len() as f64 * reference.sample_period_s)?;
        let (model_id, model) = self.active_model();
        let learning = Session::new(model.solver(), reference.clone(), settings_from(&spec)?)
            .map_err(|e| ConsoleError::PlanRefused(e.to_string()))?;
        let created = now_unix_s();
        let manifest = self.journal.create_session(created, &p.name, |id| Manifest {
            id,
            created_unix_s: created,
            created_by: p.name.clone(),
            robot: self.robot.path.display().to_string(),
            model: model_id,
            task,
            initial: spec.clone(),
            current: spec,
            changes: Vec::new(),
            trials: Vec::new(),
            rejected: Vec::new(),
            in_flight: None,
            notes: Vec::new(),
        })?;
        let id = manifest.id;
        let entry = Arc::new(SessionEntry {
            write: Mutex::new(()),
            core: Mutex::new(SessionCore {
                manifest,
                phase: Phase::Ready,
                learned: LearnerView::default(),
            }),
            learner: Mutex::new(learning),
            reference: Arc::new(reference),
        });
        let v = view(&lock(&entry.core), &entry.reference);
        lock(&self.sessions).insert(id, entry);
        self.events.publish(&Event::SessionState {
            session: id,
            state: SessionState::Ready,
            trial: 1,
        });
        Ok(v)
    }

    pub fn update_settings(&self, p: &Principal, id: u64, patch: SettingsPatch) -> Result<SessionView> {
        self.lease.require(p)?;
        let entry = self.entry(id)?;
        let changes = patch.changes()?;
        let _write = lock(&entry.write);
        let before = {
            let core = lock(&entry.core);
            core.phase.check_settings_change()?;
            core.manifest.clone()
        };
        // Validate everything on a copy first: a refused patch changes nothing.
        let mut spec = before.current.clone();
        for c in &changes {
            c.apply_to(&mut spec);
        }
        let duration = entry.reference.len() as f64 * entry.reference.sample_period_s;
        validate_spec(&spec, self.rate_hz, duration)?;
        let before_trial = before.trials.len() + 1;
        let at = now_unix_s();
        let mut manifest = before.clone();
        let learned = {
            let mut learning = lock(&entry.learner);
            let mut current = manifest.current.clone();
            for c in &changes {
                c.apply(&mut current, &mut learning)?;
                manifest.changes.push(Change {
                    before_trial,
                    by: p.name.clone(),
                    at_unix_s: at,
                    change: c.clone(),
                });
            }
            manifest.current = current;
            learned(&learning)
        };
        let journal_entry = Entry::new(EntryKind::SettingsChanged, p.name.clone())
            .session(id)
            .detail(serde_json::json!(changes));
        if let Err(e) = self.journal.commit(&manifest, &journal_entry) {
            // Undo the learner's side so memory matches what is stored.
            self.rebuild_learner(&entry, &before)?;
            return Err(e.into());
        }
        let v = {
            let mut core = lock(&entry.core);
            core.manifest = manifest;
            core.learned = learned;
            core.phase.settings_changed(learned.stopped);
            view(&core, &entry.reference)
        };
        for c in changes {
            self.events.publish(&Event::SettingsChanged {
                session: id,
                by: p.name.clone(),
                field: c.field().into(),
                value: c.value(),
            });
        }
        Ok(v)
    }

    /// Replays a session's learner from its manifest (after a failed commit).
    fn rebuild_learner(&self, entry: &SessionEntry, manifest: &Manifest) -> Result<()> {
        let mut fresh = manifest.clone();
        fresh.in_flight = None;
        let rebuilt = self.restore(fresh)?;
        *lock(&entry.learner) = rebuilt.learner.into_inner().unwrap_or_else(|e| e.into_inner());
        Ok(())
    }

    /// Runs the law and the IK for the next trial and holds the command for approval.
    pub fn plan(self: &Arc<Self>, p: &Principal, id: u64) -> Result<Preview> {
        self.lease.require(p)?;
        let entry = self.entry(id)?;
        lock(&entry.core).phase.begin_planning()?;
        // The slow part, with only the learner locked.
        let planned = {
            let mut learning = lock(&entry.learner);
            catch_unwind(AssertUnwindSafe(|| -> Result<(PlannedCommand, Preview)> {
                let planned = learning.plan().map_err(|e| ConsoleError::PlanRefused(e.to_string()))?;
                let previous = learning.command(planned.trial - 1).cloned();
                let preview = Preview::build(
                    learning.ik().model(),
                    &planned,
                    &entry.reference.poses,
                    entry.reference.sample_period_s,
                    previous.as_ref(),
                );
                Ok((planned, preview))
            }))
            .unwrap_or_else(|_| Err(ConsoleError::Internal("planning panicked".into())))
        };
        let (planned, preview) = match planned {
            Ok(p) => p,
            Err(e) => {
                lock(&entry.core).phase.planning_failed();
                return Err(e);
            }
        };
        let plan_id = PlanId(preview.plan_id.clone());
        let auto = {
            let mut core = lock(&entry.core);
            let auto = core.manifest.current.auto_approve.filter(|a| {
                preview.ik_failures.is_empty()
                    && preview.peak_speed.iter().all(|&v| v <= a.max_speed_rad_s)
                    && preview
                        .change_from_previous
                        .as_ref()
                        .is_some_and(|c| c.iter().all(|&v| v <= a.max_change_rad))
            });
            core.phase.planned(
                Arc::new(Pending {
                    planned,
                    preview: preview.clone(),
                }),
                plan_id.clone(),
            );
            auto
        };
        self.events.publish(&Event::SessionState {
            session: id,
            state: SessionState::PendingApproval,
            trial: preview.trial,
        });
        if let Some(bounds) = auto {
            let auto_principal = Principal {
                name: format!("auto ({})", p.name),
                role: Role::Operator,
            };
            tracing::info!(
                session = id,
                trial = preview.trial,
                ?bounds,
                "auto-approved within bounds"
            );
            self.start_trial(id, Some(&plan_id.0), false, auto_principal)?;
        }
        Ok(preview)
    }

    pub fn pending(&self, id: u64) -> Result<Preview> {
        let entry = self.entry(id)?;
        let core = lock(&entry.core);
        core.phase
            .pending()
            .map(|(p, _)| p.preview.clone())
            .ok_or(ConsoleError::NothingPending(id))
    }

    /// Drops the pending plan, recording who and why.
    fn drop_plan(&self, p: &Principal, id: u64, reason: Option<String>) -> Result<SessionView> {
        let entry = self.entry(id)?;
        let _write = lock(&entry.write);
        let (manifest, trial, plan_id) = {
            let mut core = lock(&entry.core);
            let (plan, plan_id) = core.phase.drop_pending(id)?;
            let trial = plan.planned.trial;
            core.manifest.rejected.push(Rejection {
                trial,
                plan_id: Some(plan_id.0.clone()),
                by: p.name.clone(),
                at_unix_s: now_unix_s(),
                reason: reason.clone(),
            });
            (core.manifest.clone(), trial, plan_id)
        };
        let journal_entry = Entry::new(EntryKind::Rejected, p.name.clone())
            .session(id)
            .trial(trial)
            .detail(serde_json::json!({"plan_id": plan_id, "reason": reason}));
        self.journal.commit(&manifest, &journal_entry)?;
        self.events.publish(&Event::SessionState {
            session: id,
            state: SessionState::Ready,
            trial,
        });
        Ok(view(&lock(&entry.core), &entry.reference))
    }

    pub fn reject(&self, p: &Principal, id: u64, reason: Option<String>) -> Result<SessionView> {
        self.lease.require(p)?;
        self.drop_plan(p, id, reason)
    }

    /// Approves exactly the pending command named by `plan_id`; the trial
    /// runs on the control thread once the approval is durable.
    pub fn approve(
        self: &Arc<Self>,
        p: &Principal,
        id: u64,
        plan_id: Option<&str>,
        learn_despite_gaps: bool,
    ) -> Result<()> {
        self.lease.require(p)?;
        self.start_trial(id, plan_id, learn_despite_gaps, p.clone())
    }

    fn start_trial(
        self: &Arc<Self>,
        id: u64,
        plan_id: Option<&str>,
        learn_despite_gaps: bool,
        by: Principal,
    ) -> Result<()> {
        if self.interlock.shutting_down() {
            return Err(ConsoleError::ShuttingDown);
        }
        if self.interlock.latched() {
            return Err(ConsoleError::EstopLatched);
        }
        let entry = self.entry(id)?;
        let _write = lock(&entry.write);
        let approved_at = now_unix_s();
        let (pending, plan_id, manifest, token) = {
            let mut core = lock(&entry.core);
            // The approval first: a stale id changes nothing, not even the robot's availability.
            let plan_id = core.phase.check_approval(id, plan_id)?.1.clone();
            let token = self.activity.begin().ok_or(ConsoleError::RobotBusy)?;
            let trial = core.manifest.trials.len() + 1;
            let pending = core.phase.execute(trial)?;
            core.manifest.in_flight = Some(InFlight {
                trial: pending.planned.trial,
                plan_id: plan_id.0.clone(),
                approved_by: by.name.clone(),
                approved_at_unix_s: approved_at,
                learn_despite_gaps,
            });
            (pending, plan_id, core.manifest.clone(), token)
        };
        let trial = pending.planned.trial;
        // Durable before the first command leaves: who, when, which plan, what it showed.
        let approval = Entry::new(EntryKind::Approved, by.name.clone())
            .session(id)
            .trial(trial)
            .detail(serde_json::json!({
                "plan_id": plan_id, "approved_at_unix_s": approved_at,
                "learn_despite_gaps": learn_despite_gaps, "preview": pending.preview.summary(),
            }));
        let started = self
            .journal
            .commit(&manifest, &approval)
            .and_then(|_| {
                self.journal
                    .append(&Entry::new(EntryKind::TrialStarted, "console").session(id).trial(trial))
            })
            .map_err(ConsoleError::from)
            .and_then(|_| {
                self.launch(
                    &entry,
                    id,
                    &pending,
                    &plan_id,
                    &by,
                    approved_at,
                    learn_despite_gaps,
                    token,
                )
            });
        if let Err(e) = started {
            // Nothing moved: back to awaiting approval, as stored before.
            let mut core = lock(&entry.core);
            core.manifest.in_flight = None;
            core.phase = Phase::AwaitingApproval { plan: pending, plan_id };
            let state = core.phase.state();
            drop(core);
            tracing::error!(session = id, trial, error = %e, "trial not started");
            // Viewers may have been told it started (see `launch`).
            self.events.publish(&Event::SessionState {
                session: id,
                state,
                trial,
            });
            return Err(e);
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn launch(
        self: &Arc<Self>,
        entry: &Arc<SessionEntry>,
        id: u64,
        pending: &Arc<Pending>,
        plan_id: &PlanId,
        by: &Principal,
        approved_at: f64,
        learn_despite_gaps: bool,
        token: ActivityToken,
    ) -> Result<()> {
        let trial = pending.planned.trial;
        let spec = lock(&entry.core).manifest.current.clone();
        let mut metadata = BTreeMap::new();
        metadata.insert("session".into(), id.to_string());
        metadata.insert("trial".into(), trial.to_string());
        metadata.insert("approved_by".into(), by.name.clone());
        metadata.insert("plan_id".into(), plan_id.0.clone());
        metadata.insert("settings".into(), serde_json::to_string(&spec).unwrap_or_default());
        let mut settings = settings_metadata(&serde_json::to_value(&spec).unwrap_or_default());
        settings.insert("operator".into(), by.name.clone());
        settings.insert("plan_id".into(), plan_id.0.clone());
        let header = RecordingHeader {
            session_id: id,
            trial,
            joint_names: self.robot.model.joint_names().map(String::from).collect(),
            reference: Arc::new(entry.reference.poses.clone()),
            desired: Arc::new(pending.planned.desired.clone()),
            metadata,
            settings,
            robot: Some(RecordedRobot::of(&self.robot)),
        };
        std::fs::create_dir_all(self.store.session_dir(id)).map_err(|e| {
            ConsoleError::Storage(format!("cannot create {}: {e}", self.store.session_dir(id).display()))
        })?;
        let recording = Arc::new(
            LiveRecording::start(&self.store.trial_mcap(id, trial), header, self.open_recording.clone())
                .map_err(|e| ConsoleError::Storage(format!("recording not started: {e}")))?,
        );
        let reference = entry.reference.clone();
        let events = self.events.clone();
        let decimate = ((self.rate_hz / 30.0).round() as usize).max(1);
        let rec = recording.clone();
        let observer = Box::new(move |sample: crate::trial::LiveSample<'_>| {
            rec.sample(sample.index, sample.unix_ns, sample.commanded, sample.measured);
            if sample.index.is_multiple_of(decimate) && events.subscribers() > 0 {
                let r = &reference.poses[sample.index.min(reference.len() - 1)];
                events.publish(&Event::Sample {
                    session: id,
                    trial,
                    index: sample.index,
                    time_s: sample.time_s,
                    tool: sample
                        .latest_pose
                        .map(|p| [p.translation.x, p.translation.y, p.translation.z]),
                    reference: [r.translation.x, r.translation.y, r.translation.z],
                    error: sample
                        .latest_pose
                        .map(|p| ilc_core::kinematics::pose_error(r, &p).into()),
                    joints: sample.measured.to_vec(),
                });
            }
        });
        let rec = recording.clone();
        let stop_check = Box::new(move || rec.failure().map(|e| format!("recording failed: {e}")));
        let ctx = TrialContext {
            session: id,
            entry: entry.clone(),
            planned: pending.clone(),
            plan_id: plan_id.clone(),
            approved_by: by.name.clone(),
            approved_at_unix_s: approved_at,
            learn_despite_gaps,
            recording: Mutex::new(Some(recording)),
            period_s: 1.0 / self.rate_hz,
            _token: token,
        };
        let console = self.clone();
        self.interlock.clear_request();
        let job = TrialJob {
            model: Some(Box::new(self.robot.model.clone())),
            commands: pending.planned.joints(),
            observer,
            stop_check,
            done: Box::new(move |record| console.finish_trial(ctx, record)),
        };
        // Published before the hand-off: once the control thread has the job,
        // its samples and its end are published from there, and a viewer must
        // hear of the start first.
        self.events.publish(&Event::TrialStarted {
            session: id,
            trial,
            samples: pending.planned.ik.samples.len(),
            approved_by: by.name.clone(),
        });
        self.events.publish(&Event::SessionState {
            session: id,
            state: SessionState::Executing,
            trial,
        });
        self.runner
            .run(job)
            .map_err(|_| ConsoleError::Internal("the control thread has stopped".into()))
    }

    /// Books a finished trial: data file, learner, recording, manifest,
    /// journal. Any failure on the way ends the trial as `failed` with the
    /// reason instead of wedging the session.
    fn finish_trial(&self, ctx: TrialContext, record: TrialRecord) {
        let result = catch_unwind(AssertUnwindSafe(|| self.book_trial(&ctx, &record)));
        let failure = match result {
            Ok(Ok(())) => None,
            Ok(Err(e)) => Some(e.to_string()),
            Err(p) => Some(format!(
                "bookkeeping panicked: {}",
                p.downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_default()
            )),
        };
        if let Some(reason) = failure {
            tracing::error!(session = ctx.session, trial = ctx.planned.planned.trial, %reason, "trial bookkeeping failed");
            self.book_failure(&ctx, &record, reason);
        }
        // `ctx` drops here: its activity token frees the robot.
    }

    fn book_trial(&self, ctx: &TrialContext, record: &TrialRecord) -> Result<()> {
        let planned = &ctx.planned.planned;
        let id = ctx.session;
        let mut fault = match &record.outcome {
            TrialOutcome::Failed { fault, .. } => Some(fault.to_string()),
            _ => None,
        };
        if fault.is_none()
            && let Some(e) = ctx.recording_failure()
        {
            fault = Some(format!("recording failed: {e}"));
        }
        let data = TrialData {
            trial: planned.trial,
            times_s: record.times_s.clone(),
            commanded: record.commanded.clone(),
            measured_joints: record.measured_joints.clone(),
            measured_poses: record.poses.as_ref().map(|p| p.poses.iter().map(pose_row).collect()),
            mocap_gap: record.poses.as_ref().map(|p| p.gap.clone()),
            mocap_frames: record.mocap_frames,
            invalid_mocap_frames: record.invalid_mocap_frames,
            aborted: fault.clone().or_else(|| record.outcome.reason()),
        };
        // Data first: a crash after this keeps the trial's measurements.
        if let Err(e) = self.store.save_trial(id, &data) {
            fault.get_or_insert(format!("trial data not stored: {e}"));
        }
        let outcome = match (&fault, record.completed()) {
            (Some(_), _) => Outcome::Failed,
            (None, true) => Outcome::Completed,
            (None, false) => Outcome::Aborted,
        };
        // A failed trial is never learned from.
        let learn_record;
        let for_learner = if outcome == Outcome::Failed && record.completed() {
            learn_record = record_from(&data, Outcome::Failed);
            &learn_record
        } else {
            record
        };
        let n = record.times_s.len();
        let (summary, update, learned) = {
            let mut learning = lock(entry_learner(ctx));
            let summary = learning
                .complete(planned, for_learner, ctx.learn_despite_gaps)
                .map_err(|e| ConsoleError::Internal(e.to_string()))?
                .clone();
            (summary, learning.last_update().cloned(), learned(&learning))
        };
        let mut tail = RecordingTail::of_trial(
            record,
            &ctx.entry.reference.poses,
            ctx.period_s,
            update.map(|u| u.filtered),
            summary.metrics,
            outcome.as_str(),
        );
        let (notes, since) = {
            let core = lock(&ctx.entry.core);
            // The previous trial's end: notes since then go into this recording.
            let since = core
                .manifest
                .trials
                .iter()
                .rfind(|t| t.trial < planned.trial)
                .map_or(0.0, |t| t.approved_at_unix_s + t.samples as f64 * ctx.period_s);
            (core.manifest.notes.clone(), since)
        };
        tail.logs = trial_logs(ctx, planned.trial, &notes, since, data.aborted.as_deref());
        let recording_error = ctx.finish_recording(tail);
        let meta = TrialMeta {
            trial: planned.trial,
            approved_by: ctx.approved_by.clone(),
            approved_at_unix_s: ctx.approved_at_unix_s,
            plan_id: Some(ctx.plan_id.0.clone()),
            outcome,
            abort_reason: fault.or(data.aborted),
            learned_from: summary.learned_from,
            learn_despite_gaps: ctx.learn_despite_gaps,
            e_norm: summary.metrics.map(|m| m.e_norm),
            max_position_error_m: summary.metrics.map(|m| m.max_position_error_m),
            max_orientation_error_rad: summary.metrics.map(|m| m.max_orientation_error_rad),
            ik_seconds: summary.ik_seconds,
            ik_failures: summary.ik_failures,
            mocap_gap_fraction: summary.mocap_gap_fraction,
            samples: n,
            recording_error,
        };
        self.commit_trial_end(ctx, meta, learned)
    }

    /// Stores the trial's end and moves the session on.
    fn commit_trial_end(&self, ctx: &TrialContext, meta: TrialMeta, learned: LearnerView) -> Result<()> {
        let id = ctx.session;
        let _write = lock(&ctx.entry.write);
        let manifest = {
            let mut core = lock(&ctx.entry.core);
            if !core.manifest.trials.iter().any(|t| t.trial == meta.trial) {
                core.manifest.trials.push(meta.clone());
            }
            core.manifest.in_flight = None;
            core.learned = learned;
            core.phase.trial_ended(learned.stopped);
            core.manifest.clone()
        };
        let entry = Entry::new(EntryKind::TrialEnded, "console")
            .session(id)
            .trial(meta.trial)
            .detail(serde_json::json!({
                "outcome": meta.outcome, "reason": meta.abort_reason, "samples": meta.samples,
                "e_norm": meta.e_norm, "learned_from": meta.learned_from,
            }));
        let stored = self.journal.commit(&manifest, &entry);
        self.events.publish(&Event::TrialCompleted {
            session: id,
            trial: meta.trial,
            outcome: meta.outcome.as_str().into(),
            e_norm: meta.e_norm,
            learned_from: meta.learned_from,
        });
        self.events.publish(&Event::SessionState {
            session: id,
            state: lock(&ctx.entry.core).phase.state(),
            trial: meta.trial + 1,
        });
        stored.map_err(ConsoleError::from)
    }

    /// The fallback when booking failed: the trial is listed as `failed`
    /// with the reason, the learner counts it (without learning from it) and
    /// the session goes on.
    fn book_failure(&self, ctx: &TrialContext, record: &TrialRecord, reason: String) {
        let planned = &ctx.planned.planned;
        let learned = {
            let mut learning = lock(entry_learner(ctx));
            if learning.trials().len() < planned.trial {
                let failed = TrialRecord::failed(Fault::Recorded(reason.clone()));
                if let Err(e) = learning.complete(planned, &failed, false) {
                    tracing::error!(error = %e, "the learner refused the failed trial");
                }
            }
            learned(&learning)
        };
        let meta = TrialMeta {
            trial: planned.trial,
            approved_by: ctx.approved_by.clone(),
            approved_at_unix_s: ctx.approved_at_unix_s,
            plan_id: Some(ctx.plan_id.0.clone()),
            outcome: Outcome::Failed,
            abort_reason: Some(reason),
            learned_from: false,
            learn_despite_gaps: ctx.learn_despite_gaps,
            e_norm: None,
            max_position_error_m: None,
            max_orientation_error_rad: None,
            ik_seconds: planned.ik_seconds,
            ik_failures: planned.ik.failures().len(),
            mocap_gap_fraction: 1.0,
            samples: record.times_s.len(),
            recording_error: ctx.recording_failure(),
        };
        if let Err(e) = self.commit_trial_end(ctx, meta, learned) {
            tracing::error!(error = %e, "the failed trial's end was not journalled");
        }
    }

    /// Asks the running trial to stop (robot holds, partial data kept) or drops a pending plan.
    pub fn abort(&self, p: &Principal, id: u64) -> Result<SessionView> {
        self.lease.require(p)?;
        let entry = self.entry(id)?;
        let executing = {
            let core = lock(&entry.core);
            if core.phase.pending().is_none() && !core.phase.is_executing() {
                return Ok(view(&core, &entry.reference));
            }
            core.phase.is_executing()
        };
        if executing {
            self.interlock.trip(StopRequest::OperatorAbort);
            return Ok(view(&lock(&entry.core), &entry.reference));
        }
        self.drop_plan(p, id, Some("aborted before execution".into()))
    }

    pub fn hardware_status(&self) -> HardwareStatus {
        self.runner.status()
    }

    pub fn trial_running(&self) -> bool {
        self.activity.busy()
    }

    pub fn robot(&self) -> &LoadedRobot {
        &self.robot
    }

    // ----- mocap registration -----

    /// Captures the robot's held pose (measured joints and mocap, averaged
    /// for half a second) between trials. Blocks for the capture: call it
    /// off the async runtime.
    pub fn capture_registration_pose(&self, p: &Principal) -> Result<RegistrationView> {
        self.lease.require(p)?;
        if self.interlock.latched() {
            return Err(ConsoleError::EstopLatched);
        }
        if self.trial_running() {
            return Err(ConsoleError::RobotBusy);
        }
        let full = || ConsoleError::Invalid {
            field: "poses".into(),
            message: format!("at most {MAX_POSES} held poses; clear them to start again"),
        };
        // Checked before the half-second capture, and again when keeping it.
        if lock(&self.registration).len() >= MAX_POSES {
            return Err(full());
        }
        let pose = self
            .runner
            .capture(&self.robot.model)
            .map_err(|e| ConsoleError::Registration(e.to_string()))?;
        let poses = {
            let mut kept = lock(&self.registration);
            if kept.len() >= MAX_POSES {
                return Err(full());
            }
            kept.push(pose);
            kept.clone()
        };
        // Solved outside the lock: a reader never waits for the solve.
        Ok(RegistrationView::of(&poses, self.mocap_up_axis))
    }

    /// The held poses so far and, once they determine it, the registration.
    pub fn registration(&self) -> RegistrationView {
        let poses = lock(&self.registration).clone();
        RegistrationView::of(&poses, self.mocap_up_axis)
    }

    pub fn clear_registration(&self, p: &Principal) -> Result<RegistrationView> {
        self.lease.require(p)?;
        lock(&self.registration).clear();
        // No poses: nothing to solve (cheap enough for an async handler).
        Ok(RegistrationView::of(&[], self.mocap_up_axis))
    }

    /// Stops the robot first: any trial stops with a hold, its bookkeeping
    /// is waited for (up to `deadline`), a running sweep is cancelled and
    /// waited for (up to `deadline`), the control thread holds and ends,
    /// and the shutdown is journalled. New approvals are refused from the
    /// first instant.
    pub fn shutdown(&self, deadline: Duration) {
        self.interlock.trip(StopRequest::Shutdown);
        if !self.activity.wait_idle(deadline) {
            tracing::error!("trial bookkeeping did not finish before the shutdown deadline");
        }
        // The sweep's sessions run on their own threads: stop them too, so
        // the journal says it was cancelled.
        if !self.stop_sweep(deadline) {
            tracing::error!("the sweep did not stop before the shutdown deadline");
        }
        self.runner.stop();
        if let Err(e) = self.journal.append(&Entry::new(EntryKind::Shutdown, "console")) {
            tracing::error!(error = %e, "shutdown not journalled");
        }
    }

    /// Waits until no trial is running or being booked; false on timeout.
    pub fn wait_idle(&self) -> bool {
        self.activity.wait_idle(Duration::from_secs(120))
    }
}

fn entry_learner(ctx: &TrialContext) -> &Mutex<Session> {
    &ctx.entry.learner
}

impl TrialContext {
    fn recording_failure(&self) -> Option<String> {
        lock(&self.recording).as_ref().and_then(|r| r.failure())
    }

    /// Closes the recording; the error, if any, is kept with the trial. The
    /// control thread dropped its handles before the bookkeeping started, so
    /// this is the last one.
    fn finish_recording(&self, tail: RecordingTail) -> Option<String> {
        let rec = lock(&self.recording).take()?;
        match Arc::try_unwrap(rec) {
            Ok(r) => r.finish(tail).err(),
            Err(_) => Some("the recording is still in use; it is closed when released".into()),
        }
    }
}

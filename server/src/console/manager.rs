//! The console: sessions, control, approvals, trial execution, persistence.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{SystemTime, UNIX_EPOCH};

use ilc_core::filter::ZeroPhaseFilter;
use ilc_core::ilc::{Gain, LawKind, StopRule};
use ilc_core::kinematics::Pose;
use ilc_core::nalgebra::{Quaternion, Translation3, UnitQuaternion};
use ilc_core::tasks::Trajectory;
use serde::Serialize;

use super::auth::{Principal, Role, TokenStore};
use super::events::{Event, EventBus};
use super::hardware::{Hardware, HardwareStatus, jitter_summary};
use super::manifest::{AutoApprove, Change, Manifest, Rejection, SettingsSpec, TaskSpec, TrialMeta};
use super::preview::Preview;
use crate::config::LoadedRobot;
use crate::learning::{FilterSettings, PlannedCommand, Session, SessionSettings, custom_task, load_task};
use crate::mocap::AlignedPoses;
use crate::recording::{SessionStore, TrialData, TrialRecording, write_trial_mcap};
use crate::trial::{ExecOptions, TrialOutcome, TrialRecord, run_trial_observed};

/// Why a console action was refused. The HTTP layer maps each to a status.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConsoleError {
    #[error("{0}")]
    BadRequest(String),
    #[error("{0}")]
    Forbidden(String),
    #[error("{0}")]
    NotFound(String),
    #[error("{0}")]
    Conflict(String),
    #[error("{0}")]
    Internal(String),
    /// A facility this machine lacks (e.g. any graphics adapter for plots).
    #[error("{0}")]
    Unavailable(String),
}

type Result<T> = std::result::Result<T, ConsoleError>;

fn now_unix_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

pub struct ConsoleOptions {
    pub robot: LoadedRobot,
    pub data_dir: PathBuf,
    pub tokens: TokenStore,
    pub control_rate_hz: f64,
    pub exec: ExecOptions,
}

/// A request to start a session.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CreateSession {
    /// `lemniscate`, `glass`, or `custom` with `points`.
    pub task: String,
    /// Custom task rows `[t, x, y, z, qx, qy, qz, qw]`.
    #[serde(default)]
    pub points: Option<Vec<[f64; 8]>>,
    #[serde(default)]
    pub law: Option<String>,
    /// One value or six.
    #[serde(default)]
    pub gamma: Option<GammaInput>,
    #[serde(default)]
    pub filter_cutoff_hz: Option<f64>,
    #[serde(default)]
    pub filter_enabled: Option<bool>,
    #[serde(default)]
    pub patience: Option<usize>,
    #[serde(default)]
    pub max_trials: Option<usize>,
    #[serde(default)]
    pub auto_approve: Option<AutoApprove>,
}

#[derive(Debug, Clone, serde::Deserialize, Serialize, PartialEq)]
#[serde(untagged)]
pub enum GammaInput {
    One(f64),
    Six(Vec<f64>),
}

impl GammaInput {
    fn gain(&self) -> Result<Gain> {
        let r = match self {
            GammaInput::One(v) => Gain::uniform(*v),
            GammaInput::Six(v) => Gain::from_slice(v),
        };
        r.map_err(|e| ConsoleError::BadRequest(e.to_string()))
    }
}

/// Settings an operator may change between trials.
#[derive(Debug, Clone, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SettingsPatch {
    pub law: Option<String>,
    pub gamma: Option<GammaInput>,
    pub filter_cutoff_hz: Option<f64>,
    pub filter_enabled: Option<bool>,
    pub patience: Option<usize>,
    pub max_trials: Option<usize>,
    /// `null` turns auto-approval off.
    #[serde(default, with = "double_option")]
    pub auto_approve: Option<Option<AutoApprove>>,
}

mod double_option {
    use serde::{Deserialize, Deserializer};
    pub fn deserialize<'de, T: Deserialize<'de>, D: Deserializer<'de>>(d: D) -> Result<Option<Option<T>>, D::Error> {
        Option::<T>::deserialize(d).map(Some)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Ready,
    Pending,
    Executing,
    Converged,
}

impl State {
    fn as_str(self) -> &'static str {
        match self {
            State::Ready => "ready",
            State::Pending => "pending_approval",
            State::Executing => "executing",
            State::Converged => "converged",
        }
    }
}

struct ServerSession {
    manifest: Manifest,
    learning: Session,
    pending: Option<(PlannedCommand, Preview)>,
    state: State,
}

#[derive(Debug, Clone, Serialize)]
pub struct SessionView {
    pub id: u64,
    pub state: String,
    pub task: String,
    pub robot: String,
    pub created_unix_s: f64,
    pub created_by: String,
    pub settings: SettingsSpec,
    pub changes: Vec<Change>,
    pub trials: Vec<TrialMeta>,
    pub rejected: Vec<Rejection>,
    pub best_trial: Option<usize>,
    pub best_e_norm: Option<f64>,
    pub stopped_because: Option<String>,
    pub next_trial: usize,
    pub samples: usize,
    pub sample_period_s: f64,
}

pub type TrialView = TrialMeta;

pub struct Console {
    robot: LoadedRobot,
    store: SessionStore,
    tokens: TokenStore,
    events: EventBus,
    control: Mutex<Option<Principal>>,
    sessions: Mutex<BTreeMap<u64, Arc<Mutex<ServerSession>>>>,
    hardware: Arc<Mutex<Hardware>>,
    busy: AtomicBool,
    estop: Arc<AtomicBool>,
    abort: Arc<AtomicBool>,
    status: Mutex<HardwareStatus>,
    exec: ExecOptions,
    rate_hz: f64,
    next_id: AtomicU64,
    threads: Mutex<Vec<std::thread::JoinHandle<()>>>,
    load_warnings: Vec<String>,
    /// Created on the first plot request and kept warm; `Err` says why not.
    renderer: Mutex<Option<std::result::Result<Arc<ilc_plot::Renderer>, String>>>,
}

fn settings_from(spec: &SettingsSpec) -> Result<SessionSettings> {
    let law = LawKind::parse(&spec.law)
        .ok_or_else(|| ConsoleError::BadRequest(format!("law must be `paper` or `secant`, not `{}`", spec.law)))?;
    let gain = Gain::new(spec.gamma).map_err(|e| ConsoleError::BadRequest(e.to_string()))?;
    Ok(SessionSettings {
        law,
        gain,
        filter: FilterSettings {
            enabled: spec.filter_enabled,
            order: spec.filter_order,
            cutoff_hz: spec.filter_cutoff_hz,
            padlen: spec.filter_padlen,
        },
        stop: StopRule {
            patience: spec.patience,
            max_trials: spec.max_trials,
            min_relative_improvement: 0.0,
        },
        max_gap_fraction: spec.max_gap_fraction,
    })
}

fn record_from(data: &TrialData) -> TrialRecord {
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
    TrialRecord {
        times_s: data.times_s.clone(),
        commanded: data.commanded.clone(),
        measured_joints: data.measured_joints.clone(),
        poses,
        mocap_frames: data.mocap_frames,
        invalid_mocap_frames: data.invalid_mocap_frames,
        outcome: match &data.aborted {
            None => TrialOutcome::Completed,
            Some(r) => TrialOutcome::Aborted {
                reason: r.clone(),
                samples: data.times_s.len(),
            },
        },
    }
}

fn pose_row(p: &Pose) -> [f64; 7] {
    let t = p.translation.vector;
    let q = p.rotation.coords;
    [t.x, t.y, t.z, q.x, q.y, q.z, q.w]
}

impl Console {
    /// Opens the data folder and restores every stored session by replaying its trials.
    pub fn new(options: ConsoleOptions, hardware: Hardware) -> std::result::Result<Arc<Console>, String> {
        let store = SessionStore::open(&options.data_dir).map_err(|e| e.to_string())?;
        let status = HardwareStatus {
            link: hardware.link.describe(),
            mocap: hardware.mocap.describe(),
            control_rate_hz: options.control_rate_hz,
            mocap_rate_hz: hardware.mocap.rate_hz(),
            pacing: format!("{:?}", hardware.pacing).to_lowercase(),
            ..HardwareStatus::default()
        };
        let mut console = Console {
            robot: options.robot,
            store,
            tokens: options.tokens,
            events: EventBus::new(4096),
            control: Mutex::new(None),
            sessions: Mutex::new(BTreeMap::new()),
            hardware: Arc::new(Mutex::new(hardware)),
            busy: AtomicBool::new(false),
            estop: Arc::new(AtomicBool::new(false)),
            abort: Arc::new(AtomicBool::new(false)),
            status: Mutex::new(status),
            exec: options.exec,
            rate_hz: options.control_rate_hz,
            next_id: AtomicU64::new(1),
            threads: Mutex::new(Vec::new()),
            load_warnings: Vec::new(),
            renderer: Mutex::new(None),
        };
        let (manifests, errors) = console.store.load_manifests::<Manifest>();
        console.load_warnings.extend(errors.iter().map(|e| e.to_string()));
        for (id, manifest) in manifests {
            match console.restore(manifest) {
                Ok(s) => {
                    lock(&console.sessions).insert(id, Arc::new(Mutex::new(s)));
                    console.next_id.fetch_max(id + 1, Ordering::SeqCst);
                }
                Err(e) => console.load_warnings.push(format!("session {id}: {e}")),
            }
        }
        Ok(Arc::new(console))
    }

    /// Problems found while loading stored sessions.
    pub fn load_warnings(&self) -> &[String] {
        &self.load_warnings
    }

    fn reference(&self, task: &TaskSpec) -> Result<Trajectory> {
        match task {
            TaskSpec::Builtin { name } => load_task(&self.robot, name, self.rate_hz)
                .map(|(t, _)| t)
                .map_err(ConsoleError::BadRequest),
            TaskSpec::Custom { points, .. } => custom_task(points, self.rate_hz).map_err(ConsoleError::BadRequest),
        }
    }

    fn restore(&self, manifest: Manifest) -> Result<ServerSession> {
        let reference = self.reference(&manifest.task)?;
        let mut learning = Session::new(self.robot.solver(), reference, settings_from(&manifest.initial)?)
            .map_err(|e| ConsoleError::Internal(e.to_string()))?;
        let mut spec = manifest.initial.clone();
        for meta in &manifest.trials {
            for c in manifest.changes.iter().filter(|c| c.before_trial == meta.trial) {
                apply_change(&mut spec, &mut learning, &c.field, &c.value)?;
            }
            let planned = learning.plan().map_err(|e| ConsoleError::Internal(e.to_string()))?;
            let data = self
                .store
                .load_trial(manifest.id, meta.trial)
                .map_err(|e| ConsoleError::Internal(e.to_string()))?;
            learning
                .complete(&planned, &record_from(&data), meta.forced)
                .map_err(|e| ConsoleError::Internal(e.to_string()))?;
        }
        let next = manifest.trials.len() + 1;
        for c in manifest.changes.iter().filter(|c| c.before_trial >= next) {
            apply_change(&mut spec, &mut learning, &c.field, &c.value)?;
        }
        let state = if learning.stopped().is_some() {
            State::Converged
        } else {
            State::Ready
        };
        Ok(ServerSession {
            manifest,
            learning,
            pending: None,
            state,
        })
    }

    // ----- authentication and control -----

    pub fn authenticate(&self, token: &str) -> Option<Principal> {
        self.tokens.authenticate(token)
    }

    pub fn events(&self) -> &EventBus {
        &self.events
    }

    fn require_operator(&self, p: &Principal) -> Result<()> {
        if p.role != Role::Operator {
            return Err(ConsoleError::Forbidden(
                "viewers are read-only; this needs an operator token".into(),
            ));
        }
        Ok(())
    }

    /// Operator actions need the control token-holder to be the caller.
    fn require_control(&self, p: &Principal) -> Result<()> {
        self.require_operator(p)?;
        match &*lock(&self.control) {
            Some(holder) if holder.name == p.name => Ok(()),
            Some(holder) => Err(ConsoleError::Conflict(format!(
                "{} holds control; take control first",
                holder.name
            ))),
            None => Err(ConsoleError::Conflict(
                "nobody holds control; take control first".into(),
            )),
        }
    }

    pub fn take_control(&self, p: &Principal) -> Result<()> {
        self.require_operator(p)?;
        let mut c = lock(&self.control);
        if let Some(holder) = &*c
            && holder.name != p.name
        {
            return Err(ConsoleError::Conflict(format!(
                "{} holds control; they must release it first",
                holder.name
            )));
        }
        *c = Some(p.clone());
        drop(c);
        self.events.publish(&Event::Control {
            holder: Some(p.name.clone()),
        });
        Ok(())
    }

    pub fn release_control(&self, p: &Principal) -> Result<()> {
        self.require_control(p)?;
        *lock(&self.control) = None;
        self.events.publish(&Event::Control { holder: None });
        Ok(())
    }

    pub fn control_holder(&self) -> Option<String> {
        lock(&self.control).as_ref().map(|p| p.name.clone())
    }

    // ----- emergency stop -----

    /// Stops any trial at once and latches until an operator resets it.
    /// Honoured from any authenticated caller.
    pub fn emergency_stop(&self, p: &Principal) {
        self.estop.store(true, Ordering::SeqCst);
        self.abort.store(true, Ordering::SeqCst);
        if !self.busy.load(Ordering::SeqCst)
            && let Ok(mut hw) = self.hardware.try_lock()
        {
            let _ = hw.link.hold();
        }
        self.events.publish(&Event::EmergencyStop {
            by: p.name.clone(),
            latched: true,
        });
    }

    pub fn reset_emergency_stop(&self, p: &Principal) -> Result<()> {
        self.require_control(p)?;
        if self.busy.load(Ordering::SeqCst) {
            return Err(ConsoleError::Conflict("a trial is still stopping".into()));
        }
        self.estop.store(false, Ordering::SeqCst);
        self.events.publish(&Event::EmergencyStop {
            by: p.name.clone(),
            latched: false,
        });
        Ok(())
    }

    pub fn estop_latched(&self) -> bool {
        self.estop.load(Ordering::SeqCst)
    }

    // ----- sessions -----

    fn entry(&self, id: u64) -> Result<Arc<Mutex<ServerSession>>> {
        lock(&self.sessions)
            .get(&id)
            .cloned()
            .ok_or_else(|| ConsoleError::NotFound(format!("no session {id}")))
    }

    fn view(s: &ServerSession) -> SessionView {
        let best = s.learning.best();
        SessionView {
            id: s.manifest.id,
            state: s.state.as_str().into(),
            task: s.manifest.task.name().into(),
            robot: s.manifest.robot.clone(),
            created_unix_s: s.manifest.created_unix_s,
            created_by: s.manifest.created_by.clone(),
            settings: s.manifest.current.clone(),
            changes: s.manifest.changes.clone(),
            trials: s.manifest.trials.clone(),
            rejected: s.manifest.rejected.clone(),
            best_trial: best.map(|b| b.0),
            best_e_norm: best.map(|b| b.1),
            stopped_because: s.learning.stopped().map(|r| r.as_str().into()),
            next_trial: s.manifest.trials.len() + 1,
            samples: s.learning.reference().len(),
            sample_period_s: s.learning.reference().sample_period_s,
        }
    }

    pub fn sessions(&self) -> Vec<SessionView> {
        let entries: Vec<_> = lock(&self.sessions).values().cloned().collect();
        entries.iter().map(|e| Self::view(&lock(e))).collect()
    }

    pub fn session(&self, id: u64) -> Result<SessionView> {
        let entry = self.entry(id)?;
        Ok(Self::view(&lock(&entry)))
    }

    pub fn create_session(&self, p: &Principal, req: CreateSession) -> Result<SessionView> {
        self.require_control(p)?;
        let task = match (req.task.as_str(), &req.points) {
            ("lemniscate" | "glass", None) => TaskSpec::Builtin { name: req.task.clone() },
            ("custom", Some(points)) => TaskSpec::Custom {
                name: "custom".into(),
                points: points.clone(),
            },
            ("custom", None) => return Err(ConsoleError::BadRequest("a custom task needs `points`".into())),
            (other, _) => {
                return Err(ConsoleError::BadRequest(format!(
                    "task must be `lemniscate`, `glass` or `custom`, not `{other}`"
                )));
            }
        };
        let law = req.law.clone().unwrap_or_else(|| "paper".into());
        let kind = LawKind::parse(&law)
            .ok_or_else(|| ConsoleError::BadRequest(format!("law must be `paper` or `secant`, not `{law}`")))?;
        let gain = match &req.gamma {
            Some(g) => g.gain()?,
            None => Gain::uniform(kind.default_gain()).expect("valid default"),
        };
        let defaults = FilterSettings::default();
        let spec = SettingsSpec {
            law,
            gamma: gain.values(),
            filter_enabled: req.filter_enabled.unwrap_or(true),
            filter_order: defaults.order,
            filter_cutoff_hz: req.filter_cutoff_hz.unwrap_or(defaults.cutoff_hz),
            filter_padlen: defaults.padlen,
            patience: req.patience.unwrap_or(3),
            max_trials: req.max_trials.unwrap_or(30),
            max_gap_fraction: 0.05,
            auto_approve: req.auto_approve,
        };
        validate_spec(&spec, self.rate_hz)?;
        let reference = self.reference(&task)?;
        let learning = Session::new(self.robot.solver(), reference, settings_from(&spec)?)
            .map_err(|e| ConsoleError::BadRequest(e.to_string()))?;
        let id = self.next_id.fetch_add(1, Ordering::SeqCst);
        let manifest = Manifest {
            id,
            created_unix_s: now_unix_s(),
            created_by: p.name.clone(),
            robot: self.robot.path.display().to_string(),
            task,
            initial: spec.clone(),
            current: spec,
            changes: Vec::new(),
            trials: Vec::new(),
            rejected: Vec::new(),
        };
        self.store
            .save_manifest(id, &manifest)
            .map_err(|e| ConsoleError::Internal(e.to_string()))?;
        let s = ServerSession {
            manifest,
            learning,
            pending: None,
            state: State::Ready,
        };
        let view = Self::view(&s);
        lock(&self.sessions).insert(id, Arc::new(Mutex::new(s)));
        self.events.publish(&Event::SessionState {
            session: id,
            state: "ready".into(),
            trial: 1,
        });
        Ok(view)
    }

    pub fn update_settings(&self, p: &Principal, id: u64, patch: SettingsPatch) -> Result<SessionView> {
        self.require_control(p)?;
        let entry = self.entry(id)?;
        let mut s = lock(&entry);
        if matches!(s.state, State::Executing | State::Pending) {
            return Err(ConsoleError::Conflict(format!(
                "settings change between trials; the session is {}",
                s.state.as_str()
            )));
        }
        let mut fields: Vec<(String, serde_json::Value)> = Vec::new();
        if let Some(l) = &patch.law {
            fields.push(("law".into(), serde_json::json!(l)));
        }
        if let Some(g) = &patch.gamma {
            fields.push(("gamma".into(), serde_json::json!(g.gain()?.values())));
        }
        if let Some(c) = patch.filter_cutoff_hz {
            fields.push(("filter_cutoff_hz".into(), serde_json::json!(c)));
        }
        if let Some(e) = patch.filter_enabled {
            fields.push(("filter_enabled".into(), serde_json::json!(e)));
        }
        if let Some(v) = patch.patience {
            fields.push(("patience".into(), serde_json::json!(v)));
        }
        if let Some(v) = patch.max_trials {
            fields.push(("max_trials".into(), serde_json::json!(v)));
        }
        if let Some(a) = &patch.auto_approve {
            fields.push(("auto_approve".into(), serde_json::json!(a)));
        }
        if fields.is_empty() {
            return Err(ConsoleError::BadRequest("nothing to change".into()));
        }
        // Validate everything on a copy first: a refused patch changes nothing.
        let mut spec = s.manifest.current.clone();
        for (f, v) in &fields {
            apply_to_spec(&mut spec, f, v)?;
        }
        validate_spec(&spec, self.rate_hz)?;
        let before_trial = s.manifest.trials.len() + 1;
        let at = now_unix_s();
        let ServerSession {
            manifest,
            learning,
            state,
            ..
        } = &mut *s;
        let mut current = manifest.current.clone();
        for (field, value) in fields {
            apply_change(&mut current, learning, &field, &value)?;
            manifest.changes.push(Change {
                before_trial,
                by: p.name.clone(),
                at_unix_s: at,
                field: field.clone(),
                value: value.clone(),
            });
            self.events.publish(&Event::SettingsChanged {
                session: id,
                by: p.name.clone(),
                field,
                value,
            });
        }
        manifest.current = current;
        if *state == State::Converged && learning.stopped().is_none() {
            *state = State::Ready;
        }
        self.store
            .save_manifest(id, manifest)
            .map_err(|e| ConsoleError::Internal(e.to_string()))?;
        Ok(Self::view(&s))
    }

    /// Runs the law and the IK for the next trial and holds the command for approval.
    pub fn plan(self: &Arc<Self>, p: &Principal, id: u64) -> Result<Preview> {
        self.require_control(p)?;
        let entry = self.entry(id)?;
        let mut s = lock(&entry);
        match s.state {
            State::Ready => {}
            State::Converged => {
                return Err(ConsoleError::Conflict(
                    "the session has converged; change its settings to continue".into(),
                ));
            }
            other => {
                return Err(ConsoleError::Conflict(format!(
                    "cannot plan while the session is {}",
                    other.as_str()
                )));
            }
        }
        let planned = s.learning.plan().map_err(|e| ConsoleError::BadRequest(e.to_string()))?;
        let previous = s.learning.command(planned.trial - 1).cloned();
        let preview = Preview::build(
            s.learning.ik().model(),
            &planned,
            &s.learning.reference().poses,
            s.learning.reference().sample_period_s,
            previous.as_ref(),
        );
        let auto = s.manifest.current.auto_approve.filter(|a| {
            preview.ik_failures.is_empty()
                && preview.peak_speed.iter().all(|&v| v <= a.max_speed_rad_s)
                && preview
                    .change_from_previous
                    .as_ref()
                    .is_some_and(|c| c.iter().all(|&v| v <= a.max_change_rad))
        });
        s.pending = Some((planned, preview.clone()));
        s.state = State::Pending;
        let trial = preview.trial;
        drop(s);
        self.events.publish(&Event::SessionState {
            session: id,
            state: State::Pending.as_str().into(),
            trial,
        });
        if auto.is_some() {
            let auto_principal = Principal {
                name: format!("auto ({})", p.name),
                role: Role::Operator,
            };
            self.start_trial(id, Some(trial), false, auto_principal)?;
        }
        Ok(preview)
    }

    pub fn pending(&self, id: u64) -> Result<Preview> {
        let entry = self.entry(id)?;
        let s = lock(&entry);
        s.pending
            .as_ref()
            .map(|(_, p)| p.clone())
            .ok_or_else(|| ConsoleError::NotFound(format!("session {id} has no command awaiting approval")))
    }

    pub fn reject(&self, p: &Principal, id: u64, reason: Option<String>) -> Result<SessionView> {
        self.require_control(p)?;
        let entry = self.entry(id)?;
        let mut s = lock(&entry);
        let Some((planned, _)) = s.pending.take() else {
            return Err(ConsoleError::Conflict("there is no command awaiting approval".into()));
        };
        s.manifest.rejected.push(Rejection {
            trial: planned.trial,
            by: p.name.clone(),
            at_unix_s: now_unix_s(),
            reason,
        });
        s.state = State::Ready;
        self.store
            .save_manifest(id, &s.manifest)
            .map_err(|e| ConsoleError::Internal(e.to_string()))?;
        self.events.publish(&Event::SessionState {
            session: id,
            state: "ready".into(),
            trial: planned.trial,
        });
        Ok(Self::view(&s))
    }

    /// Approves the pending command; the trial runs on its own thread.
    pub fn approve(
        self: &Arc<Self>,
        p: &Principal,
        id: u64,
        trial: Option<usize>,
        learn_despite_gaps: bool,
    ) -> Result<()> {
        self.require_control(p)?;
        self.start_trial(id, trial, learn_despite_gaps, p.clone())
    }

    fn start_trial(self: &Arc<Self>, id: u64, trial: Option<usize>, force: bool, by: Principal) -> Result<()> {
        if self.estop_latched() {
            return Err(ConsoleError::Conflict(
                "the emergency stop is latched; reset it first".into(),
            ));
        }
        let entry = self.entry(id)?;
        let mut s = lock(&entry);
        let Some((planned, _)) = &s.pending else {
            return Err(ConsoleError::Conflict(
                "there is no command awaiting approval; plan first".into(),
            ));
        };
        if let Some(t) = trial
            && t != planned.trial
        {
            return Err(ConsoleError::Conflict(format!(
                "the pending command is for trial {}, not {t}",
                planned.trial
            )));
        }
        if self.busy.swap(true, Ordering::SeqCst) {
            return Err(ConsoleError::Conflict("another trial is executing on the robot".into()));
        }
        let (planned, _) = s.pending.take().expect("checked");
        s.state = State::Executing;
        let reference = Arc::new(s.learning.reference().poses.clone());
        drop(s);
        self.abort.store(false, Ordering::SeqCst);
        self.events.publish(&Event::TrialStarted {
            session: id,
            trial: planned.trial,
            samples: planned.ik.samples.len(),
            approved_by: by.name.clone(),
        });
        self.events.publish(&Event::SessionState {
            session: id,
            state: "executing".into(),
            trial: planned.trial,
        });
        let console = self.clone();
        let handle = std::thread::Builder::new()
            .name(format!("trial-{id}-{}", planned.trial))
            .spawn(move || console.execute(id, entry, planned, reference, by, force))
            .map_err(|e| ConsoleError::Internal(e.to_string()))?;
        let mut threads = lock(&self.threads);
        threads.retain(|h| !h.is_finished());
        threads.push(handle);
        Ok(())
    }

    fn execute(
        &self,
        id: u64,
        entry: Arc<Mutex<ServerSession>>,
        planned: PlannedCommand,
        reference: Arc<Vec<Pose>>,
        by: Principal,
        force: bool,
    ) {
        let approved_at = now_unix_s();
        let start_unix_ns = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        let commands = planned.joints();
        let record = {
            let mut hw = lock(&self.hardware);
            let mut pacer = hw.pacer();
            let estop = self.estop.clone();
            let abort = self.abort.clone();
            let events = self.events.clone();
            let trial = planned.trial;
            let decimate = ((self.rate_hz / 30.0).round() as usize).max(1);
            let Hardware { link, mocap, .. } = &mut *hw;
            let record = run_trial_observed(
                link.as_mut(),
                mocap.as_mut(),
                &commands,
                &self.exec,
                pacer.as_mut(),
                &|| {
                    if estop.load(Ordering::SeqCst) {
                        Some("emergency stop".into())
                    } else if abort.load(Ordering::SeqCst) {
                        Some("aborted by the operator".into())
                    } else {
                        None
                    }
                },
                &mut |sample| {
                    if sample.index % decimate == 0 && events.subscribers() > 0 {
                        let r = &reference[sample.index.min(reference.len() - 1)];
                        events.publish(&Event::Sample {
                            session: id,
                            trial,
                            index: sample.index,
                            time_s: sample.time_s,
                            tool: sample
                                .latest_pose
                                .map(|p| [p.translation.x, p.translation.y, p.translation.z]),
                            reference: [r.translation.x, r.translation.y, r.translation.z],
                        });
                    }
                },
            );
            let jitter = jitter_summary(pacer.jitter_s(), 1.0 / self.rate_hz);
            let mut st = lock(&self.status);
            st.jitter_p50_ms = jitter.0;
            st.jitter_p99_ms = jitter.1;
            st.missed_periods += jitter.2;
            st.link_stats = hw.link.stats();
            st.last_mocap_frames = record.mocap_frames;
            st.last_mocap_invalid = record.invalid_mocap_frames;
            st.last_mocap_gap_fraction = record.poses.as_ref().map(|p| p.gap_fraction());
            st.last_link_error = match &record.outcome {
                TrialOutcome::Aborted { reason, .. } if reason.contains("link") => Some(reason.clone()),
                _ => st.last_link_error.clone(),
            };
            record
        };
        let mut s = lock(&entry);
        let outcome = self.finish_trial(
            id,
            &mut s,
            &planned,
            &record,
            &reference,
            &by,
            approved_at,
            start_unix_ns,
            force,
        );
        let state = s.state.as_str().to_string();
        drop(s);
        self.busy.store(false, Ordering::SeqCst);
        match outcome {
            Ok(meta) => self.events.publish(&Event::TrialCompleted {
                session: id,
                trial: meta.trial,
                outcome: meta.outcome.clone(),
                e_norm: meta.e_norm,
                learned_from: meta.learned_from,
            }),
            Err(e) => lock(&self.status).last_link_error = Some(format!("trial bookkeeping failed: {e}")),
        }
        self.events.publish(&Event::SessionState {
            session: id,
            state,
            trial: planned.trial + 1,
        });
    }

    #[allow(clippy::too_many_arguments)]
    fn finish_trial(
        &self,
        id: u64,
        s: &mut ServerSession,
        planned: &PlannedCommand,
        record: &TrialRecord,
        reference: &[Pose],
        by: &Principal,
        approved_at: f64,
        start_unix_ns: u64,
        force: bool,
    ) -> Result<TrialMeta> {
        let data = TrialData {
            trial: planned.trial,
            times_s: record.times_s.clone(),
            commanded: record.commanded.clone(),
            measured_joints: record.measured_joints.clone(),
            measured_poses: record.poses.as_ref().map(|p| p.poses.iter().map(pose_row).collect()),
            mocap_gap: record.poses.as_ref().map(|p| p.gap.clone()),
            mocap_frames: record.mocap_frames,
            invalid_mocap_frames: record.invalid_mocap_frames,
            aborted: match &record.outcome {
                TrialOutcome::Completed => None,
                TrialOutcome::Aborted { reason, .. } => Some(reason.clone()),
            },
        };
        // Data first: a crash after this keeps the trial's measurements.
        self.store
            .save_trial(id, &data)
            .map_err(|e| ConsoleError::Internal(e.to_string()))?;
        let summary = s
            .learning
            .complete(planned, record, force)
            .map_err(|e| ConsoleError::Internal(e.to_string()))?
            .clone();
        let n = record.times_s.len();
        let errors = record
            .poses
            .as_ref()
            .map(|p| ilc_core::ilc::tracking_errors(&reference[..n], &p.poses[..n]));
        let update = s.learning.last_update();
        let names: Vec<String> = s.learning.ik().model().joint_names().map(String::from).collect();
        let recording = TrialRecording {
            session_id: id,
            trial: planned.trial,
            start_unix_ns,
            times_s: &record.times_s,
            joint_names: &names,
            reference: &reference[..n],
            desired: &planned.desired[..n],
            measured: record.poses.as_ref().map(|p| &p.poses[..]),
            gap: record.poses.as_ref().map(|p| &p.gap[..]),
            commanded: &record.commanded,
            measured_joints: &record.measured_joints,
            errors: errors.as_deref(),
            filtered_errors: update.map(|u| &u.filtered[..]),
            metrics: summary.metrics,
            outcome: if record.completed() { "completed" } else { "aborted" },
        };
        write_trial_mcap(&self.store.trial_mcap(id, planned.trial), &recording)
            .map_err(|e| ConsoleError::Internal(format!("recording failed: {e}")))?;
        let meta = TrialMeta {
            trial: planned.trial,
            approved_by: by.name.clone(),
            approved_at_unix_s: approved_at,
            outcome: if record.completed() {
                "completed".into()
            } else {
                "aborted".into()
            },
            abort_reason: data.aborted.clone(),
            learned_from: summary.learned_from,
            forced: force,
            e_norm: summary.metrics.map(|m| m.e_norm),
            max_position_error_m: summary.metrics.map(|m| m.max_position_error_m),
            max_orientation_error_rad: summary.metrics.map(|m| m.max_orientation_error_rad),
            ik_seconds: summary.ik_seconds,
            ik_failures: summary.ik_failures,
            mocap_gap_fraction: summary.mocap_gap_fraction,
            samples: n,
        };
        s.manifest.trials.push(meta.clone());
        s.state = if s.learning.stopped().is_some() {
            State::Converged
        } else {
            State::Ready
        };
        self.store
            .save_manifest(id, &s.manifest)
            .map_err(|e| ConsoleError::Internal(e.to_string()))?;
        Ok(meta)
    }

    /// Stops the executing trial (robot holds, partial data kept) or drops a pending plan.
    pub fn abort(&self, p: &Principal, id: u64) -> Result<SessionView> {
        self.require_control(p)?;
        let entry = self.entry(id)?;
        let mut s = lock(&entry);
        match s.state {
            State::Executing => self.abort.store(true, Ordering::SeqCst),
            State::Pending => {
                if let Some((planned, _)) = s.pending.take() {
                    s.manifest.rejected.push(Rejection {
                        trial: planned.trial,
                        by: p.name.clone(),
                        at_unix_s: now_unix_s(),
                        reason: Some("aborted before execution".into()),
                    });
                }
                s.state = State::Ready;
                self.store
                    .save_manifest(id, &s.manifest)
                    .map_err(|e| ConsoleError::Internal(e.to_string()))?;
            }
            State::Ready | State::Converged => {}
        }
        Ok(Self::view(&s))
    }

    pub fn trials(&self, id: u64) -> Result<Vec<TrialView>> {
        let entry = self.entry(id)?;
        Ok(lock(&entry).manifest.trials.clone())
    }

    pub fn trial_data(&self, id: u64, trial: usize) -> Result<(TrialData, Vec<String>, Vec<Pose>)> {
        let entry = self.entry(id)?;
        let (exists, reference, names) = {
            let s = lock(&entry);
            (
                s.manifest.trials.iter().any(|t| t.trial == trial),
                s.learning.reference().poses.clone(),
                s.learning
                    .ik()
                    .model()
                    .joint_names()
                    .map(String::from)
                    .collect::<Vec<_>>(),
            )
        };
        if !exists {
            return Err(ConsoleError::NotFound(format!("session {id} has no trial {trial}")));
        }
        let data = self
            .store
            .load_trial(id, trial)
            .map_err(|e| ConsoleError::Internal(e.to_string()))?;
        Ok((data, names, reference))
    }

    pub fn trial_recording(&self, id: u64, trial: usize) -> Result<PathBuf> {
        let entry = self.entry(id)?;
        if !lock(&entry).manifest.trials.iter().any(|t| t.trial == trial) {
            return Err(ConsoleError::NotFound(format!("session {id} has no trial {trial}")));
        }
        Ok(self.store.trial_mcap(id, trial))
    }

    /// The warm plot renderer (created on first use).
    pub fn renderer(&self) -> Result<Arc<ilc_plot::Renderer>> {
        let mut r = lock(&self.renderer);
        if r.is_none() {
            *r = Some(ilc_plot::Renderer::new().map(Arc::new).map_err(|e| e.to_string()));
        }
        match r.as_ref().expect("just set") {
            Ok(renderer) => Ok(renderer.clone()),
            Err(e) => Err(ConsoleError::Unavailable(e.clone())),
        }
    }

    /// Recorded data for the session's plots: trial 1 against `trial` (by
    /// default the best trial, else the latest evaluated one).
    pub fn plot_data(&self, id: u64, trial: Option<usize>) -> Result<crate::plots::PlotData> {
        let entry = self.entry(id)?;
        let (meta, reference, period, best, names, limits) = {
            let s = lock(&entry);
            let model = s.learning.ik().model();
            (
                s.manifest.trials.clone(),
                s.learning.reference().poses.clone(),
                s.learning.reference().sample_period_s,
                s.learning.best().map(|b| b.0),
                model.joint_names().map(String::from).collect::<Vec<_>>(),
                model.joints().iter().map(|j| (j.lower, j.upper)).collect::<Vec<_>>(),
            )
        };
        if let Some(t) = trial
            && !meta.iter().any(|m| m.trial == t)
        {
            return Err(ConsoleError::NotFound(format!("session {id} has no trial {t}")));
        }
        let poses = |t: usize| -> Result<Option<(usize, Vec<Pose>)>> {
            let data = self
                .store
                .load_trial(id, t)
                .map_err(|e| ConsoleError::Internal(e.to_string()))?;
            Ok(data.measured_poses.map(|rows| {
                (
                    t,
                    rows.iter()
                        .map(|r| {
                            Pose::from_parts(
                                Translation3::new(r[0], r[1], r[2]),
                                UnitQuaternion::new_normalize(Quaternion::new(r[6], r[3], r[4], r[5])),
                            )
                        })
                        .collect(),
                )
            }))
        };
        let evaluated: Vec<usize> = meta.iter().filter(|m| m.e_norm.is_some()).map(|m| m.trial).collect();
        let shown = trial.or(best).or(evaluated.last().copied());
        let first = if meta.iter().any(|m| m.trial == 1) {
            poses(1)?
        } else {
            None
        };
        let latest = match shown {
            Some(t) => poses(t)?,
            None => None,
        };
        let command = match shown.or(meta.last().map(|m| m.trial)) {
            Some(t) => Some((
                t,
                self.store
                    .load_trial(id, t)
                    .map_err(|e| ConsoleError::Internal(e.to_string()))?
                    .commanded,
            )),
            None => None,
        };
        Ok(crate::plots::PlotData {
            sample_period_s: period,
            reference,
            first,
            latest,
            e_norms: meta.iter().filter_map(|m| m.e_norm.map(|e| (m.trial, e))).collect(),
            command,
            joint_names: names,
            limits,
        })
    }

    pub fn hardware_status(&self) -> HardwareStatus {
        lock(&self.status).clone()
    }

    pub fn trial_running(&self) -> bool {
        self.busy.load(Ordering::SeqCst)
    }

    pub fn robot(&self) -> &LoadedRobot {
        &self.robot
    }

    /// Stops any trial (robot holding) and waits for its bookkeeping.
    pub fn shutdown(&self) {
        self.abort.store(true, Ordering::SeqCst);
        let threads: Vec<_> = lock(&self.threads).drain(..).collect();
        for t in threads {
            let _ = t.join();
        }
        if let Ok(mut hw) = self.hardware.lock() {
            let _ = hw.link.hold();
        }
    }

    /// Waits until no trial is executing (for tests and shutdown).
    pub fn wait_idle(&self) {
        let threads: Vec<_> = lock(&self.threads).drain(..).collect();
        for t in threads {
            let _ = t.join();
        }
    }
}

fn validate_spec(spec: &SettingsSpec, rate_hz: f64) -> Result<()> {
    Gain::new(spec.gamma).map_err(|e| ConsoleError::BadRequest(e.to_string()))?;
    LawKind::parse(&spec.law)
        .ok_or_else(|| ConsoleError::BadRequest(format!("law must be `paper` or `secant`, not `{}`", spec.law)))?;
    if spec.filter_enabled {
        ZeroPhaseFilter::new(spec.filter_order, spec.filter_cutoff_hz, rate_hz, spec.filter_padlen)
            .map_err(|e| ConsoleError::BadRequest(e.to_string()))?;
    }
    if spec.max_trials == 0 || spec.max_trials > 1000 {
        return Err(ConsoleError::BadRequest(format!(
            "max_trials must be between 1 and 1000, got {}",
            spec.max_trials
        )));
    }
    if spec.patience == 0 {
        return Err(ConsoleError::BadRequest("patience must be at least 1".into()));
    }
    if let Some(a) = spec.auto_approve
        && !(a.max_change_rad > 0.0 && a.max_speed_rad_s > 0.0)
    {
        return Err(ConsoleError::BadRequest("auto_approve bounds must be > 0".into()));
    }
    Ok(())
}

fn apply_to_spec(spec: &mut SettingsSpec, field: &str, value: &serde_json::Value) -> Result<()> {
    let bad = || ConsoleError::BadRequest(format!("bad value for {field}: {value}"));
    match field {
        "law" => spec.law = value.as_str().ok_or_else(bad)?.to_string(),
        "gamma" => {
            let v: Vec<f64> = serde_json::from_value(value.clone()).map_err(|_| bad())?;
            spec.gamma = Gain::from_slice(&v)
                .map_err(|e| ConsoleError::BadRequest(e.to_string()))?
                .values();
        }
        "filter_cutoff_hz" => spec.filter_cutoff_hz = value.as_f64().ok_or_else(bad)?,
        "filter_enabled" => spec.filter_enabled = value.as_bool().ok_or_else(bad)?,
        "patience" => spec.patience = value.as_u64().ok_or_else(bad)? as usize,
        "max_trials" => spec.max_trials = value.as_u64().ok_or_else(bad)? as usize,
        "auto_approve" => spec.auto_approve = serde_json::from_value(value.clone()).map_err(|_| bad())?,
        other => return Err(ConsoleError::BadRequest(format!("unknown setting `{other}`"))),
    }
    Ok(())
}

/// Applies one recorded change to the spec and the live learner.
fn apply_change(spec: &mut SettingsSpec, learning: &mut Session, field: &str, value: &serde_json::Value) -> Result<()> {
    apply_to_spec(spec, field, value)?;
    let settings = settings_from(spec)?;
    match field {
        "law" => learning.set_law(settings.law),
        "gamma" => learning.set_gain(settings.gain),
        "filter_cutoff_hz" | "filter_enabled" => learning
            .set_filter(settings.filter)
            .map_err(|e| ConsoleError::BadRequest(e.to_string()))?,
        "patience" | "max_trials" => learning.set_stop_rule(settings.stop),
        _ => {}
    }
    Ok(())
}

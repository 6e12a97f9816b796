//! The operator console: a thin front over components that own their state
//! and import neither the front nor each other (the way Clarabel's `Solver`
//! calls `data`, `variables`, `residuals` and `kktsystem` in turn):
//!
//! - `access` (`crate::access::Access`): tokens, tickets, the control lease, the audit log;
//! - `sessions` (`crate::session::Sessions`): every session, its locks, its durable record;
//! - `control` (`crate::control::Control`): the control thread, the e-stop interlock, one trial at a time;
//! - `models` (`crate::calibration::Models`): calibrated models and the one new sessions use;
//! - `sweeps` (`crate::sweep::Sweeps`): the offline tuning job;
//! - `registration` (`crate::registration::Registration`): held poses for mocap registration;
//! - `renderer` (`crate::plots::Renderer`): the warm plot renderer.
//!
//! Each lives in its concept's room; this folder holds only the front and
//! what spans components (`export.rs`: a session's report and bundle,
//! gathered from several).
//!
//! Each component is a public field (`console.access`, `console.sessions`,
//! …): a caller that needs one component calls it there, and the front has
//! no method that only forwards. What spans components (approve → start a
//! trial → book it; check control, then change a session) is a short
//! function here that calls them in order. Shared infrastructure (the
//! journal and its writer, the event bus) is handed to each at start.

mod export;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use crate::access::{Access, AccessOptions, ControlChange, ControlLease, Principal, Role, TokenStore};
use crate::calibration::{MAX_CALIBRATION_SESSIONS, ModelView, Models, ModelsView};
use crate::config::{InputLimits, LoadedRobot};
use crate::control::{
    Control, ControlError, ExecOptions, Hardware, HardwareStatus, RealtimeRequest, StopRequest, TrialJob,
};
use crate::error::ConsoleError;
use crate::events::{Event, EventBus};
use crate::foxglove::{FEED_CAPACITY, LiveFeed};
use crate::ids::SessionId;
use crate::journal::{Entry, EntryKind, Journal, JournalWriter};
use crate::learning::PlanId;
use crate::plots::Renderer;
use crate::recording::{OpenRecording, SessionStore, open_file};
use crate::registration::{Registration, RegistrationView};
use crate::session::{
    AbortTarget, Comparison, CreateSession, Note, NoteRequest, Preview, SessionView, Sessions, SessionsOptions,
    SettingsPatch,
};
use crate::sweep::{SweepProgress, SweepRequest, SweepTwin, SweepView, Sweeps};

type Result<T> = std::result::Result<T, ConsoleError>;

/// Who approved a trial: an operator, or the session's auto-approval
/// (journalled as `auto (<operator>)`, the operator who planned it).
#[derive(Clone, Copy, PartialEq, Eq)]
enum ApprovedBy {
    Operator,
    AutoApproval,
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
    pub mocap_up_axis: crate::mocap::UpAxis,
    /// Pages that may open the WebSocket (`scheme://host[:port]`); empty:
    /// the console's own host.
    pub allowed_origins: Vec<String>,
    /// Audit rows older than this are deleted by the journal writer; `None`
    /// keeps them.
    pub audit_retention: Option<Duration>,
    /// Sign-ins' lifetime and the sign-on proxy's mapping.
    pub access: AccessOptions,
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
            allowed_origins: Vec::new(),
            audit_retention: Some(Duration::from_secs(90 * 86_400)),
            access: AccessOptions::default(),
        }
    }
}

pub struct Console {
    rate_hz: f64,
    events: EventBus,
    writer: JournalWriter,
    pub access: Access,
    pub sessions: Arc<Sessions>,
    pub control: Control,
    pub models: Models,
    pub sweeps: Sweeps,
    pub registration: Registration,
    pub renderer: Renderer,
    feed: LiveFeed,
}

impl Console {
    /// Opens the journal, starts the control thread and restores every
    /// stored session (see `sessions`).
    pub fn new(options: ConsoleOptions, hardware: Hardware) -> Result<Arc<Console>> {
        let storage = |what: &str, e: std::io::Error| ConsoleError::Storage(format!("{what}: {e}"));
        std::fs::create_dir_all(&options.data_dir)
            .map_err(|e| storage(&format!("cannot create {}", options.data_dir.display()), e))?;
        let store = SessionStore::open(&options.data_dir)?;
        let journal = Arc::new(Journal::open(&options.data_dir)?);
        let writer = JournalWriter::start(journal.clone(), options.audit_retention)
            .map_err(|e| storage("cannot start the journal writer", e))?;
        let events = EventBus::new(4096);
        let status = HardwareStatus::of(&hardware, options.control_rate_hz);
        let control = Control::start(hardware, options.exec, options.realtime, status)
            .map_err(|e| ConsoleError::Unavailable(format!("cannot start the control thread: {e}")))?;
        let models = Models::open(&options.data_dir, &options.robot, journal.clone())?;
        let feed = LiveFeed::new(FEED_CAPACITY, Some(&options.robot.display_urdf));
        let sessions = SessionsOptions {
            feed: feed.clone(),
            robot: options.robot,
            rate_hz: options.control_rate_hz,
            limits: options.limits,
            open_recording: options.open_recording,
        };
        let sessions = Sessions::open(sessions, store, journal.clone(), Arc::new(events.clone()), &|m| {
            models.model_for(m)
        })?;
        let lease = ControlLease::new(options.control_idle_takeover);
        let access = Access::new(
            options.tokens,
            lease,
            options.allowed_origins,
            writer.clone(),
            announce_control(events.clone()),
        )
        .with_accounts(&options.data_dir, options.access)?;
        access.remember_sign_ins(&journal)?;
        Ok(Arc::new(Console {
            rate_hz: options.control_rate_hz,
            access,
            sessions: Arc::new(sessions),
            control,
            models,
            sweeps: Sweeps::new(journal, announce_sweep(events.clone())),
            registration: Registration::new(options.mocap_up_axis),
            renderer: Renderer::default(),
            events,
            feed,
            writer,
        }))
    }

    pub fn events(&self) -> &EventBus {
        &self.events
    }

    /// What Foxglove clients are fed.
    pub fn live_feed(&self) -> &LiveFeed {
        &self.feed
    }

    // ----- access -----

    /// Audit entries not logged since start (over a caller's rate, or the
    /// journal's queue full), and other journal entries the full queue lost.
    pub fn journal_dropped(&self) -> (u64, u64) {
        (self.access.audit_dropped(), self.writer.dropped())
    }

    // ----- emergency stop -----

    /// Stops any trial at once and latches until an operator resets it.
    /// Honoured from any authenticated caller. Touches only atomics and
    /// channels: the control thread sends the hold within one period; never blocks.
    pub fn emergency_stop(&self, p: &Principal) {
        // Told and journalled once per latch (one atomic swap decides, so
        // two stops at once, as the browser sends them, count once):
        // pressing it again holds the robot again, but floods no one.
        if self.control.trip(StopRequest::EmergencyStop) {
            self.events.publish(Event::EmergencyStop {
                by: p.name.clone(),
                latched: true,
            });
            // Ahead of any queued audit rows; the answer does not wait for the fsync.
            self.writer.urgent(Entry::new(EntryKind::EmergencyStop, p.name.clone()));
        }
    }

    /// The reset is on disk before the latch opens, or it is refused (503):
    /// motion may follow it. Blocks: call it off the async workers.
    pub fn reset_emergency_stop(&self, p: &Principal) -> Result<()> {
        self.access.require(p)?;
        self.control.can_reset()?;
        let trips = self.control.trips();
        if !self.writer.durable(
            Entry::new(EntryKind::EmergencyStopReset, p.name.clone()),
            crate::journal::DURABLE_DEADLINE,
        ) {
            return Err(ConsoleError::Unavailable(
                "the reset could not be journalled; the e-stop stays latched".into(),
            ));
        }
        // A stop pressed while the reset was being written wins: the latch
        // stays, and the journal says so after the reset it already has.
        if let Err(e) = self.control.reset_unless_tripped_since(trips) {
            if matches!(e, ControlError::EstopLatched) {
                self.writer.urgent(
                    Entry::new(EntryKind::EmergencyStop, "console").detail(serde_json::json!({
                        "reason": "a stop arrived while the reset was being written; the reset did not take effect"
                    })),
                );
            }
            return Err(e.into());
        }
        self.events.publish(Event::EmergencyStop {
            by: p.name.clone(),
            latched: false,
        });
        Ok(())
    }

    // ----- sessions -----

    pub fn create_session(&self, p: &Principal, req: CreateSession) -> Result<SessionView> {
        self.access.require(p)?;
        self.sessions.create(&p.name, req, self.models.active())
    }

    pub fn update_settings(&self, p: &Principal, id: SessionId, patch: SettingsPatch) -> Result<SessionView> {
        self.access.require(p)?;
        self.sessions.update_settings(&p.name, id, patch)
    }

    pub fn add_note(&self, p: &Principal, id: SessionId, req: NoteRequest) -> Result<Note> {
        self.access.require_operator(p)?;
        self.sessions.add_note(&p.name, id, req)
    }

    /// Runs the law and the IK for the next trial and holds the command for
    /// approval; within the session's auto-approval bounds it starts at once.
    pub fn plan(&self, p: &Principal, id: SessionId) -> Result<Preview> {
        self.access.require(p)?;
        let planned = self.sessions.plan(id)?;
        if let Some(bounds) = planned.auto {
            let auto = Principal {
                name: format!("auto ({})", p.name),
                role: Role::Operator,
            };
            tracing::info!(
                session = %id,
                trial = planned.preview.trial,
                ?bounds,
                "auto-approved within bounds"
            );
            let plan_id = Some(&planned.preview.plan_id);
            match self.start_trial(id, plan_id, false, &auto, ApprovedBy::AutoApproval) {
                // Turned off meanwhile: the plan waits for an operator.
                Err(ConsoleError::AutoApprovalWithdrawn) => {}
                other => other?,
            }
        }
        Ok(planned.preview)
    }

    pub fn reject(&self, p: &Principal, id: SessionId, reason: Option<String>) -> Result<SessionView> {
        self.access.require(p)?;
        self.sessions.drop_plan(&p.name, id, reason)
    }

    /// Approves exactly the pending command named by `plan_id`; the trial
    /// runs on the control thread once the approval is durable.
    pub fn approve(
        &self,
        p: &Principal,
        id: SessionId,
        plan_id: Option<&PlanId>,
        learn_despite_gaps: bool,
    ) -> Result<()> {
        self.access.require(p)?;
        self.start_trial(id, plan_id, learn_despite_gaps, p, ApprovedBy::Operator)
    }

    /// Session, then robot, then session again: the approval made durable
    /// with the robot reserved, the job handed to the control thread, and
    /// its record booked by the session when the trial ends.
    fn start_trial(
        &self,
        id: SessionId,
        plan_id: Option<&PlanId>,
        learn_despite_gaps: bool,
        by: &Principal,
        how: ApprovedBy,
    ) -> Result<()> {
        self.control.check_accepting()?;
        let auto = how == ApprovedBy::AutoApproval;
        let (launch, token) = self
            .sessions
            .begin_trial(id, plan_id, (&by.name, auto), learn_despite_gaps, || {
                self.control.begin().map_err(ConsoleError::from)
            })?;
        let sessions = self.sessions.clone();
        let ctx = launch.ctx;
        let job = TrialJob {
            model: Some(Box::new(self.sessions.robot().model.clone())),
            commands: launch.commands,
            observer: launch.observer,
            stop_check: launch.stop_check,
            done: Box::new(move |record| {
                sessions.finish_trial(ctx, record);
                // Only now is the robot free for the next trial.
                drop(token);
            }),
        };
        if let Err(refused) = self.control.run(job) {
            let (e, job) = *refused;
            let e = ConsoleError::from(e);
            self.sessions.undo_start(launch.undo, &e);
            // The robot's token goes with the job, after the undo.
            drop(job);
            return Err(e);
        }
        Ok(())
    }

    /// Asks the running trial to stop (robot holds, partial data kept) or
    /// drops a pending plan. A plan approved while this runs is stopped.
    pub fn abort(&self, p: &Principal, id: SessionId) -> Result<SessionView> {
        self.access.require(p)?;
        match self.sessions.abort_target(id)? {
            AbortTarget::Nothing(view) => Ok(*view),
            AbortTarget::Executing => {
                let _ = self.control.trip(StopRequest::OperatorAbort);
                self.sessions.view(id)
            }
            AbortTarget::Pending => match self
                .sessions
                .drop_plan(&p.name, id, Some("aborted before execution".into()))
            {
                // Approved meanwhile: stop that trial, if it is still this session's.
                Err(ConsoleError::NothingPending(_)) => {
                    if matches!(self.sessions.abort_target(id)?, AbortTarget::Executing) {
                        let _ = self.control.trip(StopRequest::OperatorAbort);
                    }
                    self.sessions.view(id)
                }
                other => other,
            },
        }
    }

    /// Waits until no trial is running or being booked; false on timeout.
    pub fn wait_idle(&self) -> bool {
        self.control.wait_idle(Duration::from_secs(120))
    }

    // ----- reading sessions -----

    /// `ids` (2 to `MAX_COMPARED`, distinct; checked by the caller) side by side.
    pub fn compare(&self, ids: &[SessionId], target_e_norm: f64) -> Result<Comparison> {
        let views = ids
            .iter()
            .map(|&id| self.sessions.view(id))
            .collect::<Result<Vec<_>>>()?;
        Ok(Comparison::of(views, target_e_norm))
    }

    // ----- mocap registration -----

    /// Captures the robot's held pose (measured joints and mocap, averaged
    /// for half a second) between trials. Blocks for the capture: call it
    /// off the async runtime.
    pub fn capture_registration_pose(&self, p: &Principal) -> Result<RegistrationView> {
        self.access.require(p)?;
        if self.control.latched() {
            return Err(ControlError::EstopLatched.into());
        }
        if self.control.busy() {
            return Err(ControlError::RobotBusy.into());
        }
        self.registration.check_room()?;
        let pose = self
            .control
            .capture(&self.sessions.robot().model)
            .map_err(|e| ConsoleError::Registration(e.to_string()))?;
        Ok(self.registration.keep(pose)?)
    }

    pub fn clear_registration(&self, p: &Principal) -> Result<RegistrationView> {
        self.access.require(p)?;
        Ok(self.registration.clear())
    }

    // ----- models -----

    /// Makes `model` (or, with `None`, the robot config's own) the one new
    /// sessions use. Sessions already created keep theirs.
    pub fn set_active_model(&self, p: &Principal, model: Option<u32>) -> Result<ModelsView> {
        self.access.require(p)?;
        self.models.set_active(&p.name, model)
    }

    /// Calibrates the robot from the completed trials of `sessions` and
    /// keeps the result as a new model (not made active).
    pub fn calibrate_sessions(&self, p: &Principal, sessions: &[SessionId]) -> Result<ModelView> {
        self.access.require(p)?;
        if sessions.is_empty() || sessions.len() > MAX_CALIBRATION_SESSIONS {
            return Err(ConsoleError::invalid(
                "sessions",
                format!("name 1 to {MAX_CALIBRATION_SESSIONS} sessions"),
            ));
        }
        let paths = self.sessions.completed_recordings(sessions)?;
        let render = |fig: &ilc_plot::Figure| self.renderer.png(fig).map_err(|e| e.to_string());
        self.models.calibrate(&p.name, sessions, &paths, &render)
    }

    // ----- sweeps -----

    /// Starts a sweep on worker threads; refused while one runs.
    pub fn start_sweep(&self, p: &Principal, req: SweepRequest) -> Result<SweepView> {
        self.access.require(p)?;
        let twin = SweepTwin {
            plant: self.sessions.robot().clone(),
            model: self.models.existing(req.model)?,
            rate_hz: self.rate_hz,
        };
        self.sweeps.start(&p.name, req, twin)
    }

    /// Asks the running sweep to stop: sessions running finish, no new one starts.
    pub fn cancel_sweep(&self, p: &Principal) -> Result<SweepView> {
        self.access.require(p)?;
        self.sweeps.cancel()
    }

    // ----- shutdown -----

    /// Stops the robot first: any trial stops with a hold, its bookkeeping
    /// is waited for (up to `deadline`), a running sweep is cancelled and
    /// waited for (up to `deadline`), the control thread holds and ends,
    /// and the shutdown is journalled. New approvals are refused from the
    /// first instant.
    pub fn shutdown(&self, deadline: Duration) {
        let _ = self.control.trip(StopRequest::Shutdown);
        if !self.control.wait_idle(deadline) {
            tracing::error!("trial bookkeeping did not finish before the shutdown deadline");
        }
        if !self.sweeps.stop(deadline) {
            tracing::error!("the sweep did not stop before the shutdown deadline");
        }
        self.control.stop();
        // What was queued (the e-stop, control changes, audit rows) lands
        // before the shutdown's own entry.
        // Open connections are journalled as ended before the last flush.
        self.access.end_watches();
        if !self.writer.flush(deadline) {
            tracing::error!("the journal's queue did not drain before the shutdown deadline");
        }
        self.sessions.journal_now(&Entry::new(EntryKind::Shutdown, "console"));
    }
}

/// Control changes go out on the event bus, as every other change does.
fn announce_control(events: EventBus) -> crate::access::Announce {
    Box::new(move |c: ControlChange| {
        events.publish(Event::Control {
            holder: c.holder,
            taken_from: c.taken_from,
            reason: c.reason,
        })
    })
}

/// A sweep's progress goes out on the event bus.
fn announce_sweep(events: EventBus) -> crate::sweep::Announce {
    Arc::new(move |p: SweepProgress| {
        events.publish(Event::Sweep {
            id: p.id,
            state: p.state,
            done: p.done,
            total: p.total,
        })
    })
}

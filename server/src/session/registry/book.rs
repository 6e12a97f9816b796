//! A trial from the session's side: the durable approval and the live
//! recording before the first command leaves (`begin_trial`), and the
//! bookkeeping after the control thread hands the record back
//! (`finish_trial`): data file, learner, recording tail, manifest, journal.
//! Any failure on the way ends the trial `failed` with the reason instead
//! of wedging the session.

use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Arc, Mutex};

use super::entry::{LearnerView, Pending, SessionEntry};
use super::fanout::Sinks;
use super::replay::{pose_row, record_from};
use super::{Result, Sessions, lock};
use crate::control::{Fault, LiveSample, StopCause, StopRequest, TrialOutcome, TrialRecord, sample_queue};
use crate::error::ConsoleError;
use crate::foxglove::LiveTrial;
use crate::ids::SessionId;
use crate::journal::{Entry, EntryKind};
use crate::learning::PlanId;
use crate::recording::{
    LiveRecording, LogLevel, LogLine, RecordedRobot, RecordingHeader, RecordingTail, TrialData, settings_metadata,
};
use crate::session::SessionEvent;
use crate::session::{InFlight, Manifest, Note, Outcome, Phase, SessionState, TrialMeta};

/// Live samples the control thread may queue ahead of the fan-out: 68 s at
/// 120 Hz (the fan-out, at normal priority, only has to keep up on average).
const LIVE_QUEUE_SAMPLES: usize = 8192;

/// What the bookkeeping of one trial needs.
pub struct TrialContext {
    session: SessionId,
    entry: Arc<SessionEntry>,
    planned: Arc<Pending>,
    plan_id: PlanId,
    approved_by: String,
    approved_at_unix_s: f64,
    learn_despite_gaps: bool,
    /// Taken when the recording is closed.
    recording: Mutex<Option<Arc<LiveRecording>>>,
    /// The live samples' fan-out: joined before the recording is closed.
    fanout: Mutex<Option<std::thread::JoinHandle<()>>>,
    period_s: f64,
}

/// What puts a session back on approval when its trial never started.
pub struct StartUndo {
    session: SessionId,
    entry: Arc<SessionEntry>,
    pending: Arc<Pending>,
    plan_id: PlanId,
}

/// An approved trial, durable and recording, for the control thread.
pub struct Launch {
    pub ctx: TrialContext,
    pub commands: Vec<Vec<f64>>,
    /// Queues every sample for the fan-out (on the control thread).
    pub observer: Box<dyn FnMut(LiveSample<'_>) + Send>,
    /// Why the recording failed, if it did.
    pub stop_check: Box<dyn Fn() -> Option<String> + Send>,
    pub undo: StartUndo,
}

/// Who approved which plan, and when.
struct Approval<'a> {
    by: &'a str,
    plan_id: PlanId,
    at_unix_s: f64,
    learn_despite_gaps: bool,
}

impl Sessions {
    /// The session's side of an approval: exactly the pending plan named by
    /// `plan_id`, with the robot reserved by `reserve` (called under the
    /// session's lock, after the id is checked: a stale id changes nothing,
    /// not even the robot's availability). The approval is durable and the
    /// recording open before this returns; viewers are told the trial started.
    ///
    /// `auto`: the approval is the session's own auto-approval, checked
    /// again here, under the lock a settings change takes, so a plan made
    /// before auto-approval was turned off never starts by itself.
    pub fn begin_trial<T>(
        &self,
        id: SessionId,
        plan_id: Option<&PlanId>,
        approval: (&str, bool),
        learn_despite_gaps: bool,
        reserve: impl FnOnce() -> Result<T>,
    ) -> Result<(Launch, T)> {
        let (by, auto) = approval;
        let entry = self.entry(id)?;
        let _write = lock(&entry.write);
        let at_unix_s = crate::clock::unix_s_now();
        let (pending, plan_id, manifest, reserved) = {
            let mut core = lock(&entry.core);
            let (plan, plan_id) = core.phase.check_approval(id, plan_id)?;
            if auto
                && !core
                    .manifest
                    .current
                    .auto_approve
                    .is_some_and(|a| a.admits(&plan.preview))
            {
                return Err(ConsoleError::AutoApprovalWithdrawn);
            }
            let plan_id = plan_id.clone();
            let reserved = reserve()?;
            let trial = core.manifest.trials.len() + 1;
            let pending = core.phase.execute(trial)?;
            core.manifest.in_flight = Some(InFlight {
                trial: pending.planned.trial,
                plan_id: plan_id.clone(),
                approved_by: by.to_string(),
                approved_at_unix_s: at_unix_s,
                learn_despite_gaps,
            });
            (pending, plan_id, core.manifest.clone(), reserved)
        };
        let undo = StartUndo {
            session: id,
            entry: entry.clone(),
            pending: pending.clone(),
            plan_id: plan_id.clone(),
        };
        let approval = Approval {
            by,
            plan_id,
            at_unix_s,
            learn_despite_gaps,
        };
        match self.prepare(&entry, &pending, &manifest, approval) {
            Ok((ctx, commands, observer, stop_check)) => Ok((
                Launch {
                    ctx,
                    commands,
                    observer,
                    stop_check,
                    undo,
                },
                reserved,
            )),
            Err(e) => {
                self.undo_start_locked(undo, &e);
                Err(e)
            }
        }
    }

    /// The approval journalled, the recording started, the start published.
    #[allow(clippy::type_complexity)]
    fn prepare(
        &self,
        entry: &Arc<SessionEntry>,
        pending: &Arc<Pending>,
        manifest: &Manifest,
        approval: Approval<'_>,
    ) -> Result<(
        TrialContext,
        Vec<Vec<f64>>,
        Box<dyn FnMut(LiveSample<'_>) + Send>,
        Box<dyn Fn() -> Option<String> + Send>,
    )> {
        let id = manifest.id;
        let trial = pending.planned.trial;
        // Durable before the first command leaves: who, when, which plan, what it showed.
        let journal_entry = Entry::new(EntryKind::Approved, approval.by)
            .session(id)
            .trial(trial)
            .detail(serde_json::json!({
                "plan_id": approval.plan_id, "approved_at_unix_s": approval.at_unix_s,
                "learn_despite_gaps": approval.learn_despite_gaps, "preview": pending.preview.summary(),
            }));
        self.journal.commit(manifest, &journal_entry)?;
        self.journal
            .append(&Entry::new(EntryKind::TrialStarted, "console").session(id).trial(trial))?;
        let recording = Arc::new(self.start_recording(entry, pending, manifest, &approval)?);
        let (observer, fanout) = self.observer(entry, id, trial, recording.clone())?;
        let rec = recording.clone();
        let stop_check = Box::new(move || rec.failure());
        let ctx = TrialContext {
            session: id,
            entry: entry.clone(),
            planned: pending.clone(),
            plan_id: approval.plan_id,
            approved_by: approval.by.to_string(),
            approved_at_unix_s: approval.at_unix_s,
            learn_despite_gaps: approval.learn_despite_gaps,
            recording: Mutex::new(Some(recording)),
            fanout: Mutex::new(Some(fanout)),
            period_s: 1.0 / self.rate_hz,
        };
        // Published before the hand-off: once the control thread has the job,
        // its samples and its end are published from there, and a viewer must
        // hear of the start first.
        self.events.announce(SessionEvent::TrialStarted {
            session: id,
            trial,
            samples: pending.planned.ik.samples.len(),
            approved_by: ctx.approved_by.clone(),
        });
        self.events.announce(SessionEvent::SessionState {
            session: id,
            state: SessionState::Executing,
            trial,
        });
        Ok((ctx, pending.planned.joints(), observer, stop_check))
    }

    fn start_recording(
        &self,
        entry: &SessionEntry,
        pending: &Pending,
        manifest: &Manifest,
        approval: &Approval<'_>,
    ) -> Result<LiveRecording> {
        let (id, trial) = (manifest.id, pending.planned.trial);
        let spec = &manifest.current;
        let mut metadata = BTreeMap::new();
        metadata.insert("session".into(), id.to_string());
        metadata.insert("trial".into(), trial.to_string());
        metadata.insert("approved_by".into(), approval.by.to_string());
        metadata.insert("plan_id".into(), approval.plan_id.to_string());
        metadata.insert("settings".into(), serde_json::to_string(spec).unwrap_or_default());
        let mut settings = settings_metadata(&serde_json::to_value(spec).unwrap_or_default());
        settings.insert("operator".into(), approval.by.to_string());
        settings.insert("plan_id".into(), approval.plan_id.to_string());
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
        let dir = self.store.session_dir(id);
        std::fs::create_dir_all(&dir)
            .map_err(|e| ConsoleError::Storage(format!("cannot create {}: {e}", dir.display())))?;
        LiveRecording::start(&self.store.trial_mcap(id, trial), header, self.open_recording.clone())
            .map_err(|e| ConsoleError::Storage(format!("recording not started: {e}")))
    }

    /// What the control thread calls per sample: a push into a queue that a
    /// fan-out thread (started here) delivers to the recording and viewers.
    #[allow(clippy::type_complexity)]
    fn observer(
        &self,
        entry: &SessionEntry,
        session: SessionId,
        trial: usize,
        recording: Arc<LiveRecording>,
    ) -> Result<(Box<dyn FnMut(LiveSample<'_>) + Send>, std::thread::JoinHandle<()>)> {
        let (mut queue, consumer) = sample_queue(self.robot.model.dof(), LIVE_QUEUE_SAMPLES);
        let live = LiveTrial {
            feed: self.feed.clone(),
            header: recording.header(),
        };
        let sinks = Sinks {
            recording,
            live,
            events: self.events.clone(),
            reference: entry.reference.clone(),
            decimate: ((self.rate_hz / 30.0).round() as usize).max(1),
            session,
            trial,
        };
        let fanout = super::fanout::spawn(consumer, sinks)
            .map_err(|e| ConsoleError::Unavailable(format!("cannot start the live fan-out: {e}")))?;
        Ok((
            Box::new(move |sample: LiveSample<'_>| {
                queue.push(&sample);
            }),
            fanout,
        ))
    }

    /// Nothing moved: back to awaiting approval, in memory and on disk
    /// (the approval was stored; a restart must not book a trial that
    /// never ran).
    pub fn undo_start(&self, undo: StartUndo, why: &ConsoleError) {
        let entry = undo.entry.clone();
        let _write = lock(&entry.write);
        self.undo_start_locked(undo, why);
    }

    /// [`Sessions::undo_start`] with the session's `write` lock held.
    fn undo_start_locked(&self, undo: StartUndo, why: &ConsoleError) {
        let (state, trial, manifest) = {
            let mut core = lock(&undo.entry.core);
            core.manifest.in_flight = None;
            let trial = undo.pending.planned.trial;
            core.phase = Phase::AwaitingApproval {
                plan: undo.pending,
                plan_id: undo.plan_id,
            };
            (core.phase.state(), trial, core.manifest.clone())
        };
        tracing::error!(session = %undo.session, trial, error = %why, "trial not started");
        let entry = Entry::new(EntryKind::TrialNotStarted, "console")
            .session(undo.session)
            .trial(trial)
            .detail(serde_json::json!({"reason": why.to_string()}));
        if let Err(e) = self.journal.commit(&manifest, &entry) {
            tracing::error!(error = %e, "the trial that did not start was not journalled");
        }
        // Viewers may have been told it started.
        self.events.announce(SessionEvent::SessionState {
            session: undo.session,
            state,
            trial,
        });
    }

    /// Books a finished trial (on the control thread's hand-off thread).
    pub fn finish_trial(&self, ctx: TrialContext, record: TrialRecord) {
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
            tracing::error!(session = %ctx.session, trial = ctx.planned.planned.trial, %reason, "trial bookkeeping failed");
            let fallback = catch_unwind(AssertUnwindSafe(|| self.book_failure(&ctx, &record, reason)));
            if fallback.is_err() {
                tracing::error!(session = %ctx.session, "booking the failed trial panicked too");
            }
        }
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
        let (summary, update, learned) = {
            let mut learning = lock(&ctx.entry.learner);
            let summary = learning
                .complete(planned, for_learner, ctx.learn_despite_gaps)
                .map_err(|e| ConsoleError::Internal(e.to_string()))?
                .clone();
            (summary, learning.last_update().cloned(), LearnerView::of(&learning))
        };
        let mut tail = RecordingTail::of_trial(
            record,
            &ctx.entry.reference.poses,
            ctx.period_s,
            update.map(|u| u.filtered),
            summary.metrics,
            outcome.as_str(),
        );
        // An e-stop's log line is an error, unless a fault is what it says.
        let estop = fault.is_none()
            && matches!(
                record.outcome,
                TrialOutcome::Aborted {
                    cause: StopCause::Requested(StopRequest::EmergencyStop),
                    ..
                }
            );
        tail.logs = ctx.logs(data.aborted.as_deref().map(|reason| (reason, estop)));
        let recording_error = ctx.finish_recording(tail);
        let meta = TrialMeta {
            trial: planned.trial,
            approved_by: ctx.approved_by.clone(),
            approved_at_unix_s: ctx.approved_at_unix_s,
            plan_id: Some(ctx.plan_id.clone()),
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
            samples: record.times_s.len(),
            recording_error,
        };
        self.commit_trial_end(ctx, meta, learned)
    }

    /// Stores the trial's end and moves the session on.
    fn commit_trial_end(&self, ctx: &TrialContext, meta: TrialMeta, learned: LearnerView) -> Result<()> {
        let id = ctx.session;
        let _write = lock(&ctx.entry.write);
        let (manifest, state) = {
            let mut core = lock(&ctx.entry.core);
            if !core.manifest.trials.iter().any(|t| t.trial == meta.trial) {
                core.manifest.trials.push(meta.clone());
            }
            core.manifest.in_flight = None;
            core.learned = learned;
            core.phase.trial_ended(learned.stopped);
            (core.manifest.clone(), core.phase.state())
        };
        let entry = Entry::new(EntryKind::TrialEnded, "console")
            .session(id)
            .trial(meta.trial)
            .detail(serde_json::json!({
                "outcome": meta.outcome, "reason": meta.abort_reason, "samples": meta.samples,
                "e_norm": meta.e_norm, "learned_from": meta.learned_from,
            }));
        let stored = self.journal.commit(&manifest, &entry);
        self.events.announce(SessionEvent::TrialCompleted {
            session: id,
            trial: meta.trial,
            outcome: meta.outcome,
            e_norm: meta.e_norm,
            learned_from: meta.learned_from,
        });
        self.events.announce(SessionEvent::SessionState {
            session: id,
            state,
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
            let mut learning = lock(&ctx.entry.learner);
            if learning.trials().len() < planned.trial {
                let failed = TrialRecord::failed(Fault::Recorded(reason.clone()));
                if let Err(e) = learning.complete(planned, &failed, false) {
                    tracing::error!(error = %e, "the learner refused the failed trial");
                }
            }
            LearnerView::of(&learning)
        };
        let meta = TrialMeta {
            trial: planned.trial,
            approved_by: ctx.approved_by.clone(),
            approved_at_unix_s: ctx.approved_at_unix_s,
            plan_id: Some(ctx.plan_id.clone()),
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
}

impl TrialContext {
    fn recording_failure(&self) -> Option<String> {
        lock(&self.recording).as_ref().and_then(|r| r.failure())
    }

    /// Closes the recording; the error, if any, is kept with the trial. The
    /// control thread dropped its handles before the bookkeeping started, so
    /// this is the last one.
    fn finish_recording(&self, tail: RecordingTail) -> Option<String> {
        // The fan-out holds a handle until it delivered the last sample.
        if let Some(fanout) = lock(&self.fanout).take()
            && fanout.join().is_err()
        {
            tracing::error!(session = %self.session, "the live fan-out panicked");
        }
        let rec = lock(&self.recording).take()?;
        match Arc::try_unwrap(rec) {
            Ok(r) => r.finish(tail).err().map(|e| e.to_string()),
            Err(_) => Some("the recording is still in use; it is closed when released".into()),
        }
    }

    /// What the trial's recording logs: its approval, the notes written
    /// since the previous trial ended or about this trial, and why it
    /// stopped early (`stopped`: the reason, and whether it was the e-stop).
    fn logs(&self, stopped: Option<(&str, bool)>) -> Vec<LogLine> {
        let trial = self.planned.planned.trial;
        let (notes, since) = {
            let core = lock(&self.entry.core);
            // The previous trial's end: notes since then go into this recording.
            let since = core
                .manifest
                .trials
                .iter()
                .rfind(|t| t.trial < trial)
                .map_or(0.0, |t| t.approved_at_unix_s + t.samples as f64 * self.period_s);
            (core.manifest.notes.clone(), since)
        };
        trial_logs(self, trial, &notes, since, stopped)
    }
}

fn trial_logs(
    ctx: &TrialContext,
    trial: usize,
    notes: &[Note],
    since: f64,
    stopped: Option<(&str, bool)>,
) -> Vec<LogLine> {
    let ns = |unix_s: f64| (unix_s.max(0.0) * 1e9) as u64;
    let now = crate::clock::unix_s_now();
    let mut logs = vec![LogLine {
        unix_ns: ns(ctx.approved_at_unix_s),
        level: LogLevel::Info,
        name: "approval".into(),
        message: format!("trial {trial} approved by {} (plan {})", ctx.approved_by, ctx.plan_id),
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
    if let Some((reason, estop)) = stopped {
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

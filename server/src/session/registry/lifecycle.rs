//! A session's side of what operators do: create it, change its settings,
//! plan the next trial, reject or abort a plan, and note things. Each
//! mutation is committed to the journal under the session's `write` lock
//! before memory and viewers see it.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Arc, Mutex};

use super::entry::{LearnerView, Pending, SessionCore, SessionEntry};
use super::{Result, Sessions, lock};
use crate::config::LoadedRobot;
use crate::error::ConsoleError;
use crate::ids::SessionId;
use crate::journal::{Entry, EntryKind};
use crate::learning::Learner;
use crate::session::SessionEvent;
use crate::session::{
    AutoApprove, Change, CreateSession, MAX_NOTES, Manifest, Note, NoteRequest, Phase, Preview, Rejection,
    SessionState, SessionView, SettingsPatch, TaskName, TaskSpec, changed, check_points, note_text, settings_from,
    spec_for, validate_spec,
};

/// A plan held for approval, and the auto-approval bounds it stays within.
pub struct Planned {
    pub preview: Preview,
    pub auto: Option<AutoApprove>,
}

/// What an abort acts on.
pub enum AbortTarget {
    /// Nothing pending or running: the session as it is.
    Nothing(Box<SessionView>),
    /// A trial runs: the robot is to be stopped.
    Executing,
    /// A plan awaits approval: it is to be dropped.
    Pending,
}

impl Sessions {
    pub fn create(&self, by: &str, req: CreateSession, model: (Option<u32>, Arc<LoadedRobot>)) -> Result<SessionView> {
        let task = self.task_of(&req)?;
        let spec = spec_for(&req)?;
        let reference = self.reference(&task)?;
        validate_spec(&spec, self.rate_hz, reference.len())?;
        let (model_id, model) = model;
        let learning = Learner::new(model.solver(), reference.clone(), settings_from(&spec))
            .map_err(|e| ConsoleError::PlanRefused(e.to_string()))?;
        let created = crate::clock::unix_s_now();
        let taken = |id: SessionId| self.store.session_dir(id).exists();
        let manifest = self.journal.create_session(created, by, &taken, |id| Manifest {
            id,
            created_unix_s: created,
            created_by: by.to_string(),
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
            model,
        });
        let v = entry.view();
        lock(&self.registry).insert(id, entry);
        self.events.announce(SessionEvent::SessionState {
            session: id,
            state: SessionState::Ready,
            trial: 1,
        });
        Ok(v)
    }

    /// The task a create request names, its points checked against the bounds.
    fn task_of(&self, req: &CreateSession) -> Result<TaskSpec> {
        match (req.task, &req.points) {
            (TaskName::Lemniscate | TaskName::Glass, None) => Ok(TaskSpec::Builtin {
                name: req.task.as_str().into(),
            }),
            (TaskName::Custom, Some(points)) => {
                check_points(&self.limits, points)?;
                Ok(TaskSpec::Custom {
                    name: "custom".into(),
                    points: points.clone(),
                })
            }
            (TaskName::Custom, None) => Err(ConsoleError::invalid("points", "a custom task needs `points`")),
            (builtin, Some(_)) => Err(ConsoleError::invalid(
                "points",
                format!(
                    "only a custom task takes `points`; `{}` comes from the robot config",
                    builtin.as_str()
                ),
            )),
        }
    }

    pub fn update_settings(&self, by: &str, id: SessionId, patch: SettingsPatch) -> Result<SessionView> {
        let entry = self.entry(id)?;
        let changes = patch.changes()?;
        let _write = lock(&entry.write);
        let before = {
            let core = lock(&entry.core);
            core.phase.check_settings_change()?;
            core.manifest.clone()
        };
        // The new settings, made once and checked whole: a refused patch
        // changes nothing.
        let spec = changed(&before.current, &changes);
        validate_spec(&spec, self.rate_hz, entry.reference.len())?;
        let before_trial = before.trials.len() + 1;
        let at = crate::clock::unix_s_now();
        let mut manifest = before.clone();
        manifest.current = spec;
        manifest.changes.extend(changes.iter().map(|c| Change {
            before_trial,
            by: by.to_string(),
            at_unix_s: at,
            change: c.clone(),
        }));
        let applied = {
            let mut learning = lock(&entry.learner);
            let applied = changes
                .iter()
                .try_for_each(|c| c.retune(&manifest.current, &mut learning));
            applied.map(|()| LearnerView::of(&learning))
        };
        let learned = match applied {
            Ok(learned) => learned,
            Err(e) => {
                // A change the learner refused after others took: undo them all.
                self.rebuild_learner(&entry, &before)?;
                return Err(e);
            }
        };
        let journal_entry = Entry::new(EntryKind::SettingsChanged, by)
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
            core.view(&entry.reference)
        };
        for c in changes {
            self.events.announce(SessionEvent::SettingsChanged {
                session: id,
                by: by.to_string(),
                field: c.field().into(),
                value: c.value(),
            });
        }
        Ok(v)
    }

    /// Runs the law and the IK for the next trial and holds the command for
    /// approval. Slow: call it off the async runtime.
    pub fn plan(&self, id: SessionId) -> Result<Planned> {
        let entry = self.entry(id)?;
        lock(&entry.core).phase.begin_planning()?;
        let (planned, preview) = match plan_next(&entry) {
            Ok(p) => p,
            Err(e) => {
                lock(&entry.core).phase.planning_failed();
                return Err(e);
            }
        };
        let auto = {
            let mut core = lock(&entry.core);
            let auto = core.manifest.current.auto_approve.filter(|a| a.admits(&preview));
            let plan_id = preview.plan_id.clone();
            let pending = Pending {
                planned,
                preview: preview.clone(),
            };
            core.phase.planned(Arc::new(pending), plan_id);
            auto
        };
        self.events.announce(SessionEvent::SessionState {
            session: id,
            state: SessionState::PendingApproval,
            trial: preview.trial,
        });
        Ok(Planned { preview, auto })
    }

    pub fn pending(&self, id: SessionId) -> Result<Preview> {
        let entry = self.entry(id)?;
        let core = lock(&entry.core);
        core.phase
            .pending()
            .map(|(p, _)| p.preview.clone())
            .ok_or(ConsoleError::NothingPending(id))
    }

    /// Drops the pending plan, recording who and why.
    pub fn drop_plan(&self, by: &str, id: SessionId, reason: Option<String>) -> Result<SessionView> {
        let entry = self.entry(id)?;
        let _write = lock(&entry.write);
        let (manifest, trial, plan_id) = {
            let mut core = lock(&entry.core);
            let (plan, plan_id) = core.phase.drop_pending(id)?;
            let trial = plan.planned.trial;
            core.manifest.rejected.push(Rejection {
                trial,
                plan_id: Some(plan_id.clone()),
                by: by.to_string(),
                at_unix_s: crate::clock::unix_s_now(),
                reason: reason.clone(),
            });
            (core.manifest.clone(), trial, plan_id)
        };
        let journal_entry = Entry::new(EntryKind::Rejected, by)
            .session(id)
            .trial(trial)
            .detail(serde_json::json!({"plan_id": plan_id, "reason": reason}));
        self.journal.commit(&manifest, &journal_entry)?;
        self.events.announce(SessionEvent::SessionState {
            session: id,
            state: SessionState::Ready,
            trial,
        });
        Ok(entry.view())
    }

    /// What an abort of session `id` acts on now.
    pub fn abort_target(&self, id: SessionId) -> Result<AbortTarget> {
        let entry = self.entry(id)?;
        let core = lock(&entry.core);
        Ok(if core.phase.is_executing() {
            AbortTarget::Executing
        } else if core.phase.pending().is_some() {
            AbortTarget::Pending
        } else {
            AbortTarget::Nothing(Box::new(core.view(&entry.reference)))
        })
    }

    /// Adds a note; any phase, a trial running included.
    pub fn add_note(&self, by: &str, id: SessionId, req: NoteRequest) -> Result<Note> {
        let text = note_text(&req.text)?;
        let entry = self.entry(id)?;
        let _write = lock(&entry.write);
        let mut manifest = lock(&entry.core).manifest.clone();
        if let Some(t) = req.trial
            && !manifest.trials.iter().any(|m| m.trial == t)
        {
            return Err(ConsoleError::NoTrial { session: id, trial: t });
        }
        if manifest.notes.len() >= MAX_NOTES {
            return Err(ConsoleError::invalid(
                "text",
                format!("a session keeps at most {MAX_NOTES} notes"),
            ));
        }
        let note = Note {
            at_unix_s: crate::clock::unix_s_now(),
            by: by.to_string(),
            trial: req.trial,
            text,
        };
        manifest.notes.push(note.clone());
        let journal_entry = Entry::new(EntryKind::NoteAdded, by)
            .session(id)
            .detail(serde_json::to_value(&note).expect("serialises"));
        self.journal.commit(&manifest, &journal_entry)?;
        lock(&entry.core).manifest.notes = manifest.notes;
        self.events.announce(SessionEvent::NoteAdded {
            session: id,
            trial: note.trial,
            by: note.by.clone(),
            text: note.text.clone(),
        });
        Ok(note)
    }
}

/// The law and the IK for the next trial, with only the learner locked; a
/// panic in them is an error, never a wedged session.
fn plan_next(entry: &SessionEntry) -> Result<(crate::learning::PlannedCommand, Preview)> {
    let mut learning = lock(&entry.learner);
    catch_unwind(AssertUnwindSafe(|| {
        let planned = learning.plan().map_err(|e| ConsoleError::PlanRefused(e.to_string()))?;
        let previous = learning.command(planned.trial - 1).cloned();
        let convergence = crate::session::ConvergenceView::of(&learning.convergence());
        let preview = Preview::build(
            learning.ik().model(),
            &planned,
            &entry.reference.poses,
            entry.reference.sample_period_s,
            previous.as_ref(),
            convergence,
        );
        Ok((planned, preview))
    }))
    .unwrap_or_else(|_| Err(ConsoleError::Internal("planning panicked".into())))
}

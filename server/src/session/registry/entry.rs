//! One live session as the registry holds it, and the view of it.

use std::sync::{Arc, Mutex};

use ilc_core::ilc::StopReason;
use ilc_core::tasks::Trajectory;

use crate::config::LoadedRobot;
use crate::learning::{Learner, PlannedCommand};
use crate::session::{ExecutingTrial, Manifest, Phase, Preview, SessionState, SessionView};

/// A plan awaiting approval.
pub struct Pending {
    pub planned: PlannedCommand,
    pub preview: Preview,
}

/// What the learner knows that views show, cached so views never lock it.
#[derive(Debug, Clone, Copy, Default)]
pub struct LearnerView {
    pub best: Option<(usize, f64)>,
    pub stopped: Option<StopReason>,
}

impl LearnerView {
    pub fn of(learning: &Learner) -> LearnerView {
        LearnerView {
            best: learning.best(),
            stopped: learning.stopped(),
        }
    }
}

/// A session's record and phase: plain data, locked only to copy or change.
pub struct SessionCore {
    pub manifest: Manifest,
    pub phase: Phase<Pending>,
    pub learned: LearnerView,
}

impl SessionCore {
    pub fn view(&self, reference: &Trajectory) -> SessionView {
        SessionView {
            state: self.phase.state(),
            best_trial: self.learned.best.map(|b| b.0),
            best_e_norm: self.learned.best.map(|b| b.1),
            stopped_because: self
                .phase
                .converged()
                .or(self.learned.stopped)
                .map(|r| r.as_str().into()),
            samples: reference.len(),
            sample_period_s: reference.sample_period_s,
            pending_plan_id: self.phase.pending().map(|(_, id)| id.clone()),
            executing: self.phase.executing().map(|(trial, id)| ExecutingTrial {
                trial,
                plan_id: id.clone(),
            }),
            ..SessionView::stored(&self.manifest, self.phase.state())
        }
    }
}

/// Locks, and why none is slow for a handler:
/// - `core` guards plain data; it is held only to copy or change it;
/// - `learner` is held while the law, the IK or a replay runs, on blocking
///   threads only; handlers that read never take it;
/// - `write` serialises a mutation with its journal commit (which fsyncs),
///   so commits land in order; readers never take it.
pub struct SessionEntry {
    pub write: Mutex<()>,
    pub core: Mutex<SessionCore>,
    pub learner: Mutex<Learner>,
    pub reference: Arc<Trajectory>,
    /// The model the session's IK uses (the one it was created with).
    pub model: Arc<LoadedRobot>,
}

impl SessionEntry {
    pub fn view(&self) -> SessionView {
        super::lock(&self.core).view(&self.reference)
    }
}

/// A stored session loaded for reading only: its manifest, nothing built
/// from it (a task beyond the bounds is never resampled).
pub struct ReadOnlySession {
    pub manifest: Manifest,
    pub note: String,
}

impl ReadOnlySession {
    pub fn view(&self) -> SessionView {
        SessionView {
            read_only: Some(self.note.clone()),
            ..SessionView::stored(&self.manifest, SessionState::ReadOnly)
        }
    }
}

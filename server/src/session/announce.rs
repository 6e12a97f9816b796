//! What a session tells its viewers (state changes, trials started and
//! ended, live samples, settings, notes), and the one call it tells them
//! through. The console hands the session room its event bus as an
//! [`Announcer`]; the session room does not know the bus.

use serde::Serialize;

use super::{Outcome, SessionState};
use crate::ids::SessionId;

#[derive(Debug, Clone, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum SessionEvent {
    SessionState {
        session: SessionId,
        state: SessionState,
        trial: usize,
    },
    TrialStarted {
        session: SessionId,
        trial: usize,
        samples: usize,
        approved_by: String,
    },
    /// Decimated live sample: tool position (m) and the reference at the same instant.
    Sample {
        session: SessionId,
        trial: usize,
        index: usize,
        time_s: f64,
        tool: Option<[f64; 3]>,
        reference: [f64; 3],
        /// `X_ref − X_act` from the newest mocap pose: position (m), rotation
        /// vector (rad). A live estimate (the pose is up to one mocap period
        /// old); the trial's own errors come from aligned poses at its end.
        error: Option<[f64; 6]>,
        /// The measured joints (config order): what the 3D view poses.
        joints: Vec<f64>,
    },
    TrialCompleted {
        session: SessionId,
        trial: usize,
        outcome: Outcome,
        e_norm: Option<f64>,
        learned_from: bool,
    },
    SettingsChanged {
        session: SessionId,
        by: String,
        field: String,
        value: serde_json::Value,
    },
    NoteAdded {
        session: SessionId,
        trial: Option<usize>,
        by: String,
        text: String,
    },
}

impl SessionEvent {
    /// This event's `type`, as serde writes it.
    pub fn type_name(&self) -> &'static str {
        match self {
            SessionEvent::SessionState { .. } => "session_state",
            SessionEvent::TrialStarted { .. } => "trial_started",
            SessionEvent::Sample { .. } => "sample",
            SessionEvent::TrialCompleted { .. } => "trial_completed",
            SessionEvent::SettingsChanged { .. } => "settings_changed",
            SessionEvent::NoteAdded { .. } => "note_added",
        }
    }
}

/// Where a session's events go. Never blocks.
pub trait Announcer: Send + Sync {
    fn announce(&self, event: SessionEvent);
    /// Whether anyone listens now (live samples are skipped otherwise).
    fn listening(&self) -> bool;
}

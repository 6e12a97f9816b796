//! Events fanned out to every WebSocket viewer. Messages are serialised once;
//! a slow viewer misses messages instead of slowing anyone down.

use serde::Serialize;
use tokio::sync::broadcast;

use crate::ids::SessionId;
use crate::learning::SweepState;
use crate::session::{Outcome, SessionState};

#[derive(Debug, Clone, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Event {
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
    EmergencyStop {
        by: String,
        latched: bool,
    },
    Control {
        holder: Option<String>,
        /// Set when control was taken over from someone.
        taken_from: Option<String>,
        reason: Option<String>,
    },
    NoteAdded {
        session: SessionId,
        trial: Option<usize>,
        by: String,
        text: String,
    },
    /// Progress of the offline tuning sweep.
    Sweep {
        id: u64,
        state: SweepState,
        done: usize,
        total: usize,
    },
}

impl Event {
    /// Every event's `type`, as the browser's dispatch table
    /// (`web/js/events.js`) must list them.
    pub const TYPES: [&'static str; 9] = [
        "session_state",
        "trial_started",
        "sample",
        "trial_completed",
        "settings_changed",
        "emergency_stop",
        "control",
        "note_added",
        "sweep",
    ];

    /// This event's `type` (the match keeps [`Event::TYPES`] complete).
    pub fn type_name(&self) -> &'static str {
        match self {
            Event::SessionState { .. } => "session_state",
            Event::TrialStarted { .. } => "trial_started",
            Event::Sample { .. } => "sample",
            Event::TrialCompleted { .. } => "trial_completed",
            Event::SettingsChanged { .. } => "settings_changed",
            Event::EmergencyStop { .. } => "emergency_stop",
            Event::Control { .. } => "control",
            Event::NoteAdded { .. } => "note_added",
            Event::Sweep { .. } => "sweep",
        }
    }
}

#[derive(Clone)]
pub struct EventBus {
    tx: broadcast::Sender<std::sync::Arc<str>>,
}

impl EventBus {
    pub fn new(capacity: usize) -> EventBus {
        EventBus {
            tx: broadcast::channel(capacity).0,
        }
    }
    /// Never blocks; with no subscriber the event is dropped.
    pub fn publish(&self, event: &Event) {
        if self.tx.receiver_count() > 0 {
            let text: std::sync::Arc<str> = serde_json::to_string(event).expect("events serialise").into();
            let _ = self.tx.send(text);
        }
    }
    pub fn subscribe(&self) -> broadcast::Receiver<std::sync::Arc<str>> {
        self.tx.subscribe()
    }
    pub fn subscribers(&self) -> usize {
        self.tx.receiver_count()
    }
}

#[cfg(test)]
mod tests {
    use super::Event;

    #[test]
    fn the_type_names_are_what_serde_writes() {
        let e = Event::Control {
            holder: None,
            taken_from: None,
            reason: None,
        };
        let v = serde_json::to_value(&e).unwrap();
        assert_eq!(v["type"], e.type_name());
        assert!(Event::TYPES.contains(&e.type_name()));
    }
}

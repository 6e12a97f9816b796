//! Events fanned out to every WebSocket viewer. Messages are serialised once;
//! a slow viewer misses messages instead of slowing anyone down.

use serde::Serialize;
use tokio::sync::broadcast;

#[derive(Debug, Clone, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Event {
    SessionState {
        session: u64,
        state: String,
        trial: usize,
    },
    TrialStarted {
        session: u64,
        trial: usize,
        samples: usize,
        approved_by: String,
    },
    /// Decimated live sample: tool position (m) and the reference at the same instant.
    Sample {
        session: u64,
        trial: usize,
        index: usize,
        time_s: f64,
        tool: Option<[f64; 3]>,
        reference: [f64; 3],
    },
    TrialCompleted {
        session: u64,
        trial: usize,
        outcome: String,
        e_norm: Option<f64>,
        learned_from: bool,
    },
    SettingsChanged {
        session: u64,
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

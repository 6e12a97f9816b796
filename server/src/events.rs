//! Events fanned out to every WebSocket viewer and Foxglove client. Each is
//! serialised once and carried with its typed value; a slow viewer misses
//! messages instead of slowing anyone down. A session's own events are its
//! room's (`session::SessionEvent`); the bus carries them as they are.

use std::sync::Arc;

use serde::Serialize;
use tokio::sync::broadcast;

use crate::session::{Announcer, SessionEvent};
use crate::sweep::SweepState;

#[derive(Debug, Clone, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Event {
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
    /// Progress of the offline tuning sweep.
    Sweep {
        id: u64,
        state: SweepState,
        done: usize,
        total: usize,
    },
    /// What a session tells viewers, written as its own `type`.
    #[serde(untagged)]
    Session(SessionEvent),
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
            Event::Session(e) => e.type_name(),
            Event::EmergencyStop { .. } => "emergency_stop",
            Event::Control { .. } => "control",
            Event::Sweep { .. } => "sweep",
        }
    }
}

/// One event as published: the typed value, for consumers that translate
/// it (Foxglove), and its JSON, written once for every WebSocket viewer.
#[derive(Debug)]
pub struct Published {
    pub event: Event,
    pub json: Box<str>,
}

#[derive(Clone)]
pub struct EventBus {
    tx: broadcast::Sender<Arc<Published>>,
}

impl EventBus {
    pub fn new(capacity: usize) -> EventBus {
        EventBus {
            tx: broadcast::channel(capacity).0,
        }
    }
    /// Never blocks; with no subscriber the event is dropped.
    pub fn publish(&self, event: Event) {
        if self.tx.receiver_count() > 0 {
            let json = serde_json::to_string(&event).expect("events serialise").into();
            let _ = self.tx.send(Arc::new(Published { event, json }));
        }
    }
    pub fn subscribe(&self) -> broadcast::Receiver<Arc<Published>> {
        self.tx.subscribe()
    }
    pub fn subscribers(&self) -> usize {
        self.tx.receiver_count()
    }
}

/// Sessions announce through the bus without knowing it.
impl Announcer for EventBus {
    fn announce(&self, event: SessionEvent) {
        self.publish(Event::Session(event));
    }
    fn listening(&self) -> bool {
        self.subscribers() > 0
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
        // A session's event keeps its own tag, with no wrapper around it.
        let e = Event::Session(crate::session::SessionEvent::SessionState {
            session: crate::ids::SessionId(3),
            state: crate::session::SessionState::Ready,
            trial: 2,
        });
        let v = serde_json::to_value(&e).unwrap();
        assert_eq!(
            v,
            serde_json::json!({"type": "session_state", "session": 3, "state": "ready", "trial": 2})
        );
        assert_eq!(e.type_name(), "session_state");
    }
}

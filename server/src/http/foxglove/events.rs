//! The console's events as Foxglove messages: `/log` lines for people and
//! `/trial/metrics` for plots, translated from the typed events the bus
//! carries (live samples reach Foxglove through its own feed instead).

use serde_json::{Value, json};

use crate::events::Event;
use crate::foxglove::Topic;
use crate::recording::schemas::stamp;
use crate::session::SessionEvent;

/// Log levels of `foxglove.Log`.
const INFO: u8 = 2;
const WARNING: u8 = 3;
const ERROR: u8 = 4;

fn log(ns: u64, level: u8, message: String) -> (Topic, Value) {
    (
        Topic::Log,
        json!({"timestamp": stamp(ns), "level": level, "message": message, "name": "ilc-console", "file": "", "line": 0}),
    )
}

/// The Foxglove messages a console event stands for; none for live samples
/// (the feed carries those), state changes and sweeps.
pub fn event_messages(event: &Event, ns: u64) -> Vec<(Topic, Value)> {
    match event {
        Event::Session(SessionEvent::TrialStarted {
            session,
            trial,
            samples,
            approved_by,
        }) => vec![log(
            ns,
            INFO,
            format!("session {session} trial {trial}: approved by {approved_by}, started ({samples} samples)"),
        )],
        Event::Session(SessionEvent::TrialCompleted {
            session,
            trial,
            outcome,
            e_norm,
            ..
        }) => vec![
            (
                Topic::TrialMetrics,
                json!({"session_id": session, "trial": trial, "outcome": outcome, "e_norm": e_norm}),
            ),
            log(
                ns,
                INFO,
                format!(
                    "session {session} trial {trial}: {}{}",
                    outcome.as_str(),
                    e_norm.map(|v| format!(", e_norm {v:.4}")).unwrap_or_default()
                ),
            ),
        ],
        Event::Session(SessionEvent::NoteAdded {
            session,
            trial,
            by,
            text,
        }) => vec![log(
            ns,
            INFO,
            format!(
                "note by {by} on session {session}{}: {text}",
                trial.map(|t| format!(" trial {t}")).unwrap_or_default()
            ),
        )],
        Event::Session(SessionEvent::SettingsChanged {
            session,
            by,
            field,
            value,
        }) => vec![log(ns, INFO, format!("session {session}: {by} set {field} = {value}"))],
        Event::EmergencyStop { by, latched } => vec![log(
            ns,
            ERROR,
            if *latched {
                format!("EMERGENCY STOP by {by}")
            } else {
                format!("emergency stop reset by {by}")
            },
        )],
        Event::Control {
            holder,
            taken_from,
            reason,
        } => vec![log(
            ns,
            if taken_from.is_some() { WARNING } else { INFO },
            match (holder, taken_from) {
                (Some(h), Some(from)) => {
                    format!(
                        "control taken by {h} from {from} ({})",
                        reason.as_deref().unwrap_or_default()
                    )
                }
                (Some(h), None) => format!("control taken by {h}"),
                (None, _) => "control released".to_string(),
            },
        )],
        Event::Session(SessionEvent::Sample { .. } | SessionEvent::SessionState { .. }) | Event::Sweep { .. } => {
            Vec::new()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ids::SessionId;
    use crate::session::Outcome;

    #[test]
    fn console_events_become_logs_and_metrics() {
        let m = event_messages(
            &Event::Session(SessionEvent::TrialCompleted {
                session: SessionId(3),
                trial: 2,
                outcome: Outcome::Completed,
                e_norm: Some(0.0125),
                learned_from: true,
            }),
            1,
        );
        assert_eq!(m[0].0, Topic::TrialMetrics);
        assert_eq!(m[0].1["e_norm"], 0.0125);
        assert_eq!(m[0].1["outcome"], "completed");
        assert!(m[1].1["message"].as_str().unwrap().contains("e_norm 0.0125"));
        let m = event_messages(
            &Event::EmergencyStop {
                by: "vic".into(),
                latched: true,
            },
            1,
        );
        assert_eq!(
            (m[0].1["level"].as_u64(), m[0].1["message"].as_str()),
            (Some(4), Some("EMERGENCY STOP by vic"))
        );
        let state = Event::Session(SessionEvent::SessionState {
            session: SessionId(1),
            state: crate::session::SessionState::Ready,
            trial: 1,
        });
        assert!(event_messages(&state, 1).is_empty());
    }
}

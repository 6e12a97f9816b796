//! Operator notes on a session or one of its trials: stored in the
//! session's manifest (journalled with it), shown in the UI and the report,
//! and written into trial recordings as `foxglove.Log`.

use serde::{Deserialize, Serialize};

use super::core::{Console, Result, lock, now_unix_s};
use super::error::ConsoleError;
use super::events::Event;
use super::journal::{Entry, EntryKind};
use crate::access::{LeaseError, Principal, Role};

/// The longest note (characters).
pub const MAX_NOTE_CHARS: usize = 2000;
/// Notes one session keeps at most.
pub const MAX_NOTES: usize = 1000;

/// `POST /api/sessions/{id}/notes`.
#[derive(Debug, Clone, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NoteRequest {
    /// 1 to 2000 characters.
    #[schema(min_length = 1, max_length = 2000)]
    pub text: String,
    /// The trial it is about; without it, the session.
    #[serde(default)]
    pub trial: Option<usize>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct Note {
    pub at_unix_s: f64,
    pub by: String,
    pub trial: Option<usize>,
    pub text: String,
}

impl Console {
    /// Adds a note; any phase, a trial running included. Operators only,
    /// but without holding control (a note commands nothing).
    pub fn add_note(&self, p: &Principal, id: u64, req: NoteRequest) -> Result<Note> {
        if p.role != Role::Operator {
            return Err(LeaseError::NotOperator.into());
        }
        let text = req.text.trim().to_string();
        let chars = text.chars().count();
        if chars == 0 || chars > MAX_NOTE_CHARS {
            return Err(ConsoleError::invalid(
                "text",
                format!("a note has 1 to {MAX_NOTE_CHARS} characters, got {chars}"),
            ));
        }
        if text.chars().any(|c| c.is_control() && c != '\n' && c != '\t') {
            return Err(ConsoleError::invalid(
                "text",
                "control characters other than newline and tab are refused",
            ));
        }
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
            at_unix_s: now_unix_s(),
            by: p.name.clone(),
            trial: req.trial,
            text,
        };
        manifest.notes.push(note.clone());
        let journal_entry = Entry::new(EntryKind::NoteAdded, p.name.clone())
            .session(id)
            .detail(serde_json::to_value(&note).expect("serialises"));
        self.journal.commit(&manifest, &journal_entry)?;
        lock(&entry.core).manifest.notes = manifest.notes;
        self.events.publish(&Event::NoteAdded {
            session: id,
            trial: note.trial,
            by: note.by.clone(),
            text: note.text.clone(),
        });
        Ok(note)
    }
}

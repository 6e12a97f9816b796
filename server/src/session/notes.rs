//! Operator notes on a session or one of its trials: stored in the
//! session's manifest (journalled with it), shown in the UI and the report,
//! and written into trial recordings as `foxglove.Log`.

use serde::{Deserialize, Serialize};

use crate::error::ConsoleError;

/// The longest note (characters).
pub const MAX_NOTE_CHARS: usize = 2000;
/// Notes one session keeps at most.
pub const MAX_NOTES: usize = 1000;

/// `POST /api/sessions/{id}/notes`.
#[derive(Debug, Clone, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NoteRequest {
    /// 1 to 2000 characters, not all blank, no control characters but
    /// newline and tab.
    #[schema(
        min_length = 1,
        max_length = 2000,
        pattern = r"^[^\u0000-\u0008\u000B-\u001F\u007F-\u009F]*[^\s\u0000-\u001F\u007F-\u009F][^\u0000-\u0008\u000B-\u001F\u007F-\u009F]*$"
    )]
    pub text: String,
    /// The trial it is about; without it, the session.
    #[serde(default, deserialize_with = "super::json::integer")]
    #[schema(minimum = 1, maximum = 1000)]
    pub trial: Option<usize>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct Note {
    pub at_unix_s: f64,
    pub by: String,
    pub trial: Option<usize>,
    pub text: String,
}

/// A note's text as kept: trimmed, 1 to [`MAX_NOTE_CHARS`] characters, no
/// control characters but newline and tab.
pub fn note_text(text: &str) -> Result<String, ConsoleError> {
    let text = text.trim().to_string();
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
    Ok(text)
}

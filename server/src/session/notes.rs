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
    /// 1 to 2000 characters with at least one visible one (not only
    /// blanks and zero-width characters), no control characters but
    /// newline and tab, no bidirectional overrides or isolates (they make
    /// a report show text other than what was stored).
    #[schema(
        min_length = 1,
        max_length = 2000,
        pattern = r"^[^\u0000-\u0008\u000B-\u001F\u007F-\u009F\u202A-\u202E\u2066-\u2069]*[^\s\u0000-\u001F\u007F-\u009F\u00AD\u200B-\u200D\u2060\uFEFF\u202A-\u202E\u2066-\u2069][^\u0000-\u0008\u000B-\u001F\u007F-\u009F\u202A-\u202E\u2066-\u2069]*$"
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
    if let Some(c) = text.chars().find(|&c| bidi_control(c)) {
        return Err(ConsoleError::invalid(
            "text",
            format!(
                "bidirectional override U+{:04X} is refused: it shows the text in another order than stored",
                c as u32
            ),
        ));
    }
    if text.chars().all(|c| c.is_whitespace() || invisible(c)) {
        return Err(ConsoleError::invalid(
            "text",
            "a note needs a visible character (not only blanks or zero-width characters)",
        ));
    }
    Ok(text)
}

/// Embeddings, overrides and isolates (U+202A–U+202E, U+2066–U+2069).
fn bidi_control(c: char) -> bool {
    matches!(c, '\u{202A}'..='\u{202E}' | '\u{2066}'..='\u{2069}')
}

/// Characters that show nothing: soft hyphen, zero-width space, joiners,
/// word joiner, byte-order mark.
fn invisible(c: char) -> bool {
    matches!(c, '\u{00AD}' | '\u{200B}'..='\u{200D}' | '\u{2060}' | '\u{FEFF}')
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn notes_show_what_is_stored() {
        assert_eq!(note_text("  glass tipped at 2 s\n").unwrap(), "glass tipped at 2 s");
        assert!(
            note_text("שלום 👩\u{200D}🔬 ok").is_ok(),
            "joiners inside text are fine"
        );
        for bad in [
            "\u{200B}",
            " \u{200B}\u{FEFF} ",
            "abc\u{202E}fed",
            "x\u{2066}y\u{2069}",
            "\u{7}",
            "",
        ] {
            let e = note_text(bad).unwrap_err().to_string();
            assert!(e.contains("text"), "{bad:?}: {e}");
        }
    }
}

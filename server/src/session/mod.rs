//! A console session as data and rules: what is stored (`manifest`), its
//! settings and the requests that change them (`settings`, `requests`), its
//! phase as a pure state machine (`phase`), the preview an approval reviews
//! (`preview`), notes, the views the API shows (`view`) and the comparison
//! of sessions (`compare`), what a session announces (`announce`). These
//! hold no locks and do no I/O.
//!
//! `registry/` is the `Sessions` component over them: every session of this
//! console, live or read-only, their locks, restore and recovery, their
//! lifecycle, a trial's recording and live fan-out, and its bookkeeping.

mod announce;
mod compare;
pub mod json;
mod manifest;
mod notes;
mod phase;
mod preview;
mod registry;
mod requests;
mod settings;
mod view;

pub use announce::{Announcer, SessionEvent};
pub use compare::{ComparedSession, Comparison, ConvergencePoint, DEFAULT_TARGET_E_NORM, MAX_COMPARED};
pub use manifest::{Change, InFlight, Manifest, Outcome, Rejection, TaskSpec, TrialMeta};
pub use notes::{MAX_NOTE_CHARS, MAX_NOTES, Note, NoteRequest, note_text};
pub use phase::{Phase, SessionState};
pub use preview::{ConvergenceVerdict, ConvergenceView, IkFailure, IkJump, PlaneView, Preview};
pub use registry::{AbortTarget, FloorView, ModelFor, Sessions, SessionsOptions, fanout};
pub use requests::{BuiltinTask, CreateSession, GammaInput, SettingsPatch, TaskName, TaskRow, check_points, spec_for};
pub use settings::{
    AutoApprove, FloorSpec, Gamma, LawName, SettingChange, SettingsSpec, changed, settings_from, validate_spec,
};
pub use view::{ExecutingTrial, RestoreFailure, SessionView, TrialView};

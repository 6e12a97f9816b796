//! The operator console's application state, in parts with one job each:
//!
//! - `phase`: a session's pure state machine (ready → planning → awaiting
//!   approval → executing → ready or converged) and the plan id an approval
//!   is bound to.
//! - `interlock`: the e-stop latch and stop requests, atomics only.
//! - `runner`: the control thread that owns the hardware.
//! - `journal`: the durable record (SQLite, WAL) of sessions and events.
//! - `core`: sessions, approvals and trial bookkeeping over those parts.
//! - `queries`: read models for plots, CSV and reports.
//! - `floor`: the repeatability floor from a session's repeat trials.
//! - `notes`: operator notes on sessions and trials.
//! - `models`: calibrated models and the one new sessions use.
//! - `sweeps`: the offline tuning job (sessions on the simulated twin).
//! - `settings`, `manifest`, `preview`, `events`, `hardware`: the types they share.
//!
//! Who may do what lives in `crate::access`; the HTTP layer (`crate::http`)
//! is a thin adapter over this.

mod compare;
mod core;
mod error;
mod events;
mod floor;
mod hardware;
mod interlock;
mod journal;
mod manifest;
mod models;
mod notes;
mod phase;
mod preview;
mod queries;
mod runner;
pub mod settings;
mod sweeps;

pub use self::core::{Console, ConsoleOptions, RestoreFailure, SessionView, TrialView};
pub use compare::{ComparedSession, Comparison, DEFAULT_TARGET_E_NORM, MAX_COMPARED};
pub use error::ConsoleError;
pub use events::{Event, EventBus};
pub use floor::FloorView;
pub use hardware::{Hardware, HardwareStatus};
pub use interlock::StopRequest;
pub use journal::{EntryKind, JournalRow};
pub use manifest::{AutoApprove, FloorSpec, Outcome, TaskSpec, TrialMeta};
pub use models::{MAX_CALIBRATION_SESSIONS, MAX_CALIBRATION_TRIALS, ModelView, ModelsView};
pub use notes::{MAX_NOTE_CHARS, MAX_NOTES, Note, NoteRequest};
pub use phase::{PlanId, SessionState};
pub use preview::Preview;
pub use settings::{CreateSession, SettingsPatch};
pub use sweeps::{MAX_SERVER_SWEEP_SESSIONS, SweepRequest, SweepView};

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
//! - `settings`, `manifest`, `preview`, `events`, `hardware`: the types they share.
//!
//! Who may do what lives in `crate::access`; the HTTP layer (`crate::http`)
//! is a thin adapter over this.

mod core;
mod error;
mod events;
mod hardware;
mod interlock;
mod journal;
mod manifest;
mod phase;
mod preview;
mod queries;
mod runner;
pub mod settings;

pub use self::core::{Console, ConsoleOptions, RestoreFailure, SessionView, TrialView};
pub use error::ConsoleError;
pub use events::{Event, EventBus};
pub use hardware::{Hardware, HardwareStatus};
pub use interlock::StopRequest;
pub use journal::{EntryKind, JournalRow};
pub use manifest::{AutoApprove, Outcome, TaskSpec, TrialMeta};
pub use phase::PlanId;
pub use preview::Preview;
pub use settings::{CreateSession, SettingsPatch};

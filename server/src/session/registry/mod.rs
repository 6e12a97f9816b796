//! The `Sessions` component, the registry of every session of this console, live or
//! read-only, with the durable record behind them (the journal and the
//! session store). It owns the registry and each session's locks (see
//! [`SessionEntry`]); it knows nothing of the robot: a trial's start and
//! end reach it from the console's front (`lifecycle`, `book`).
//!
//! - `entry`: one live session and its view;
//! - `restore`: rebuilding sessions at start, recovering interrupted trials;
//! - `lifecycle`: create, settings, plan, approve (the session's side), reject, notes;
//! - `book`: a trial's recording while it runs, and its bookkeeping after;
//! - `fanout`: a trial's live samples, to its recording and its viewers;
//! - `replay`: stored trial data ↔ the learner's records;
//! - `queries`, `floor`: read models for plots, downloads and reports.
//!
//! Locks: `registry` (the map, held to look up or insert) and each
//! session's own; the registry is never held while a session's is taken.

mod book;
mod entry;
pub mod fanout;
mod floor;
mod lifecycle;
mod queries;
mod replay;
mod restore;

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

pub use floor::FloorView;
pub use lifecycle::AbortTarget;

use self::entry::{ReadOnlySession, SessionEntry};
use crate::config::{InputLimits, LoadedRobot};
use crate::error::ConsoleError;
use crate::foxglove::LiveFeed;
use crate::ids::SessionId;
use crate::journal::{Entry, EntryKind, Journal, JournalRow, Page};
use crate::recording::{OpenRecording, SessionStore};
use crate::session::Announcer;
use crate::session::{Manifest, RestoreFailure, SessionView};
use crate::sync::lock;

type Result<T> = std::result::Result<T, ConsoleError>;

/// How a session's IK model is found from the id its manifest names.
pub type ModelFor<'a> = &'a dyn Fn(Option<u32>) -> Result<Arc<LoadedRobot>>;

/// The immutable settings of the sessions.
pub struct SessionsOptions {
    pub robot: LoadedRobot,
    pub rate_hz: f64,
    pub limits: InputLimits,
    /// Where recordings are written (a test double can fail).
    pub open_recording: OpenRecording,
    /// Foxglove clients' live feed of each trial.
    pub feed: LiveFeed,
}

pub struct Sessions {
    robot: LoadedRobot,
    rate_hz: f64,
    limits: InputLimits,
    open_recording: OpenRecording,
    store: SessionStore,
    journal: Arc<Journal>,
    events: Arc<dyn Announcer>,
    feed: LiveFeed,
    registry: Mutex<BTreeMap<SessionId, Arc<SessionEntry>>>,
    /// Stored sessions this console shows but never runs.
    read_only: BTreeMap<SessionId, ReadOnlySession>,
    restore_failures: Vec<RestoreFailure>,
}

impl Sessions {
    /// Restores every stored session by replaying its trials; trials a
    /// crash interrupted are recovered first. A session that breaks this
    /// console's bounds is kept read-only; one that cannot be restored is
    /// listed with the reason.
    pub fn open(
        options: SessionsOptions,
        store: SessionStore,
        journal: Arc<Journal>,
        events: Arc<dyn Announcer>,
        model_for: ModelFor<'_>,
    ) -> Result<Sessions> {
        let mut sessions = Sessions {
            robot: options.robot,
            rate_hz: options.rate_hz,
            limits: options.limits,
            open_recording: options.open_recording,
            store,
            journal,
            events,
            feed: options.feed,
            registry: Mutex::new(BTreeMap::new()),
            read_only: BTreeMap::new(),
            restore_failures: Vec::new(),
        };
        for (id, manifest) in sessions.journal.sessions::<Manifest>()? {
            let restored = manifest
                .map_err(|e| e.to_string())
                .and_then(|m| match sessions.check_bounds(&m) {
                    Err(broken) => Ok(Err((m, broken))),
                    Ok(()) => sessions.restore(m, model_for).map(Ok).map_err(|e| e.to_string()),
                });
            match restored {
                Ok(Ok(entry)) => {
                    lock(&sessions.registry).insert(id, Arc::new(entry));
                }
                Ok(Err((manifest, broken))) => sessions.keep_read_only(id, manifest, broken),
                Err(reason) => sessions.note_restore_failure(id, reason),
            }
        }
        Ok(sessions)
    }

    fn keep_read_only(&mut self, id: SessionId, manifest: Manifest, broken: ConsoleError) {
        let note = format!("read-only: it breaks a bound of this console ({broken})");
        tracing::warn!(session = %id, %note, "session loaded read-only");
        let entry = Entry::new(EntryKind::RestoreFailed, "console")
            .session(id)
            .detail(serde_json::json!({"reason": note, "read_only": true}));
        if let Err(e) = self.journal.append(&entry) {
            tracing::error!(error = %e, "read-only load not journalled");
        }
        self.read_only.insert(id, ReadOnlySession { manifest, note });
    }

    fn note_restore_failure(&mut self, id: SessionId, reason: String) {
        tracing::error!(session = %id, %reason, "session not restored");
        let entry = Entry::new(EntryKind::RestoreFailed, "console")
            .session(id)
            .detail(serde_json::json!({"reason": reason}));
        if let Err(e) = self.journal.append(&entry) {
            tracing::error!(error = %e, "restore failure not journalled");
        }
        self.restore_failures.push(RestoreFailure { session: id, reason });
    }

    /// Sessions that could not be restored, with the reason.
    pub fn restore_failures(&self) -> &[RestoreFailure] {
        &self.restore_failures
    }

    pub fn robot(&self) -> &LoadedRobot {
        &self.robot
    }

    /// A live session; a read-only one is refused with its note.
    fn entry(&self, id: SessionId) -> Result<Arc<SessionEntry>> {
        if let Some(r) = self.read_only.get(&id) {
            return Err(ConsoleError::ReadOnly {
                session: id,
                note: r.note.clone(),
            });
        }
        lock(&self.registry)
            .get(&id)
            .cloned()
            .ok_or(ConsoleError::NoSession(id))
    }

    pub fn views(&self) -> Vec<SessionView> {
        let entries: Vec<_> = lock(&self.registry).values().cloned().collect();
        let mut views: Vec<SessionView> = entries.iter().map(|e| e.view()).collect();
        views.extend(self.read_only.values().map(ReadOnlySession::view));
        views.sort_by_key(|v| v.id);
        views
    }

    pub fn count(&self) -> usize {
        lock(&self.registry).len()
    }

    pub fn view(&self, id: SessionId) -> Result<SessionView> {
        if let Some(r) = self.read_only.get(&id) {
            return Ok(r.view());
        }
        Ok(self.entry(id)?.view())
    }

    pub fn journal_entries(&self, session: Option<u64>, limit: usize) -> Result<Vec<JournalRow>> {
        Ok(self.journal.entries(session, None, limit)?)
    }

    /// One page of entries, optionally of one kind, in the page's order.
    pub fn journal_page(&self, session: Option<u64>, kind: Option<EntryKind>, page: Page) -> Result<Vec<JournalRow>> {
        Ok(self.journal.page(session, kind, page)?)
    }

    /// Entries of one kind (for example the audit log), oldest first.
    pub fn journal_kind(&self, session: Option<u64>, kind: EntryKind, limit: usize) -> Result<Vec<JournalRow>> {
        Ok(self.journal.entries(session, Some(kind), limit)?)
    }

    /// Appends `entry` and waits for it to be durable; call it off the async runtime.
    pub fn journal_now(&self, entry: &Entry) {
        if let Err(e) = self.journal.append(entry) {
            tracing::error!(error = %e, kind = ?entry.kind, "journal entry lost");
        }
    }
}

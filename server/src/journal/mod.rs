//! The write-ahead journal: an SQLite database (WAL mode, `synchronous =
//! FULL`, so a committed record survives a crash or power loss) holding every
//! session's manifest and an append-only log of what happened: sessions
//! created, settings changed, plans approved and rejected, trials started and
//! ended, e-stops, control changes, restore failures.
//!
//! Session ids come from an `AUTOINCREMENT` key and are never reused, even
//! when a session fails to restore. Bulk trial data stays in files beside it
//! (`sessions/<id>/trial-NNN.{json,mcap}`).
//!
//! Every call does file I/O and fsync: call it off the async runtime.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

use rusqlite::{Connection, params};
use serde::Serialize;

use crate::ids::SessionId;

mod writer;
pub use writer::{DURABLE_DEADLINE, JournalWriter};

/// Ids one session creation skips at most before it gives up.
const MAX_SKIPPED_IDS: u32 = 10_000;

/// The journal's schema version, in `PRAGMA user_version`.
const SCHEMA_VERSION: i64 = 1;

#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    #[error("journal {path}: {source}")]
    Sqlite { path: PathBuf, source: rusqlite::Error },
    #[error(
        "journal {path} has schema version {found}; this console knows version {SCHEMA_VERSION}. Use the console that wrote it, or move the data folder aside"
    )]
    UnknownSchema { path: PathBuf, found: i64 },
    #[error("cannot migrate {path}: {message}")]
    Migration { path: PathBuf, message: String },
    #[error("no free session id: the next {skipped} all have folders already")]
    IdsTaken { skipped: u32 },
}

/// What the journal keeps as a session's manifest. The journal stores it
/// as JSON and knows nothing of its fields beyond these two, so it sits
/// below the session types rather than beside them.
pub trait StoredManifest: Serialize + serde::de::DeserializeOwned {
    fn id(&self) -> SessionId;
    /// A word for the `session_created` entry (the task's name).
    fn label(&self) -> String;
}

/// Why a stored manifest was not read back.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ManifestError {
    #[error("stored manifest does not parse: {0}")]
    Parse(String),
    #[error("stored manifest names session {0}")]
    WrongId(SessionId),
}

/// What a journal entry records.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum EntryKind {
    SessionCreated,
    SettingsChanged,
    Approved,
    Rejected,
    TrialStarted,
    TrialEnded,
    TrialInterrupted,
    /// An approved trial that never reached the control thread.
    TrialNotStarted,
    EmergencyStop,
    EmergencyStopReset,
    ControlTaken,
    ControlReleased,
    RestoreFailed,
    Migrated,
    Shutdown,
    /// An authenticated write through the API: who, what, the result.
    Audit,
    /// The model new sessions use was switched.
    ModelChanged,
    /// A calibration produced a new model.
    ModelCalibrated,
    SweepStarted,
    /// An operator's note on a session or trial.
    NoteAdded,
    /// A sweep finished, failed or was cancelled.
    SweepEnded,
    /// A person signed in with name and password…
    SignedIn,
    /// …failed to (wrong password, no such user)…
    SignInFailed,
    /// …or signed out.
    SignedOut,
    /// A user or token was added, removed or given a new password
    /// (`ilc-console user …`, `token …`).
    AccountChanged,
    /// Someone watched live (the console's WebSocket or Foxglove), from
    /// when to when: written as the connection closes.
    Watched,
}

impl EntryKind {
    fn as_str(self) -> &'static str {
        match self {
            EntryKind::SessionCreated => "session_created",
            EntryKind::SettingsChanged => "settings_changed",
            EntryKind::Approved => "approved",
            EntryKind::Rejected => "rejected",
            EntryKind::TrialStarted => "trial_started",
            EntryKind::TrialEnded => "trial_ended",
            EntryKind::TrialInterrupted => "trial_interrupted",
            EntryKind::TrialNotStarted => "trial_not_started",
            EntryKind::EmergencyStop => "emergency_stop",
            EntryKind::EmergencyStopReset => "emergency_stop_reset",
            EntryKind::ControlTaken => "control_taken",
            EntryKind::ControlReleased => "control_released",
            EntryKind::RestoreFailed => "restore_failed",
            EntryKind::Migrated => "migrated",
            EntryKind::Shutdown => "shutdown",
            EntryKind::Audit => "audit",
            EntryKind::ModelChanged => "model_changed",
            EntryKind::ModelCalibrated => "model_calibrated",
            EntryKind::SweepStarted => "sweep_started",
            EntryKind::NoteAdded => "note_added",
            EntryKind::SweepEnded => "sweep_ended",
            EntryKind::SignedIn => "signed_in",
            EntryKind::SignInFailed => "sign_in_failed",
            EntryKind::SignedOut => "signed_out",
            EntryKind::AccountChanged => "account_changed",
            EntryKind::Watched => "watched",
        }
    }
}

/// Which entries a query returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Page {
    pub limit: usize,
    /// Newest first (the default of the API), else oldest first.
    pub newest_first: bool,
    /// Only entries before this `seq`: the cursor of the next page.
    pub before: Option<i64>,
}

impl Page {
    pub fn oldest(limit: usize) -> Page {
        Page {
            limit,
            newest_first: false,
            before: None,
        }
    }
}

/// One record to append.
#[derive(Debug, Clone)]
pub struct Entry {
    pub kind: EntryKind,
    pub session: Option<u64>,
    pub trial: Option<usize>,
    /// Who did it (a principal's name, `console` for the console itself).
    pub actor: String,
    pub detail: serde_json::Value,
}

impl Entry {
    pub fn new(kind: EntryKind, actor: impl Into<String>) -> Entry {
        Entry {
            kind,
            session: None,
            trial: None,
            actor: actor.into(),
            detail: serde_json::Value::Null,
        }
    }
    pub fn session(mut self, id: SessionId) -> Entry {
        self.session = Some(id.0);
        self
    }
    pub fn trial(mut self, trial: usize) -> Entry {
        self.trial = Some(trial);
        self
    }
    pub fn detail(mut self, detail: serde_json::Value) -> Entry {
        self.detail = detail;
        self
    }
}

/// An entry as read back.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct JournalRow {
    pub seq: i64,
    pub at_unix_s: f64,
    pub kind: String,
    pub session: Option<u64>,
    pub trial: Option<usize>,
    pub actor: String,
    pub detail: serde_json::Value,
}

/// A stored session as read back: its manifest, or why it did not parse.
pub type StoredSession<M> = (SessionId, Result<M, ManifestError>);

pub struct Journal {
    path: PathBuf,
    conn: Mutex<Connection>,
}

impl Journal {
    /// Opens (or creates) `<data>/journal.db`. A data folder from before the
    /// journal (`sessions/<id>/manifest.json` only) is migrated into it once.
    pub fn open(data_dir: &Path) -> Result<Journal, JournalError> {
        let path = data_dir.join("journal.db");
        let fresh = !path.exists();
        let err = |source| JournalError::Sqlite {
            path: path.clone(),
            source,
        };
        let conn = Connection::open(&path).map_err(err)?;
        let mode: String = conn
            .query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0))
            .map_err(err)?;
        if !mode.eq_ignore_ascii_case("wal") {
            tracing::warn!(journal = %path.display(), mode, "the journal is not in WAL mode");
        }
        conn.execute_batch("PRAGMA synchronous = FULL; PRAGMA foreign_keys = ON;")
            .map_err(err)?;
        conn.busy_timeout(std::time::Duration::from_secs(5)).map_err(err)?;
        let version: i64 = conn.query_row("PRAGMA user_version", [], |r| r.get(0)).map_err(err)?;
        match version {
            0 => {
                conn.execute_batch(
                    "BEGIN;
                     CREATE TABLE sessions (
                         id INTEGER PRIMARY KEY AUTOINCREMENT,
                         created_unix_s REAL NOT NULL,
                         manifest TEXT NOT NULL
                     );
                     CREATE TABLE journal (
                         seq INTEGER PRIMARY KEY AUTOINCREMENT,
                         at_unix_s REAL NOT NULL,
                         kind TEXT NOT NULL,
                         session INTEGER,
                         trial INTEGER,
                         actor TEXT NOT NULL,
                         detail TEXT NOT NULL
                     );
                     CREATE INDEX journal_by_session ON journal(session, seq);
                     PRAGMA user_version = 1;
                     COMMIT;",
                )
                .map_err(err)?;
            }
            SCHEMA_VERSION => {}
            found => return Err(JournalError::UnknownSchema { path, found }),
        }
        // The audit prune's lookup (kind, then time); harmless when present.
        conn.execute_batch("CREATE INDEX IF NOT EXISTS journal_by_kind_time ON journal(kind, at_unix_s);")
            .map_err(err)?;
        let journal = Journal {
            path: path.clone(),
            conn: Mutex::new(conn),
        };
        if fresh || version == 0 {
            journal.migrate_manifests(&data_dir.join("sessions"))?;
        }
        Ok(journal)
    }

    fn conn(&self) -> MutexGuard<'_, Connection> {
        self.conn.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn err(&self, source: rusqlite::Error) -> JournalError {
        JournalError::Sqlite {
            path: self.path.clone(),
            source,
        }
    }

    /// Imports `sessions/<id>/manifest.json` files written before the journal
    /// existed, keeping their ids; each file is renamed `manifest.json.migrated`.
    fn migrate_manifests(&self, sessions: &Path) -> Result<(), JournalError> {
        let Ok(entries) = std::fs::read_dir(sessions) else {
            return Ok(());
        };
        let mut found: Vec<(u64, PathBuf)> = entries
            .flatten()
            .filter_map(|e| {
                let id = e.file_name().to_str()?.parse::<u64>().ok()?;
                let m = e.path().join("manifest.json");
                m.exists().then_some((id, m))
            })
            .collect();
        found.sort();
        if found.is_empty() {
            return Ok(());
        }
        let migration = |message: String| JournalError::Migration {
            path: sessions.to_path_buf(),
            message,
        };
        let mut conn = self.conn();
        let tx = conn.transaction().map_err(|e| self.err(e))?;
        for (id, path) in &found {
            let text = std::fs::read_to_string(path).map_err(|e| migration(format!("{}: {e}", path.display())))?;
            let created: f64 = serde_json::from_str::<serde_json::Value>(&text)
                .ok()
                .and_then(|v| v["created_unix_s"].as_f64())
                .unwrap_or(0.0);
            // Unparseable manifests are kept as they are: the session is then
            // listed as failing to restore, with the parse error.
            tx.execute(
                "INSERT INTO sessions (id, created_unix_s, manifest) VALUES (?1, ?2, ?3)",
                params![*id as i64, created, text],
            )
            .map_err(|e| self.err(e))?;
            tx.execute(
                "INSERT INTO journal (at_unix_s, kind, session, trial, actor, detail) VALUES (?1, ?2, ?3, NULL, 'console', ?4)",
                params![
                    crate::clock::unix_s_now(),
                    EntryKind::Migrated.as_str(),
                    *id as i64,
                    serde_json::json!({"from": path.display().to_string()}).to_string()
                ],
            )
            .map_err(|e| self.err(e))?;
        }
        tx.commit().map_err(|e| self.err(e))?;
        drop(conn);
        for (_, path) in &found {
            if let Err(e) = std::fs::rename(path, path.with_extension("json.migrated")) {
                tracing::warn!(path = %path.display(), error = %e, "migrated manifest not renamed");
            }
        }
        tracing::info!(sessions = found.len(), "migrated session manifests into the journal");
        Ok(())
    }

    fn insert_entry(tx: &rusqlite::Transaction<'_>, e: &Entry) -> rusqlite::Result<()> {
        tx.execute(
            "INSERT INTO journal (at_unix_s, kind, session, trial, actor, detail) VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
            params![
                crate::clock::unix_s_now(),
                e.kind.as_str(),
                e.session.map(|s| s as i64),
                e.trial.map(|t| t as i64),
                e.actor,
                e.detail.to_string()
            ],
        )?;
        Ok(())
    }

    /// Creates a session: its id comes from the database, never reused, and
    /// skips any id `taken` says is in use elsewhere (a session folder left
    /// by a journal that was moved aside). `build` makes the manifest.
    pub fn create_session<M: StoredManifest>(
        &self,
        created_unix_s: f64,
        actor: &str,
        taken: &dyn Fn(SessionId) -> bool,
        build: impl FnOnce(SessionId) -> M,
    ) -> Result<M, JournalError> {
        let mut conn = self.conn();
        let tx = conn.transaction().map_err(|e| self.err(e))?;
        let mut id;
        let mut skipped = 0;
        loop {
            tx.execute(
                "INSERT INTO sessions (created_unix_s, manifest) VALUES (?1, '{}')",
                params![created_unix_s],
            )
            .map_err(|e| self.err(e))?;
            id = SessionId(tx.last_insert_rowid() as u64);
            if !taken(id) || skipped == MAX_SKIPPED_IDS {
                break;
            }
            // AUTOINCREMENT keeps the id spent: the next insert gets a new one.
            tx.execute("DELETE FROM sessions WHERE id = ?1", params![id.0 as i64])
                .map_err(|e| self.err(e))?;
            skipped += 1;
        }
        if taken(id) {
            return Err(JournalError::IdsTaken { skipped });
        }
        if skipped > 0 {
            tracing::warn!(
                skipped,
                %id,
                "session ids skipped: their folders exist without a journal row"
            );
        }
        let manifest = build(id);
        tx.execute(
            "UPDATE sessions SET manifest = ?1 WHERE id = ?2",
            params![
                serde_json::to_string(&manifest).expect("manifests serialise"),
                id.0 as i64
            ],
        )
        .map_err(|e| self.err(e))?;
        let entry = Entry::new(EntryKind::SessionCreated, actor)
            .session(id)
            .detail(serde_json::json!({"task": manifest.label()}));
        Self::insert_entry(&tx, &entry).map_err(|e| self.err(e))?;
        tx.commit().map_err(|e| self.err(e))?;
        Ok(manifest)
    }

    /// Stores `manifest` and appends `entry` in one durable transaction.
    pub fn commit(&self, manifest: &impl StoredManifest, entry: &Entry) -> Result<(), JournalError> {
        let mut conn = self.conn();
        let tx = conn.transaction().map_err(|e| self.err(e))?;
        let changed = tx
            .execute(
                "UPDATE sessions SET manifest = ?1 WHERE id = ?2",
                params![
                    serde_json::to_string(manifest).expect("manifests serialise"),
                    manifest.id().0 as i64
                ],
            )
            .map_err(|e| self.err(e))?;
        if changed != 1 {
            return Err(self.err(rusqlite::Error::QueryReturnedNoRows));
        }
        Self::insert_entry(&tx, entry).map_err(|e| self.err(e))?;
        tx.commit().map_err(|e| self.err(e))
    }

    /// Appends `entry` alone (e-stops, control changes, restore failures).
    pub fn append(&self, entry: &Entry) -> Result<(), JournalError> {
        let mut conn = self.conn();
        let tx = conn.transaction().map_err(|e| self.err(e))?;
        Self::insert_entry(&tx, entry).map_err(|e| self.err(e))?;
        tx.commit().map_err(|e| self.err(e))
    }

    /// Deletes up to `limit` audit rows written before `before_unix_s`
    /// (oldest first); how many.
    pub fn prune_audit(&self, before_unix_s: f64, limit: usize) -> Result<usize, JournalError> {
        self.conn()
            .execute(
                "DELETE FROM journal WHERE seq IN \
                 (SELECT seq FROM journal WHERE kind = 'audit' AND at_unix_s < ?1 ORDER BY seq LIMIT ?2)",
                rusqlite::params![before_unix_s, limit as i64],
            )
            .map_err(|e| self.err(e))
    }

    /// Every stored session in id order.
    pub fn sessions<M: StoredManifest>(&self) -> Result<Vec<StoredSession<M>>, JournalError> {
        let conn = self.conn();
        let mut stmt = conn
            .prepare("SELECT id, manifest FROM sessions ORDER BY id")
            .map_err(|e| self.err(e))?;
        let rows = stmt
            .query_map([], |r| {
                Ok((SessionId(r.get::<_, i64>(0)? as u64), r.get::<_, String>(1)?))
            })
            .map_err(|e| self.err(e))?;
        let mut out = Vec::new();
        for row in rows {
            let (id, text) = row.map_err(|e| self.err(e))?;
            let parsed = serde_json::from_str::<M>(&text)
                .map_err(|e| ManifestError::Parse(e.to_string()))
                .and_then(|m| {
                    if m.id() == id {
                        Ok(m)
                    } else {
                        Err(ManifestError::WrongId(m.id()))
                    }
                });
            out.push((id, parsed));
        }
        Ok(out)
    }

    /// Journal entries, oldest first: all, or one session's, or one kind's.
    pub fn entries(
        &self,
        session: Option<u64>,
        kind: Option<EntryKind>,
        limit: usize,
    ) -> Result<Vec<JournalRow>, JournalError> {
        self.page(session, kind, Page::oldest(limit))
    }

    /// One page of entries: oldest first, or newest first from a cursor.
    pub fn page(
        &self,
        session: Option<u64>,
        kind: Option<EntryKind>,
        page: Page,
    ) -> Result<Vec<JournalRow>, JournalError> {
        let conn = self.conn();
        let sql = if page.newest_first {
            "SELECT seq, at_unix_s, kind, session, trial, actor, detail FROM journal
             WHERE (?1 IS NULL OR session = ?1) AND (?2 IS NULL OR kind = ?2) AND (?4 IS NULL OR seq < ?4)
             ORDER BY seq DESC LIMIT ?3"
        } else {
            "SELECT seq, at_unix_s, kind, session, trial, actor, detail FROM journal
             WHERE (?1 IS NULL OR session = ?1) AND (?2 IS NULL OR kind = ?2) AND (?4 IS NULL OR seq < ?4)
             ORDER BY seq LIMIT ?3"
        };
        let mut stmt = conn.prepare(sql).map_err(|e| self.err(e))?;
        let rows = stmt
            .query_map(
                params![
                    session.map(|s| s as i64),
                    kind.map(|k| k.as_str()),
                    page.limit as i64,
                    page.before
                ],
                |r| {
                    Ok(JournalRow {
                        seq: r.get(0)?,
                        at_unix_s: r.get(1)?,
                        kind: r.get(2)?,
                        session: r.get::<_, Option<i64>>(3)?.map(|v| v as u64),
                        trial: r.get::<_, Option<i64>>(4)?.map(|v| v as usize),
                        actor: r.get(5)?,
                        detail: serde_json::from_str(&r.get::<_, String>(6)?).unwrap_or(serde_json::Value::Null),
                    })
                },
            )
            .map_err(|e| self.err(e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.err(e))
    }

    /// The highest session id ever handed out.
    #[cfg(test)]
    pub fn last_session_id(&self) -> Result<Option<u64>, JournalError> {
        use rusqlite::OptionalExtension;
        self.conn()
            .query_row("SELECT seq FROM sqlite_sequence WHERE name = 'sessions'", [], |r| {
                r.get::<_, i64>(0)
            })
            .optional()
            .map(|v| v.map(|v| v as u64))
            .map_err(|e| self.err(e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    /// The journal's view of a manifest is its id and a label; the rest
    /// is the session's business.
    #[derive(Debug, serde::Serialize, serde::Deserialize)]
    struct TestManifest {
        id: SessionId,
        task: String,
    }

    impl StoredManifest for TestManifest {
        fn id(&self) -> SessionId {
            self.id
        }
        fn label(&self) -> String {
            self.task.clone()
        }
    }

    fn manifest(id: SessionId) -> TestManifest {
        TestManifest {
            id,
            task: "glass".into(),
        }
    }

    #[test]
    fn ids_are_never_reused_and_entries_survive_reopening() {
        let dir = tempfile::tempdir().unwrap();
        let j = Journal::open(dir.path()).unwrap();
        let a = j.create_session(1.0, "alice", &|_| false, manifest).unwrap();
        let b = j.create_session(2.0, "alice", &|_| false, manifest).unwrap();
        assert_eq!((a.id, b.id), (SessionId(1), SessionId(2)));
        // Even if the newest session's row is lost, its id is not handed out again.
        j.conn().execute("DELETE FROM sessions WHERE id = 2", []).unwrap();
        drop(j);
        let j = Journal::open(dir.path()).unwrap();
        assert_eq!(
            j.create_session(3.0, "bob", &|_| false, manifest).unwrap().id,
            SessionId(3)
        );
        j.append(&Entry::new(EntryKind::EmergencyStop, "victor")).unwrap();
        let rows = j.entries(None, None, 100).unwrap();
        assert_eq!(rows.iter().filter(|r| r.kind == "session_created").count(), 3);
        assert_eq!(rows.last().unwrap().kind, "emergency_stop");
        assert_eq!(j.entries(Some(1), None, 100).unwrap().len(), 1);
        assert_eq!(j.entries(None, Some(EntryKind::EmergencyStop), 100).unwrap().len(), 1);
        assert_eq!(j.last_session_id().unwrap(), Some(3));
    }

    #[test]
    fn audit_rows_past_their_retention_go_and_nothing_else_does() {
        let dir = tempfile::tempdir().unwrap();
        let j = Arc::new(Journal::open(dir.path()).unwrap());
        j.append(&Entry::new(EntryKind::Audit, "viewer")).unwrap();
        j.append(&Entry::new(EntryKind::EmergencyStop, "viewer")).unwrap();
        // Make the first two rows a year old.
        j.conn()
            .execute("UPDATE journal SET at_unix_s = at_unix_s - 365 * 86400", [])
            .unwrap();
        j.append(&Entry::new(EntryKind::Audit, "viewer")).unwrap();
        // The writer prunes at start: the old audit row goes, the old e-stop
        // and the new audit row stay.
        let writer = JournalWriter::start(j.clone(), Some(std::time::Duration::from_secs(90 * 86_400))).unwrap();
        writer.durable(
            Entry::new(EntryKind::ControlTaken, "op"),
            std::time::Duration::from_secs(5),
        );
        let kinds: Vec<String> = j
            .entries(None, None, 100)
            .unwrap()
            .into_iter()
            .map(|r| r.kind)
            .collect();
        assert_eq!(kinds, ["emergency_stop", "audit", "control_taken"]);
    }

    #[test]
    fn legacy_manifests_migrate_with_their_ids() {
        let dir = tempfile::tempdir().unwrap();
        let s7 = dir.path().join("sessions/000007");
        std::fs::create_dir_all(&s7).unwrap();
        std::fs::write(
            s7.join("manifest.json"),
            serde_json::to_vec(&manifest(SessionId(7))).unwrap(),
        )
        .unwrap();
        let j = Journal::open(dir.path()).unwrap();
        let sessions = j.sessions::<TestManifest>().unwrap();
        assert_eq!(sessions.len(), 1);
        assert_eq!(sessions[0].1.as_ref().unwrap().id, SessionId(7));
        assert!(s7.join("manifest.json.migrated").exists());
        assert_eq!(
            j.create_session(1.0, "a", &|_| false, manifest).unwrap().id,
            SessionId(8)
        );
    }

    #[test]
    fn ids_with_folders_left_behind_are_skipped() {
        let dir = tempfile::tempdir().unwrap();
        let j = Journal::open(dir.path()).unwrap();
        let taken = |id: SessionId| id.0 <= 3;
        let m = j.create_session(1.0, "alice", &taken, manifest).unwrap();
        assert_eq!(m.id, SessionId(4));
        assert_eq!(
            j.sessions::<TestManifest>().unwrap().len(),
            1,
            "the skipped ids leave no rows"
        );
        assert_eq!(
            j.create_session(2.0, "alice", &taken, manifest).unwrap().id,
            SessionId(5)
        );
        let all = |_: SessionId| true;
        assert!(matches!(
            j.create_session(3.0, "alice", &all, manifest),
            Err(JournalError::IdsTaken { .. })
        ));
    }

    #[test]
    fn pages_run_newest_first_from_a_cursor() {
        let dir = tempfile::tempdir().unwrap();
        let j = Journal::open(dir.path()).unwrap();
        for k in 0..5 {
            j.append(&Entry::new(EntryKind::Audit, format!("caller-{k}"))).unwrap();
        }
        let page = |before| Page {
            limit: 2,
            newest_first: true,
            before,
        };
        let first = j.page(None, Some(EntryKind::Audit), page(None)).unwrap();
        assert_eq!(
            first.iter().map(|r| r.actor.as_str()).collect::<Vec<_>>(),
            ["caller-4", "caller-3"]
        );
        let next = j.page(None, Some(EntryKind::Audit), page(Some(first[1].seq))).unwrap();
        assert_eq!(
            next.iter().map(|r| r.actor.as_str()).collect::<Vec<_>>(),
            ["caller-2", "caller-1"]
        );
    }
}

//! Trial data on disk: `<data>/sessions/<id>/trial-NNN.json` (written
//! atomically: temp file, fsync, rename) and `trial-NNN.mcap` per executed
//! trial. Session manifests live in the journal (`console::journal`).

use std::io::Write as _;
use std::path::{Path, PathBuf};

use crate::ids::SessionId;
use serde::{Deserialize, Serialize};

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("storage I/O failed at {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path} is not valid: {message}")]
    Corrupt { path: PathBuf, message: String },
}

/// Writes `bytes` to `path` so that readers see the old or the new content.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    let io = |source| StoreError::Io {
        path: path.to_path_buf(),
        source,
    };
    let tmp = path.with_extension("tmp");
    {
        let mut f = std::fs::File::create(&tmp).map_err(io)?;
        f.write_all(bytes).map_err(io)?;
        f.sync_all().map_err(io)?;
    }
    std::fs::rename(&tmp, path).map_err(io)?;
    if let Some(dir) = path.parent()
        && let Ok(d) = std::fs::File::open(dir)
    {
        let _ = d.sync_all();
    }
    Ok(())
}

/// The measured data of one trial, enough to replay what the learner saw.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct TrialData {
    pub trial: usize,
    pub times_s: Vec<f64>,
    pub commanded: Vec<Vec<f64>>,
    pub measured_joints: Vec<Vec<f64>>,
    /// `[x, y, z, qx, qy, qz, qw]` per sample, aligned to `times_s`.
    pub measured_poses: Option<Vec<[f64; 7]>>,
    pub mocap_gap: Option<Vec<bool>>,
    pub mocap_frames: usize,
    pub invalid_mocap_frames: usize,
    /// `None` when completed, else why it stopped.
    pub aborted: Option<String>,
}

/// The folder of all sessions.
#[derive(Debug, Clone)]
pub struct SessionStore {
    root: PathBuf,
}

impl SessionStore {
    pub fn open(data_dir: &Path) -> Result<SessionStore, StoreError> {
        let root = data_dir.join("sessions");
        std::fs::create_dir_all(&root).map_err(|source| StoreError::Io {
            path: root.clone(),
            source,
        })?;
        Ok(SessionStore { root })
    }

    pub fn session_dir(&self, id: SessionId) -> PathBuf {
        self.root.join(format!("{id:06}"))
    }
    pub fn trial_mcap(&self, id: SessionId, trial: usize) -> PathBuf {
        self.session_dir(id).join(format!("trial-{trial:03}.mcap"))
    }
    fn trial_json(&self, id: SessionId, trial: usize) -> PathBuf {
        self.session_dir(id).join(format!("trial-{trial:03}.json"))
    }

    pub fn save_trial(&self, id: SessionId, data: &TrialData) -> Result<(), StoreError> {
        let dir = self.session_dir(id);
        std::fs::create_dir_all(&dir).map_err(|source| StoreError::Io {
            path: dir.clone(),
            source,
        })?;
        let bytes = serde_json::to_vec(data).expect("trial data serialises");
        write_atomic(&self.trial_json(id, data.trial), &bytes)
    }

    pub fn load_trial(&self, id: SessionId, trial: usize) -> Result<TrialData, StoreError> {
        let path = self.trial_json(id, trial);
        let text = std::fs::read(&path).map_err(|source| StoreError::Io {
            path: path.clone(),
            source,
        })?;
        serde_json::from_slice(&text).map_err(|e| StoreError::Corrupt {
            path,
            message: e.to_string(),
        })
    }
}

impl From<StoreError> for crate::error::ConsoleError {
    fn from(e: StoreError) -> crate::error::ConsoleError {
        crate::error::ConsoleError::Storage(e.to_string())
    }
}

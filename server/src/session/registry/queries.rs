//! Read models: what plots, CSV, reports and downloads read. They copy what
//! they need under the session's short lock, then read files without it.
//! Every index into stored data is checked.

use std::path::PathBuf;
use std::sync::Arc;

use ilc_core::kinematics::Pose;
use ilc_core::nalgebra::{Quaternion, Translation3, UnitQuaternion};

use super::entry::SessionEntry;
use super::{Result, Sessions, lock};
use crate::error::ConsoleError;
use crate::ids::SessionId;
use crate::plots::PlotData;
use crate::recording::TrialData;
use crate::session::{Manifest, Outcome, TrialView};

impl Sessions {
    pub fn trials(&self, id: SessionId) -> Result<Vec<TrialView>> {
        let entry = self.entry(id)?;
        Ok(lock(&entry.core).manifest.trials.clone())
    }

    fn has_trial(&self, id: SessionId, trial: usize) -> Result<Arc<SessionEntry>> {
        let entry = self.entry(id)?;
        if !lock(&entry.core).manifest.trials.iter().any(|t| t.trial == trial) {
            return Err(ConsoleError::NoTrial { session: id, trial });
        }
        Ok(entry)
    }

    /// A trial's data, the joint names and the reference poses.
    pub fn trial_data(&self, id: SessionId, trial: usize) -> Result<(TrialData, Vec<String>, Vec<Pose>)> {
        let entry = self.has_trial(id, trial)?;
        let names = self.robot.model.joint_names().map(String::from).collect();
        let data = self.store.load_trial(id, trial)?;
        Ok((data, names, entry.reference.poses.clone()))
    }

    /// A trial's MCAP; read-only sessions' recordings too.
    pub fn trial_recording(&self, id: SessionId, trial: usize) -> Result<PathBuf> {
        if !self.has_stored_trial(id, trial)? {
            return Err(ConsoleError::NoTrial { session: id, trial });
        }
        Ok(self.store.trial_mcap(id, trial))
    }

    /// Recorded data for the session's plots: trial 1 against `trial` (by
    /// default the best trial, else the latest evaluated one).
    pub fn plot_data(&self, id: SessionId, trial: Option<usize>) -> Result<PlotData> {
        let entry = self.entry(id)?;
        let (meta, best) = {
            let core = lock(&entry.core);
            (core.manifest.trials.clone(), core.learned.best.map(|b| b.0))
        };
        let model = &self.robot.model;
        let names: Vec<String> = model.joint_names().map(String::from).collect();
        let limits: Vec<(f64, f64)> = model.joints().iter().map(|j| (j.lower, j.upper)).collect();
        if let Some(t) = trial
            && !meta.iter().any(|m| m.trial == t)
        {
            return Err(ConsoleError::NoTrial { session: id, trial: t });
        }
        let poses = |t: usize| -> Result<Option<(usize, Vec<Pose>)>> {
            let data = self.store.load_trial(id, t)?;
            Ok(data.measured_poses.map(|rows| {
                (
                    t,
                    rows.iter()
                        .map(|r| {
                            Pose::from_parts(
                                Translation3::new(r[0], r[1], r[2]),
                                UnitQuaternion::new_normalize(Quaternion::new(r[6], r[3], r[4], r[5])),
                            )
                        })
                        .collect(),
                )
            }))
        };
        let evaluated: Vec<usize> = meta.iter().filter(|m| m.e_norm.is_some()).map(|m| m.trial).collect();
        let shown = trial.or(best).or(evaluated.last().copied());
        let first = if meta.iter().any(|m| m.trial == 1) {
            poses(1)?
        } else {
            None
        };
        let latest = match shown {
            Some(t) => poses(t)?,
            None => None,
        };
        let command = match shown.or(meta.last().map(|m| m.trial)) {
            Some(t) => Some((t, self.store.load_trial(id, t)?.commanded)),
            None => None,
        };
        Ok(PlotData {
            sample_period_s: entry.reference.sample_period_s,
            reference: entry.reference.poses.clone(),
            first,
            latest,
            e_norms: meta.iter().filter_map(|m| m.e_norm.map(|e| (m.trial, e))).collect(),
            command,
            joint_names: names,
            limits,
        })
    }

    /// Whether session `id` (runnable or read-only) recorded `trial`:
    /// checked in place, since a manifest may hold 100 000 task rows and
    /// callers run on the async runtime.
    fn has_stored_trial(&self, id: SessionId, trial: usize) -> Result<bool> {
        let has = |m: &Manifest| m.trials.iter().any(|t| t.trial == trial);
        match self.read_only.get(&id) {
            Some(r) => Ok(has(&r.manifest)),
            None => Ok(has(&lock(&self.entry(id)?.core).manifest)),
        }
    }

    /// The recordings of the completed trials of `ids`, for a calibration.
    pub fn completed_recordings(&self, ids: &[SessionId]) -> Result<Vec<PathBuf>> {
        let mut paths = Vec::new();
        for &id in ids {
            for t in self.view(id)?.trials.iter().filter(|t| t.outcome == Outcome::Completed) {
                let path = self.store.trial_mcap(id, t.trial);
                if path.is_file() {
                    paths.push(path);
                }
            }
        }
        Ok(paths)
    }
}

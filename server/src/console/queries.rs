//! Read models: what plots, CSV, reports and downloads read. They copy what
//! they need under the session's short lock, then read files without it.
//! Every index into stored data is checked.

use std::path::PathBuf;
use std::sync::Arc;

use ilc_core::kinematics::Pose;
use ilc_core::nalgebra::{Quaternion, Translation3, UnitQuaternion};

use std::sync::atomic::{AtomicUsize, Ordering};

use super::core::{Console, Result, lock};
use super::error::ConsoleError;
use crate::recording::TrialData;

/// Plots rendered at once. Each 4096² plot needs about 200 MB (target,
/// read-back and PNG); two keep a burst under half a gigabyte.
pub const MAX_RENDERS: usize = 2;

/// A taken render slot; dropping it frees the slot.
pub struct RenderSlot<'a>(&'a AtomicUsize);

impl Drop for RenderSlot<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

impl Console {
    pub fn trials(&self, id: u64) -> Result<Vec<super::TrialView>> {
        let entry = self.entry(id)?;
        Ok(lock(&entry.core).manifest.trials.clone())
    }

    fn has_trial(&self, id: u64, trial: usize) -> Result<Arc<super::core::SessionEntry>> {
        let entry = self.entry(id)?;
        if !lock(&entry.core).manifest.trials.iter().any(|t| t.trial == trial) {
            return Err(ConsoleError::NoTrial { session: id, trial });
        }
        Ok(entry)
    }

    /// A trial's data, the joint names and the reference poses.
    pub fn trial_data(&self, id: u64, trial: usize) -> Result<(TrialData, Vec<String>, Vec<Pose>)> {
        let entry = self.has_trial(id, trial)?;
        let names = self.robot.model.joint_names().map(String::from).collect();
        let data = self.store.load_trial(id, trial)?;
        Ok((data, names, entry.reference.poses.clone()))
    }

    pub fn trial_recording(&self, id: u64, trial: usize) -> Result<PathBuf> {
        self.has_trial(id, trial)?;
        Ok(self.store.trial_mcap(id, trial))
    }

    /// One of the few render slots, taken before a plot allocates anything,
    /// so a burst of large plots waits its turn or is refused (503) instead
    /// of taking the server's memory.
    pub fn render_slot(&self) -> Result<RenderSlot<'_>> {
        let taken = self.render_slots.fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| {
            (n < MAX_RENDERS).then_some(n + 1)
        });
        match taken {
            Ok(_) => Ok(RenderSlot(&self.render_slots)),
            Err(_) => Err(ConsoleError::Busy(format!(
                "{MAX_RENDERS} plots are rendering; retry in a moment"
            ))),
        }
    }

    /// The warm plot renderer (created on first use).
    pub fn renderer(&self) -> Result<Arc<ilc_plot::Renderer>> {
        let mut r = lock(&self.renderer);
        if r.is_none() {
            *r = Some(ilc_plot::Renderer::new().map(Arc::new).map_err(|e| e.to_string()));
        }
        match r.as_ref().expect("just set") {
            Ok(renderer) => Ok(renderer.clone()),
            Err(e) => Err(ConsoleError::Unavailable(e.clone())),
        }
    }

    /// Recorded data for the session's plots: trial 1 against `trial` (by
    /// default the best trial, else the latest evaluated one).
    pub fn plot_data(&self, id: u64, trial: Option<usize>) -> Result<crate::plots::PlotData> {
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
        Ok(crate::plots::PlotData {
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
}

//! The repeatability floor of a session: measured from its last run of
//! trials that repeated the command unchanged (`repeat` on).

use ilc_core::ilc::{repeatability_floor, tracking_errors};
use serde::Serialize;

use super::replay::record_from;
use super::{Result, Sessions, lock};
use crate::error::ConsoleError;
use crate::ids::SessionId;
use crate::session::Outcome;

/// What `GET /api/sessions/{id}/floor` reports.
#[derive(Debug, Clone, Serialize, PartialEq, utoipa::ToSchema)]
pub struct FloorView {
    #[schema(value_type = u64)]
    pub session: SessionId,
    /// The repeats it was measured from.
    pub trials: Vec<usize>,
    /// e_norm of the non-repeatable error: what learning cannot go below.
    pub floor_e_norm: f64,
    /// e_norm of the error every repeat shares: what learning removes.
    pub repeatable_e_norm: f64,
    pub per_repeat_e_norm: Vec<f64>,
    /// Samples tracked in every repeat.
    pub samples: usize,
}

impl Sessions {
    /// The floor from the session's last run of completed repeat trials (at least 2).
    pub fn session_floor(&self, id: SessionId) -> Result<FloorView> {
        let entry = self.entry(id)?;
        let manifest = lock(&entry.core).manifest.clone();
        let mut spec = manifest.initial.clone();
        let mut block: Vec<usize> = Vec::new();
        for meta in &manifest.trials {
            for c in manifest.changes.iter().filter(|c| c.before_trial == meta.trial) {
                c.change.apply_to(&mut spec);
                if !spec.repeat {
                    block.clear();
                }
            }
            if spec.repeat && meta.outcome == Outcome::Completed {
                block.push(meta.trial);
            }
        }
        if block.len() < 2 {
            return Err(ConsoleError::Floor(format!(
                "{} completed repeat trial(s) in the last run; set `repeat` and run at least 2",
                block.len()
            )));
        }
        let reference = &entry.reference.poses;
        let mut errors = Vec::with_capacity(block.len());
        for &trial in &block {
            let data = self.store.load_trial(id, trial)?;
            // The trial's poses exactly as replay rebuilds them.
            let Some(aligned) = record_from(&data, Outcome::Completed).poses else {
                errors.push(Vec::new());
                continue;
            };
            let n = aligned.poses.len().min(reference.len());
            errors.push(
                tracking_errors(&reference[..n], &aligned.poses[..n])
                    .into_iter()
                    .zip(&aligned.gap)
                    .map(|(e, &g)| (!g).then_some(e))
                    .collect::<Vec<_>>(),
            );
        }
        let f = repeatability_floor(&errors).map_err(|e| ConsoleError::Floor(e.to_string()))?;
        Ok(FloorView {
            session: id,
            trials: block,
            floor_e_norm: f.e_norm,
            repeatable_e_norm: f.repeatable_e_norm,
            per_repeat_e_norm: f.per_repeat,
            samples: f.samples,
        })
    }
}

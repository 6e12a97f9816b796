//! Rebuilding sessions from their records: the reference a task names,
//! the bounds a stored session must still meet, the replay of its trials,
//! and the recovery of a trial the console was running when it stopped.

use std::sync::{Arc, Mutex};

use ilc_core::tasks::Trajectory;

use super::entry::{LearnerView, SessionCore, SessionEntry};
use super::replay::{pose_row, record_from};
use super::{ModelFor, Result, Sessions, lock};
use crate::control::{ExecOptions, Fault, TrialRecord};
use crate::error::ConsoleError;
use crate::journal::{Entry, EntryKind};
use crate::learning::{Learner, custom_task, load_task};
use crate::mocap::{MocapFrame, align_to_timeline};
use crate::recording::{Recovered, TrialData, recover};
use crate::session::{
    InFlight, Manifest, Outcome, Phase, TaskSpec, TrialMeta, check_points, settings_from, validate_spec,
};

impl Sessions {
    /// The reference trajectory a task names, at the control rate.
    pub(super) fn reference(&self, task: &TaskSpec) -> Result<Trajectory> {
        match task {
            TaskSpec::Builtin { name } => load_task(&self.robot, name, self.rate_hz)
                .map(|(t, _)| t)
                .map_err(|e| ConsoleError::invalid("task", e)),
            TaskSpec::Custom { points, .. } => {
                custom_task(points, self.rate_hz).map_err(|e| ConsoleError::invalid("points", e))
            }
        }
    }

    /// The bounds a new session must meet, checked on a stored one without
    /// building anything large from it.
    pub(super) fn check_bounds(&self, manifest: &Manifest) -> Result<()> {
        let samples = match &manifest.task {
            TaskSpec::Custom { points, .. } => {
                check_points(&self.limits, points)?;
                // The samples the task resamples to, without resampling it.
                match (points.first(), points.last()) {
                    (Some(a), Some(b)) => ((b[0] - a[0]) * self.rate_hz).floor().max(0.0) as usize + 1,
                    _ => 0,
                }
            }
            builtin => self.reference(builtin)?.len(),
        };
        validate_spec(&manifest.current, self.rate_hz, samples)
    }

    /// Replays a stored session's trials into a fresh learner.
    pub(super) fn restore(&self, mut manifest: Manifest, model_for: ModelFor<'_>) -> Result<SessionEntry> {
        if let Some(f) = manifest.in_flight.take() {
            self.recover_in_flight(&mut manifest, f)?;
        }
        let model = model_for(manifest.model)?;
        let reference = self.reference(&manifest.task)?;
        let learning = self.replay(&manifest, &model, &reference)?;
        let learned = LearnerView::of(&learning);
        let phase = match learned.stopped {
            Some(r) => Phase::Converged(r),
            None => Phase::Ready,
        };
        Ok(SessionEntry {
            write: Mutex::new(()),
            core: Mutex::new(SessionCore {
                manifest,
                phase,
                learned,
            }),
            learner: Mutex::new(learning),
            reference: Arc::new(reference),
            model,
        })
    }

    /// The learner after every recorded trial and settings change.
    fn replay(
        &self,
        manifest: &Manifest,
        model: &crate::config::LoadedRobot,
        reference: &Trajectory,
    ) -> Result<Learner> {
        let mut learning = Learner::new(model.solver(), reference.clone(), settings_from(&manifest.initial))
            .map_err(|e| ConsoleError::Internal(e.to_string()))?;
        let mut spec = manifest.initial.clone();
        for meta in &manifest.trials {
            for c in manifest.changes.iter().filter(|c| c.before_trial == meta.trial) {
                c.change.apply(&mut spec, &mut learning)?;
            }
            let planned = learning.plan().map_err(|e| ConsoleError::PlanRefused(e.to_string()))?;
            let record = match self.store.load_trial(manifest.id, meta.trial) {
                Ok(data) => record_from(&data, meta.outcome),
                // A trial that failed before its data reached the disk.
                Err(_) if meta.outcome == Outcome::Failed => TrialRecord::failed(Fault::Recorded("no data".into())),
                Err(e) => return Err(e.into()),
            };
            learning
                .complete(&planned, &record, meta.learn_despite_gaps)
                .map_err(|e| ConsoleError::Internal(e.to_string()))?;
        }
        let next = manifest.trials.len() + 1;
        for c in manifest.changes.iter().filter(|c| c.before_trial >= next) {
            c.change.apply(&mut spec, &mut learning)?;
        }
        Ok(learning)
    }

    /// Replays a session's learner from its manifest (after a failed commit).
    pub(super) fn rebuild_learner(&self, entry: &SessionEntry, manifest: &Manifest) -> Result<()> {
        let rebuilt = self.replay(manifest, &entry.model, &entry.reference)?;
        *lock(&entry.learner) = rebuilt;
        Ok(())
    }

    /// Books a trial that was running when the console died, listed as
    /// `interrupted`. A data file the bookkeeping already wrote (it is
    /// written whole or not at all) is kept as it is, poses and all;
    /// otherwise the recording is repaired and read back.
    fn recover_in_flight(&self, manifest: &mut Manifest, f: InFlight) -> Result<()> {
        if let Ok(data) = self.store.load_trial(manifest.id, f.trial)
            && data.trial == f.trial
        {
            let reason = "interrupted: the console stopped while booking the trial; its data were kept".to_string();
            return self.book_interrupted(manifest, f, &data, reason, serde_json::json!({"data_file_kept": true}));
        }
        let path = self.store.trial_mcap(manifest.id, f.trial);
        let recovered = if path.exists() {
            recover(&path)?
        } else {
            Recovered {
                messages: 0,
                samples: Vec::new(),
                times_s: Vec::new(),
                mocap_frames: Vec::new(),
                was_complete: false,
            }
        };
        let reason = "interrupted: the console stopped during the trial".to_string();
        let times_s = recovered.times_s.clone();
        // The raw frames the recording kept, aligned as the trial would have
        // (both on the console's clock).
        let frames: Vec<MocapFrame> = recovered
            .mocap_frames
            .iter()
            .map(|&(capture_time_s, pose)| MocapFrame { capture_time_s, pose })
            .collect();
        let aligned = align_to_timeline(&frames, &times_s, ExecOptions::default().max_mocap_bracket_s);
        let data = TrialData {
            trial: f.trial,
            times_s,
            commanded: recovered.samples.iter().map(|s| s.1.clone()).collect(),
            measured_joints: recovered.samples.iter().map(|s| s.2.clone()).collect(),
            measured_poses: aligned.as_ref().map(|a| a.poses.iter().map(pose_row).collect()),
            mocap_gap: aligned.as_ref().map(|a| a.gap.clone()),
            mocap_frames: frames.len(),
            invalid_mocap_frames: frames.iter().filter(|f| f.pose.is_none()).count(),
            aborted: Some(reason.clone()),
        };
        self.store.save_trial(manifest.id, &data)?;
        let detail = serde_json::json!({
            "messages_recovered": recovered.messages,
            "mocap_frames_recovered": frames.len(),
            "tracked_mocap_frames_recovered": frames.iter().filter(|f| f.pose.is_some()).count(),
        });
        self.book_interrupted(manifest, f, &data, reason, detail)
    }

    /// Lists an interrupted trial in `manifest` and journals it.
    fn book_interrupted(
        &self,
        manifest: &mut Manifest,
        f: InFlight,
        data: &TrialData,
        reason: String,
        mut detail: serde_json::Value,
    ) -> Result<()> {
        let samples = data.times_s.len();
        let poses = data.measured_poses.as_ref().map_or(0, Vec::len);
        manifest.trials.push(TrialMeta {
            trial: f.trial,
            approved_by: f.approved_by.clone(),
            approved_at_unix_s: f.approved_at_unix_s,
            plan_id: Some(f.plan_id.clone()),
            outcome: Outcome::Interrupted,
            abort_reason: Some(reason),
            learned_from: false,
            learn_despite_gaps: f.learn_despite_gaps,
            e_norm: None,
            max_position_error_m: None,
            max_orientation_error_rad: None,
            ik_seconds: 0.0,
            ik_failures: 0,
            mocap_gap_fraction: 1.0,
            samples,
            recording_error: None,
        });
        detail["approved_by"] = serde_json::json!(f.approved_by);
        detail["plan_id"] = serde_json::json!(f.plan_id);
        detail["samples_recovered"] = serde_json::json!(samples);
        detail["poses_recovered"] = serde_json::json!(poses);
        let entry = Entry::new(EntryKind::TrialInterrupted, "console")
            .session(manifest.id)
            .trial(f.trial)
            .detail(detail);
        self.journal.commit(manifest, &entry)?;
        tracing::warn!(
            session = %manifest.id,
            trial = f.trial,
            samples,
            poses,
            "recovered a trial the console was running when it stopped"
        );
        Ok(())
    }
}

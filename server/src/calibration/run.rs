//! One calibration: fit on the training recordings, check on the held-out
//! ones, advise postures.

use std::time::Instant;

use ilc_core::calibration::{
    Calibration, CalibrationSample, CalibrationSettings, Corrections, PostureReport, ResidualStats, advise_postures,
    calibrate, residual_stats,
};
use ilc_core::kinematics::RobotModel;
use ilc_core::random::Rng;

use super::data::RecordingSamples;
use super::error::CalibrationError;

/// What to run, besides the solver's own settings.
#[derive(Debug, Clone)]
pub struct CalibrationJob {
    pub settings: CalibrationSettings,
    /// Every `holdout_every`-th recording (the 4th, 8th, … in name order) is
    /// held out of the fit and used to check it; 0 holds none out.
    pub holdout_every: usize,
    /// Postures to advise at most.
    pub advice_postures: usize,
    /// Seed of the candidate postures the advice chooses from.
    pub seed: u64,
}

impl Default for CalibrationJob {
    fn default() -> Self {
        CalibrationJob {
            settings: CalibrationSettings::default(),
            holdout_every: 4,
            advice_postures: 5,
            seed: 1,
        }
    }
}

/// One recording's part in the calibration.
#[derive(Debug, Clone)]
pub struct RecordingUse {
    pub path: std::path::PathBuf,
    pub task: Option<String>,
    pub held_out: bool,
    pub samples: usize,
    pub before: ResidualStats,
    pub after: ResidualStats,
}

#[derive(Debug, Clone)]
pub struct CalibrationOutcome {
    pub calibration: Calibration,
    pub recordings: Vec<RecordingUse>,
    /// On the held-out recordings, with the nominal and the calibrated model.
    pub held_out_before: Option<ResidualStats>,
    pub held_out_after: Option<ResidualStats>,
    pub postures: PostureReport,
    /// Wall time of the fit and the checks (s).
    pub seconds: f64,
}

/// Candidate postures: the reference pose moved by up to ±0.6 rad (or
/// half the range) per joint, inside the limits.
fn candidates(model: &RobotModel, count: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Rng::derive(seed, "calibration/postures");
    (0..count)
        .map(|_| {
            model
                .joints()
                .iter()
                .zip(model.reference())
                .map(|(j, &r)| {
                    let lo = j.lower.max(r - 0.6);
                    let hi = j.upper.min(r + 0.6);
                    if hi > lo { rng.range(lo, hi) } else { r }
                })
                .collect()
        })
        .collect()
}

/// Calibrates `model` from `recordings`.
pub fn run_calibration(
    model: &RobotModel,
    recordings: &[RecordingSamples],
    job: &CalibrationJob,
) -> Result<CalibrationOutcome, CalibrationError> {
    let started = Instant::now();
    let held_out =
        |i: usize| job.holdout_every > 0 && recordings.len() > 1 && (i + 1).is_multiple_of(job.holdout_every);
    let mut training: Vec<CalibrationSample> = Vec::new();
    let mut validation: Vec<CalibrationSample> = Vec::new();
    for (i, r) in recordings.iter().enumerate() {
        if held_out(i) {
            validation.extend(r.samples.iter().cloned());
        } else {
            training.extend(r.samples.iter().cloned());
        }
    }
    let calibration = calibrate(model, &training, &job.settings)?;
    let nominal = Corrections::none(model.dof());
    let (held_out_before, held_out_after) = if validation.is_empty() {
        (None, None)
    } else {
        (
            Some(residual_stats(model, &nominal, &validation)),
            Some(residual_stats(model, &calibration.corrections, &validation)),
        )
    };
    let uses = recordings
        .iter()
        .enumerate()
        .map(|(i, r)| RecordingUse {
            path: r.path.clone(),
            task: r.task.clone(),
            held_out: held_out(i),
            samples: r.samples.len(),
            before: residual_stats(model, &nominal, &r.samples),
            after: residual_stats(model, &calibration.corrections, &r.samples),
        })
        .collect();
    let postures = advise_postures(
        model,
        &calibration,
        &candidates(model, 400, job.seed),
        job.advice_postures,
    );
    Ok(CalibrationOutcome {
        calibration,
        recordings: uses,
        held_out_before,
        held_out_after,
        postures,
        seconds: started.elapsed().as_secs_f64(),
    })
}

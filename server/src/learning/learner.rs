//! The learner: plan a command, learn from its trial, decide when to stop.
//! It wraps the core's law state (`ilc_core::ilc::Learner`, here `LawState`)
//! with the IK, the filter and the stop rule.

use std::time::Instant;

use super::defaults;
use ilc_core::filter::{FilterError, ZeroPhaseFilter};
use ilc_core::ik::{Ik, IkError, IkStatus, IkTrajectory};
use ilc_core::ilc::{
    Gain, LawKind, LearnError, Learner as LawState, StopReason, StopRule, StopTracker, TrialMetrics, TrialUpdate,
};
use ilc_core::kinematics::Pose;
use ilc_core::tasks::Trajectory;

use crate::control::{TrialOutcome, TrialRecord};

/// The zero-phase filter's settings (the paper's by default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterSettings {
    pub enabled: bool,
    pub order: usize,
    pub cutoff_hz: f64,
    pub padlen: usize,
}

impl Default for FilterSettings {
    fn default() -> Self {
        FilterSettings {
            enabled: true,
            order: 2,
            cutoff_hz: 1.0,
            padlen: 120,
        }
    }
}

impl FilterSettings {
    /// The paper's filter at another cutoff; 0 Hz turns filtering off.
    pub fn with_cutoff(cutoff_hz: f64) -> FilterSettings {
        FilterSettings {
            enabled: cutoff_hz != 0.0,
            cutoff_hz: if cutoff_hz == 0.0 {
                FilterSettings::default().cutoff_hz
            } else {
                cutoff_hz
            },
            ..FilterSettings::default()
        }
    }

    pub fn build(&self, rate_hz: f64) -> Result<Option<ZeroPhaseFilter>, FilterError> {
        if !self.enabled {
            return Ok(None);
        }
        ZeroPhaseFilter::new(self.order, self.cutoff_hz, rate_hz, self.padlen).map(Some)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct LearnerSettings {
    pub law: LawKind,
    pub gain: Gain,
    pub filter: FilterSettings,
    pub stop: StopRule,
    /// Trials with a larger fraction of mocap gaps are not learned from.
    pub max_gap_fraction: f64,
}

impl Default for LearnerSettings {
    /// The paper's law, gain and filter; the stop rule of `defaults`.
    fn default() -> Self {
        LearnerSettings {
            law: defaults::LAW,
            gain: Gain::uniform(defaults::LAW.default_gain()).expect("the default gain is valid"),
            filter: FilterSettings::default(),
            stop: defaults::stop_rule(defaults::PATIENCE, defaults::MAX_TRIALS, None),
            max_gap_fraction: defaults::MAX_GAP_FRACTION,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error(
        "the path is unreachable: IK failed at {failed} of {total} samples (first at t = {first_time_s:.3} s, {worst_m:.4} m / {worst_rad:.4} rad off)"
    )]
    Unreachable {
        failed: usize,
        total: usize,
        first_time_s: f64,
        worst_m: f64,
        worst_rad: f64,
    },
    #[error(transparent)]
    Ik(#[from] IkError),
    #[error(transparent)]
    Learn(#[from] LearnError),
    #[error(transparent)]
    Filter(#[from] FilterError),
}

/// A command ready for execution (or for an operator's approval).
#[derive(Debug, Clone)]
pub struct PlannedCommand {
    /// The trial this command is for (1-based).
    pub trial: usize,
    pub desired: Vec<Pose>,
    pub ik: IkTrajectory,
    pub ik_seconds: f64,
}

impl PlannedCommand {
    pub fn joints(&self) -> Vec<Vec<f64>> {
        self.ik.joints()
    }

    /// The id an approval of exactly this command names.
    pub fn plan_id(&self) -> PlanId {
        PlanId::of(self.trial, &self.joints())
    }
}

/// The hash of one exact joint command: what an approval is bound to.
#[derive(Debug, Clone, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
#[serde(transparent)]
pub struct PlanId(String);

impl PlanId {
    /// SHA-256 over the trial number and every joint value's bits.
    pub fn of(trial: usize, joints: &[Vec<f64>]) -> PlanId {
        use sha2::{Digest, Sha256};
        let mut h = Sha256::new();
        h.update((trial as u64).to_le_bytes());
        for row in joints {
            h.update((row.len() as u64).to_le_bytes());
            for v in row {
                h.update(v.to_bits().to_le_bytes());
            }
        }
        PlanId(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
    }
}

impl PlanId {
    /// A plan id as a client sent it, to compare with the pending one.
    pub fn parse(text: &str) -> PlanId {
        PlanId(text.to_string())
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for PlanId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// One executed trial as the session saw it.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialSummary {
    pub trial: usize,
    pub metrics: Option<TrialMetrics>,
    pub ik_seconds: f64,
    pub ik_failures: usize,
    pub mocap_gap_fraction: f64,
    pub learned_from: bool,
    pub outcome: TrialOutcome,
}

pub struct Learner {
    ik: Ik,
    learner: LawState,
    settings: LearnerSettings,
    stop: StopTracker,
    reference: Trajectory,
    trials: Vec<TrialSummary>,
    commands: Vec<Vec<Vec<f64>>>,
    stopped: Option<StopReason>,
    last_update: Option<TrialUpdate>,
    /// Repeat the command unchanged: trials are evaluated, not learned from
    /// (how the repeatability floor is measured).
    repeating: bool,
}

impl Learner {
    pub fn new(ik: Ik, reference: Trajectory, settings: LearnerSettings) -> Result<Learner, PlanError> {
        let filter = settings.filter.build(1.0 / reference.sample_period_s)?;
        if let Some(f) = &filter
            && reference.len() <= f.padlen
        {
            return Err(FilterError::TooShort {
                len: reference.len(),
                padlen: f.padlen,
            }
            .into());
        }
        let learner = LawState::new(reference.poses.clone(), settings.law, settings.gain, filter)?;
        Ok(Learner {
            ik,
            learner,
            stop: StopTracker::new(settings.stop),
            settings,
            reference,
            trials: Vec::new(),
            commands: Vec::new(),
            stopped: None,
            last_update: None,
            repeating: false,
        })
    }

    pub fn reference(&self) -> &Trajectory {
        &self.reference
    }
    pub fn settings(&self) -> &LearnerSettings {
        &self.settings
    }
    pub fn trials(&self) -> &[TrialSummary] {
        &self.trials
    }
    pub fn stopped(&self) -> Option<StopReason> {
        self.stopped
    }
    /// The ILC convergence check of the next update on the dynamics
    /// identified from the trials so far (`unknown` before two).
    pub fn convergence(&self) -> ilc_core::ilc::Convergence {
        self.learner.convergence(1.0 / self.reference.sample_period_s)
    }

    pub fn ik(&self) -> &Ik {
        &self.ik
    }
    /// Best learned-from trial (1-based) and its e_norm.
    pub fn best(&self) -> Option<(usize, f64)> {
        self.stop.best().map(|(i, e)| (self.learned_trial_numbers()[i - 1], e))
    }
    fn learned_trial_numbers(&self) -> Vec<usize> {
        self.trials.iter().filter(|t| t.learned_from).map(|t| t.trial).collect()
    }
    /// The joint command of trial `trial` (1-based).
    pub fn command(&self, trial: usize) -> Option<&Vec<Vec<f64>>> {
        self.commands.get(trial.checked_sub(1)?)
    }
    /// The learned command: the best trial's joints.
    pub fn learned_command(&self) -> Option<&Vec<Vec<f64>>> {
        self.best().and_then(|(t, _)| self.command(t))
    }

    /// What the last completed trial taught the learner (errors, filtered
    /// errors, step), when it was learned from.
    pub fn last_update(&self) -> Option<&TrialUpdate> {
        self.last_update.as_ref()
    }

    /// Changes law, gain or filter between trials; learning continues from
    /// the current desired trajectory.
    pub fn set_gain(&mut self, gain: Gain) {
        self.settings.gain = gain;
        self.learner.set_gain(gain);
    }
    /// A new stop rule; a session that had stopped may go on.
    pub fn set_stop_rule(&mut self, stop: StopRule) {
        self.settings.stop = stop;
        self.stop.set_rule(stop);
        self.stopped = None;
    }
    pub fn set_law(&mut self, law: LawKind) {
        self.settings.law = law;
        self.learner.set_law(law);
    }
    pub fn set_filter(&mut self, filter: FilterSettings) -> Result<(), FilterError> {
        let built = filter.build(1.0 / self.reference.sample_period_s)?;
        self.settings.filter = filter;
        self.learner.set_filter(built);
        Ok(())
    }

    /// While repeating, every trial runs the same desired trajectory and
    /// nothing is learned; the stop rule does not count the trials.
    pub fn set_repeating(&mut self, repeating: bool) {
        self.repeating = repeating;
    }
    pub fn repeating(&self) -> bool {
        self.repeating
    }

    /// Plans the next trial: IK of the learner's desired trajectory. The first
    /// trial refuses an unreachable path; later ones report IK failures in
    /// the command so that the operator sees them.
    pub fn plan(&mut self) -> Result<PlannedCommand, PlanError> {
        let desired = self.learner.desired();
        let started = Instant::now();
        let ik = self.ik.solve_trajectory(&desired)?;
        let ik_seconds = started.elapsed().as_secs_f64();
        let failures = ik.failures();
        if self.trials.is_empty() && failures.iter().any(|&i| ik.samples[i].status == IkStatus::Infeasible) {
            let worst =
                |f: fn(&ilc_core::ik::IkSample) -> f64| failures.iter().map(|&i| f(&ik.samples[i])).fold(0.0, f64::max);
            return Err(PlanError::Unreachable {
                failed: failures.len(),
                total: ik.samples.len(),
                first_time_s: self.reference.time_s(failures[0]),
                worst_m: worst(|s| s.position_error_m()),
                worst_rad: worst(|s| s.orientation_error_rad()),
            });
        }
        Ok(PlannedCommand {
            trial: self.trials.len() + 1,
            desired,
            ik,
            ik_seconds,
        })
    }

    /// Records an executed trial and learns from it when it is usable (or
    /// `force_learn` overrides the mocap-gap check).
    pub fn complete(
        &mut self,
        planned: &PlannedCommand,
        record: &TrialRecord,
        force_learn: bool,
    ) -> Result<&TrialSummary, PlanError> {
        let gap_fraction = record.poses.as_ref().map(|p| p.gap_fraction()).unwrap_or(1.0);
        let full = record.completed() && record.times_s.len() == self.reference.len();
        let usable = !self.repeating
            && full
            && record.poses.is_some()
            && (gap_fraction <= self.settings.max_gap_fraction || force_learn);
        let mut metrics = None;
        self.last_update = None;
        if full && let Some(poses) = &record.poses {
            if usable {
                let update = self.learner.update(&poses.poses)?;
                metrics = Some(update.metrics);
                self.last_update = Some(update);
            } else {
                metrics = Some(self.learner.evaluate(&poses.poses)?.0);
            }
        }
        self.commands.push(planned.joints());
        self.trials.push(TrialSummary {
            trial: planned.trial,
            metrics,
            ik_seconds: planned.ik_seconds,
            ik_failures: planned.ik.failures().len(),
            mocap_gap_fraction: gap_fraction,
            learned_from: usable,
            outcome: record.outcome.clone(),
        });
        if usable {
            let e = metrics.expect("usable trials have metrics").e_norm;
            self.stopped = self.stop.observe(e);
        }
        Ok(self.trials.last().expect("just pushed"))
    }
}

//! The learning laws.
//!
//! The desired trajectory is kept as an offset from the reference per sample,
//! `d(j) = X_des(j) ⊖ X_ref(j)` (position difference and rotation vector, the
//! product's pose error), so both laws are plain vector updates:
//!
//! - [`LawKind::Paper`], eq. (6): `d ← d + Γ·filter(e)`.
//! - [`LawKind::Secant`]: `d ← d + Γ·Ĝ⁻¹·filter(e)`, where Ĝ is the task-space
//!   map of eq. (7), `ΔX_act ≈ G·ΔX_des`, estimated by regularised least
//!   squares from the trials already run (every sample of every pair of
//!   consecutive trials is one equation). Before two trials exist Ĝ = I. With
//!   the filter removing the noise, this allows Γ = 1: a Newton-like step
//!   that cancels the error the plant actually produces instead of 30 % of it.
//!   A full step also passes each trial's non-repeatable error (noise,
//!   drift) straight into the next command, so once a trial improves e_norm
//!   by less than [`SECANT_FAST_RATIO`] the step is halved, down to
//!   [`SECANT_MIN_STEP`]: fast while the error is systematic, averaging once
//!   it is mostly noise.

use nalgebra::{Matrix6, UnitQuaternion, Vector3, Vector6};

use super::convergence::{Convergence, Operator, check};
use super::dynamics::{Dynamics, TrialSignals, identify};
use super::gain::Gain;
use super::metrics::{TrialMetrics, tracking_errors};
use crate::filter::{FilterError, ZeroPhaseFilter};
use crate::kinematics::{Pose, pose_error};

/// Which learning law to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LawKind {
    Paper,
    Secant,
}

impl LawKind {
    pub const ALL: [LawKind; 2] = [LawKind::Paper, LawKind::Secant];

    pub fn as_str(self) -> &'static str {
        match self {
            LawKind::Paper => "paper",
            LawKind::Secant => "secant",
        }
    }
    pub fn parse(name: &str) -> Option<LawKind> {
        LawKind::ALL.into_iter().find(|k| k.as_str() == name)
    }
    /// The gain each law is meant to run with: the paper's 0.3, or a full step.
    pub fn default_gain(self) -> f64 {
        match self {
            LawKind::Paper => 0.3,
            LawKind::Secant => 1.0,
        }
    }
}

/// A law's name that no law has.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("no learning law is called `{0}` (`paper` or `secant`)")]
pub struct UnknownLaw(pub String);

impl std::str::FromStr for LawKind {
    type Err = UnknownLaw;
    fn from_str(name: &str) -> Result<LawKind, UnknownLaw> {
        LawKind::parse(name).ok_or_else(|| UnknownLaw(name.to_string()))
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LearnError {
    #[error("trial has {got} measured samples, the trajectory has {expected}")]
    LengthMismatch { expected: usize, got: usize },
    #[error("filtering the tracking error failed: {0}")]
    Filter(#[from] FilterError),
    #[error("the reference trajectory is empty")]
    EmptyReference,
}

/// `X_ref ⊕ d`: position added, rotation vector applied on the left (base frame).
pub fn compose(reference: &Pose, offset: &Vector6<f64>) -> Pose {
    let mut p = *reference;
    p.translation.vector += offset.fixed_rows::<3>(0);
    p.rotation = UnitQuaternion::from_scaled_axis(Vector3::new(offset[3], offset[4], offset[5])) * reference.rotation;
    p
}

/// `X ⊖ X_ref`, the inverse of [`compose`].
pub fn offset_from(reference: &Pose, pose: &Pose) -> Vector6<f64> {
    pose_error(pose, reference)
}

/// What one trial taught the learner.
#[derive(Debug, Clone)]
pub struct TrialUpdate {
    pub metrics: TrialMetrics,
    /// Raw `e = X_ref − X_act` per sample.
    pub errors: Vec<Vector6<f64>>,
    /// `filter(e)` per sample (equal to `errors` when filtering is off).
    pub filtered: Vec<Vector6<f64>>,
    /// The change applied to the desired offsets.
    pub step: Vec<Vector6<f64>>,
    /// Ĝ used by the secant law for this step.
    pub model_gain: Option<Matrix6<f64>>,
}

/// One trial's offsets `X_des − X_ref` and filtered errors, per sample.
type TrialPair = (Vec<Vector6<f64>>, Vec<Vector6<f64>>);

/// Secant-law memory: the previous trial's offsets and filtered errors, and
/// the accumulated normal equations of `Δa = G·Δd`.
#[derive(Debug, Clone)]
struct SecantState {
    previous: Option<TrialPair>,
    s_ad: Matrix6<f64>,
    s_dd: Matrix6<f64>,
    step_scale: f64,
    last_e_norm: Option<f64>,
}

impl Default for SecantState {
    fn default() -> Self {
        SecantState {
            previous: None,
            s_ad: Matrix6::zeros(),
            s_dd: Matrix6::zeros(),
            step_scale: 1.0,
            last_e_norm: None,
        }
    }
}

/// A trial that cuts e_norm by less than this factor is near the noise floor.
pub const SECANT_FAST_RATIO: f64 = 4.0;
/// Smallest step scale of the secant law (the paper's γ).
pub const SECANT_MIN_STEP: f64 = 0.3;

/// Ridge towards Ĝ = I, relative to each axis' own excitation.
const SECANT_RIDGE: f64 = 0.02;
/// Ĝ with a singular value outside this band is not trusted; Ĝ = I is used.
const SECANT_SINGULAR_BAND: (f64, f64) = (0.25, 4.0);

/// The learner: desired trajectory, law, gain and filter.
#[derive(Debug, Clone)]
pub struct Learner {
    law: LawKind,
    gain: Gain,
    filter: Option<ZeroPhaseFilter>,
    reference: Vec<Pose>,
    offsets: Vec<Vector6<f64>>,
    secant: SecantState,
    trials: usize,
    /// The last [`HISTORY_TRIALS`] learned trials as identification needs
    /// them: (commanded offsets, measured offsets `X_act ⊖ X_ref`).
    history: std::collections::VecDeque<LearnedTrial>,
    /// The static model the secant law last divided by.
    last_model: Option<Matrix6<f64>>,
}

/// One learned trial's (commanded offsets, measured offsets).
type LearnedTrial = (Vec<Vector6<f64>>, Vec<Vector6<f64>>);

/// Trials kept for identifying the dynamics (the newest; a servo's answer
/// to the latest changes of command is what the next trial meets).
pub const HISTORY_TRIALS: usize = 4;

impl Learner {
    /// Starts at `X_des⁰ = X_ref`.
    pub fn new(
        reference: Vec<Pose>,
        law: LawKind,
        gain: Gain,
        filter: Option<ZeroPhaseFilter>,
    ) -> Result<Learner, LearnError> {
        if reference.is_empty() {
            return Err(LearnError::EmptyReference);
        }
        let offsets = vec![Vector6::zeros(); reference.len()];
        Ok(Learner {
            law,
            gain,
            filter,
            reference,
            offsets,
            secant: SecantState::default(),
            trials: 0,
            history: std::collections::VecDeque::new(),
            last_model: None,
        })
    }

    pub fn law(&self) -> LawKind {
        self.law
    }
    pub fn gain(&self) -> Gain {
        self.gain
    }
    pub fn filter(&self) -> Option<&ZeroPhaseFilter> {
        self.filter.as_ref()
    }
    pub fn reference(&self) -> &[Pose] {
        &self.reference
    }
    /// Trials learned from so far.
    pub fn trials(&self) -> usize {
        self.trials
    }
    pub fn set_gain(&mut self, gain: Gain) {
        self.gain = gain;
    }
    pub fn set_filter(&mut self, filter: Option<ZeroPhaseFilter>) {
        self.filter = filter;
    }
    pub fn set_law(&mut self, law: LawKind) {
        self.law = law;
    }

    /// The servo's dynamics identified from the trials learned from so far
    /// (their commanded and measured offsets), sampled at `rate_hz`.
    pub fn dynamics(&self, rate_hz: f64) -> Dynamics {
        let trials: Vec<TrialSignals<'_>> = self
            .history
            .iter()
            .map(|(commanded, measured)| TrialSignals { commanded, measured })
            .collect();
        identify(&trials, rate_hz)
    }

    /// The convergence check of the next update, this law with its gain
    /// and filter, on the identified dynamics.
    pub fn convergence(&self, rate_hz: f64) -> Convergence {
        let dynamics = self.dynamics(rate_hz);
        let gain = self.gain.values();
        let filter = self.filter.as_ref();
        let op = match self.law {
            LawKind::Paper => Operator::Paper { gain, filter },
            LawKind::Secant => Operator::Secant {
                gain,
                step_scale: self.secant.step_scale,
                static_gain: std::array::from_fn(|k| self.last_model.map_or(1.0, |g| g[(k, k)])),
                filter,
            },
        };
        check(&dynamics, &op)
    }

    /// The desired offsets `X_des ⊖ X_ref` for the next trial.
    pub fn offsets(&self) -> &[Vector6<f64>] {
        &self.offsets
    }

    /// The desired tool trajectory `X_des` for the next trial.
    pub fn desired(&self) -> Vec<Pose> {
        self.reference
            .iter()
            .zip(&self.offsets)
            .map(|(r, d)| compose(r, d))
            .collect()
    }

    /// Judges a trial without learning from it (e.g. one the operator excluded).
    pub fn evaluate(&self, measured: &[Pose]) -> Result<(TrialMetrics, Vec<Vector6<f64>>), LearnError> {
        self.check_len(measured.len())?;
        let errors = tracking_errors(&self.reference, measured);
        Ok((TrialMetrics::from_errors(&errors), errors))
    }

    fn check_len(&self, got: usize) -> Result<(), LearnError> {
        if got != self.reference.len() {
            return Err(LearnError::LengthMismatch {
                expected: self.reference.len(),
                got,
            });
        }
        Ok(())
    }

    fn filtered(&self, errors: &[Vector6<f64>]) -> Result<Vec<Vector6<f64>>, LearnError> {
        let Some(filter) = &self.filter else {
            return Ok(errors.to_vec());
        };
        let mut out = vec![Vector6::zeros(); errors.len()];
        for k in 0..6 {
            let column: Vec<f64> = errors.iter().map(|e| e[k]).collect();
            for (o, v) in out.iter_mut().zip(filter.apply(&column)?) {
                o[k] = v;
            }
        }
        Ok(out)
    }

    /// Learns from the trial just run with [`Learner::desired`]: computes its
    /// errors and metrics and moves `X_des` for the next trial.
    pub fn update(&mut self, measured: &[Pose]) -> Result<TrialUpdate, LearnError> {
        let (metrics, errors) = self.evaluate(measured)?;
        let filtered = self.filtered(&errors)?;
        let mut gamma = Vector6::from(self.gain.values());
        let model_gain = match self.law {
            LawKind::Paper => None,
            LawKind::Secant => {
                let s = &mut self.secant;
                if let Some(last) = s.last_e_norm
                    && metrics.e_norm * SECANT_FAST_RATIO > last
                {
                    s.step_scale = (s.step_scale * 0.5).max(SECANT_MIN_STEP);
                }
                s.last_e_norm = Some(metrics.e_norm);
                gamma *= s.step_scale;
                Some(self.secant_model(&filtered))
            }
        };
        let g_inv = model_gain.map(|g| g.try_inverse().expect("checked invertible"));
        let step: Vec<Vector6<f64>> = filtered
            .iter()
            .map(|e| {
                let corrected = match &g_inv {
                    Some(gi) => gi * e,
                    None => *e,
                };
                gamma.component_mul(&corrected)
            })
            .collect();
        if self.history.len() == HISTORY_TRIALS {
            self.history.pop_front();
        }
        self.history
            .push_back((self.offsets.clone(), errors.iter().map(|e| -e).collect()));
        self.last_model = model_gain;
        for (d, s) in self.offsets.iter_mut().zip(&step) {
            *d += s;
        }
        self.trials += 1;
        Ok(TrialUpdate {
            metrics,
            errors,
            filtered,
            step,
            model_gain,
        })
    }

    /// Folds the newest trial into Ĝ's normal equations and returns Ĝ.
    fn secant_model(&mut self, filtered: &[Vector6<f64>]) -> Matrix6<f64> {
        let s = &mut self.secant;
        if let Some((prev_d, prev_e)) = &s.previous {
            for j in 0..filtered.len() {
                let dd = self.offsets[j] - prev_d[j];
                // a = X_act ⊖ X_ref = −e, so Δa = −(e − e_prev).
                let da = -(filtered[j] - prev_e[j]);
                s.s_ad += da * dd.transpose();
                s.s_dd += dd * dd.transpose();
            }
        }
        s.previous = Some((self.offsets.clone(), filtered.to_vec()));
        if s.s_dd.diagonal().iter().any(|&v| v.is_nan() || v <= 0.0) {
            return Matrix6::identity();
        }
        let ridge = Matrix6::from_diagonal(&(s.s_dd.diagonal() * SECANT_RIDGE));
        let Some(inv) = (s.s_dd + ridge).try_inverse() else {
            return Matrix6::identity();
        };
        let g = (s.s_ad + ridge) * inv;
        let sv = g.singular_values();
        let (lo, hi) = SECANT_SINGULAR_BAND;
        if sv.iter().all(|&v| v.is_finite() && v >= lo && v <= hi) {
            g
        } else {
            Matrix6::identity()
        }
    }
}

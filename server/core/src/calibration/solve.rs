//! Levenberg–Marquardt on the identifiable parameters, with outlier
//! rejection and standard errors.

use nalgebra::{DMatrix, DVector, SymmetricEigen, Vector3};

use super::parameters::{CorrectedModel, Corrections, Parameter, ParameterLayout};
use crate::kinematics::{Pose, RobotModel};

/// One measurement: the joints the robot reported and the tool pose motion
/// capture saw at the same instant (base frame, through the configured
/// registration).
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationSample {
    /// Which recording it came from: residuals are correlated within one,
    /// and cross-validation holds out whole recordings.
    pub trial: usize,
    pub joints: Vec<f64>,
    pub measured: Pose,
}

/// How calibration runs. The defaults suit a humanoid arm seen by an
/// optical mocap system.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationSettings {
    /// Identify a correction to the mocap registration. It can only be told
    /// apart from the first joint's frame by data that moves that joint, so
    /// the report shows the two as one combination when it cannot.
    pub identify_registration: bool,
    /// Rotation residuals count as positions at this lever arm (m), so that
    /// one weight serves both: 0.1 m makes 1 mrad weigh as 0.1 mm.
    pub rotation_lever_m: f64,
    /// A parameter whose unit-scaled regressor column keeps less than this
    /// fraction of its norm once the parameters before it (in priority
    /// order) are accounted for is not identified: it is regrouped into
    /// them and kept at zero, since fitting it would fit noise.
    pub rank_tolerance: f64,
    /// Levenberg–Marquardt iterations per fit.
    pub max_iterations: usize,
    /// A step that lowers the cost by less than this fraction ends the fit.
    pub cost_tolerance: f64,
    /// A sample whose residual lies more than this many robust standard
    /// deviations (1.4826 · MAD) above the median is an outlier (a mocap
    /// swap, a reflection); 0 turns rejection off.
    pub outlier_threshold: f64,
    /// Rejection rounds (each refits without the outliers found).
    pub outlier_rounds: usize,
    /// Fewer samples than this are refused.
    pub min_samples: usize,
}

/// 1 %: on the humanoid's writing and glass trials this identifies every
/// joint offset (condition number about 6000). Tighter (3 %, 10 %) drops
/// weakly seen offsets, whose true values then bias the parameters they
/// are regrouped into, though the predictions stay as good.
const RANK_TOLERANCE: f64 = 1e-2;

impl Default for CalibrationSettings {
    fn default() -> Self {
        CalibrationSettings {
            identify_registration: true,
            rotation_lever_m: 0.1,
            rank_tolerance: RANK_TOLERANCE,
            max_iterations: 50,
            cost_tolerance: 1e-3,
            outlier_threshold: 5.0,
            outlier_rounds: 3,
            min_samples: 20,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    #[error("{got} samples; at least {min} are needed")]
    TooFewSamples { got: usize, min: usize },
    #[error("sample {index} has {got} joints; the model has {expected}")]
    JointCount { index: usize, got: usize, expected: usize },
    #[error("sample {index} has a non-finite joint or pose")]
    NotFinite { index: usize },
    #[error("the samples do not move the tool in any direction a parameter explains")]
    NothingIdentifiable,
}

/// How a fit ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CalibrationStatus {
    Converged,
    MaxIterations,
}

impl CalibrationStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            CalibrationStatus::Converged => "converged",
            CalibrationStatus::MaxIterations => "max_iterations",
        }
    }
}

/// Residuals between predicted and measured tool poses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResidualStats {
    pub samples: usize,
    pub rms_position_m: f64,
    pub rms_rotation_rad: f64,
    pub max_position_m: f64,
    pub max_rotation_rad: f64,
}

/// One parameter's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct ParameterEstimate {
    pub parameter: Parameter,
    pub value: f64,
    /// 1σ, from the residual scatter inflated for the correlation of
    /// neighbouring samples; 0 when the parameter is not identified at all.
    pub standard_error: f64,
    /// How much of this parameter the data determine: 1 = alone, 0 = not at
    /// all (only combinations with other parameters are known).
    pub identifiability: f64,
}

/// A combination of parameters the data do not determine.
#[derive(Debug, Clone, PartialEq)]
pub struct WeakDirection {
    /// Singular value relative to the largest.
    pub relative_singular_value: f64,
    /// The parameters it is made of (index into the layout, weight), largest first.
    pub loadings: Vec<(usize, f64)>,
}

/// What a calibration found.
#[derive(Debug, Clone)]
pub struct Calibration {
    pub status: CalibrationStatus,
    pub iterations: usize,
    pub layout: ParameterLayout,
    pub estimates: Vec<ParameterEstimate>,
    pub corrections: Corrections,
    /// Identified combinations, of `estimates.len()` parameters.
    pub rank: usize,
    /// Largest over smallest identified singular value (column-scaled regressor).
    pub condition: f64,
    pub weak_directions: Vec<WeakDirection>,
    pub before: ResidualStats,
    pub after: ResidualStats,
    pub outliers: usize,
    /// Variance inflation for correlated neighbouring samples (1 = independent).
    pub correlation_inflation: f64,
    /// Column scaling and identified basis, for posture advice.
    pub(crate) scale: DVector<f64>,
    pub(crate) discarded: DMatrix<f64>,
    pub(crate) largest_singular_value: f64,
    pub(crate) samples_used: usize,
}

/// Residual of one sample: `[p_meas − p_pred; lever · log(R_meas R_predᵀ)]`.
fn residual(measured: &Pose, predicted: &Pose, lever: f64) -> [f64; 6] {
    let dp = measured.translation.vector - predicted.translation.vector;
    let dr: Vector3<f64> = (measured.rotation * predicted.rotation.inverse()).scaled_axis() * lever;
    [dp.x, dp.y, dp.z, dr.x, dr.y, dr.z]
}

/// Residual statistics of `corrections` on `samples`.
pub fn residual_stats(model: &RobotModel, corrections: &Corrections, samples: &[CalibrationSample]) -> ResidualStats {
    let corrected = corrections.apply(model);
    stats(&corrected, samples.iter())
}

fn stats<'a>(corrected: &CorrectedModel, samples: impl Iterator<Item = &'a CalibrationSample>) -> ResidualStats {
    let (mut n, mut sp, mut sr, mut mp, mut mr) = (0usize, 0.0, 0.0, 0.0f64, 0.0f64);
    for s in samples {
        let r = residual(&s.measured, &corrected.predict(&s.joints), 1.0);
        let p = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
        let o = (r[3] * r[3] + r[4] * r[4] + r[5] * r[5]).sqrt();
        n += 1;
        sp += p * p;
        sr += o * o;
        mp = mp.max(p);
        mr = mr.max(o);
    }
    let d = n.max(1) as f64;
    ResidualStats {
        samples: n,
        rms_position_m: (sp / d).sqrt(),
        rms_rotation_rad: (sr / d).sqrt(),
        max_position_m: mp,
        max_rotation_rad: mr,
    }
}

fn check(
    model: &RobotModel,
    samples: &[CalibrationSample],
    settings: &CalibrationSettings,
) -> Result<(), CalibrationError> {
    if samples.len() < settings.min_samples.max(1) {
        return Err(CalibrationError::TooFewSamples {
            got: samples.len(),
            min: settings.min_samples.max(1),
        });
    }
    for (index, s) in samples.iter().enumerate() {
        if s.joints.len() != model.dof() {
            return Err(CalibrationError::JointCount {
                index,
                got: s.joints.len(),
                expected: model.dof(),
            });
        }
        let pose_finite = s.measured.translation.vector.iter().all(|v| v.is_finite())
            && s.measured.rotation.coords.iter().all(|v| v.is_finite());
        if !pose_finite || s.joints.iter().any(|v| !v.is_finite()) {
            return Err(CalibrationError::NotFinite { index });
        }
    }
    Ok(())
}

struct Problem<'a> {
    model: &'a RobotModel,
    layout: &'a ParameterLayout,
    samples: &'a [CalibrationSample],
    lever: f64,
}

impl Problem<'_> {
    /// Weighted residuals and the prediction's Jacobian over the chosen samples.
    fn linearise(&self, at: &Corrections, chosen: &[usize]) -> (DVector<f64>, DMatrix<f64>) {
        let corrected = at.apply(self.model);
        let np = self.layout.len();
        let mut r = DVector::zeros(6 * chosen.len());
        let mut j = DMatrix::zeros(6 * chosen.len(), np);
        let mut rows = DMatrix::zeros(6, np);
        for (i, &s) in chosen.iter().enumerate() {
            let sample = &self.samples[s];
            let predicted = self.layout.predict_with_jacobian(&corrected, &sample.joints, &mut rows);
            let e = residual(&sample.measured, &predicted, self.lever);
            for k in 0..6 {
                r[6 * i + k] = e[k];
            }
            for k in 3..6 {
                for c in 0..np {
                    rows[(k, c)] *= self.lever;
                }
            }
            j.view_mut((6 * i, 0), (6, np)).copy_from(&rows);
        }
        (r, j)
    }

    fn cost(&self, at: &Corrections, chosen: &[usize]) -> f64 {
        let corrected = at.apply(self.model);
        chosen
            .iter()
            .map(|&s| {
                let e = residual(
                    &self.samples[s].measured,
                    &corrected.predict(&self.samples[s].joints),
                    self.lever,
                );
                e.iter().map(|v| v * v).sum::<f64>()
            })
            .sum()
    }

    /// Per-sample weighted residual norms under `at`.
    fn sample_norms(&self, at: &Corrections) -> Vec<f64> {
        let corrected = at.apply(self.model);
        self.samples
            .iter()
            .map(|s| {
                let e = residual(&s.measured, &corrected.predict(&s.joints), self.lever);
                e.iter().map(|v| v * v).sum::<f64>().sqrt()
            })
            .collect()
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Lag-one autocorrelation of the residuals along each recording, turned
/// into the variance inflation `(1 + ρ) / (1 − ρ)` of an AR(1) process.
fn correlation_inflation(r: &DVector<f64>, chosen: &[usize], samples: &[CalibrationSample]) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..chosen.len() {
        for k in 0..6 {
            den += r[6 * i + k] * r[6 * i + k];
            if i + 1 < chosen.len() && samples[chosen[i]].trial == samples[chosen[i + 1]].trial {
                num += r[6 * i + k] * r[6 * (i + 1) + k];
            }
        }
    }
    let rho = if den > 0.0 { (num / den).clamp(0.0, 0.98) } else { 0.0 };
    (1.0 + rho) / (1.0 - rho)
}

/// Calibrates `model` from `samples`: identifies what the data determine,
/// fits it by Levenberg–Marquardt, rejects outliers and reports standard
/// errors, identifiability and the residuals before and after.
pub fn calibrate(
    model: &RobotModel,
    samples: &[CalibrationSample],
    settings: &CalibrationSettings,
) -> Result<Calibration, CalibrationError> {
    check(model, samples, settings)?;
    let layout = ParameterLayout::new(model, settings.identify_registration);
    let np = layout.len();
    let problem = Problem {
        model,
        layout: &layout,
        samples,
        lever: settings.rotation_lever_m,
    };
    // The model is re-linearised at every accepted step (the step folded
    // into the corrections), so the Jacobian is exact where it is used.
    let mut current = Corrections::none(model.dof());
    let all: Vec<usize> = (0..samples.len()).collect();

    // Identifiability at the nominal model, as in base-parameter
    // identification: columns are scaled to unit norm and taken in the
    // layout's priority order (offsets, tool, registration, frames); one
    // that keeps less than `rank_tolerance` of its norm after removing what
    // the kept ones explain is regrouped into them and not identified.
    let (_, j0) = problem.linearise(&current, &all);
    let scale = DVector::from_iterator(
        np,
        j0.column_iter().map(|c| {
            let n = c.norm();
            if n > 1e-12 { 1.0 / n } else { 0.0 }
        }),
    );
    let js = &j0 * DMatrix::from_diagonal(&scale);
    let mut q_cols: Vec<DVector<f64>> = Vec::new();
    let mut kept_idx: Vec<usize> = Vec::new();
    for i in layout.priority() {
        if scale[i] == 0.0 {
            continue;
        }
        let mut v = js.column(i).into_owned();
        for q in &q_cols {
            let d = q.dot(&v);
            v.axpy(-d, q, 1.0);
        }
        let n = v.norm();
        if n >= settings.rank_tolerance {
            q_cols.push(v / n);
            kept_idx.push(i);
        }
    }
    kept_idx.sort_unstable();
    let rank = kept_idx.len();
    if rank == 0 {
        return Err(CalibrationError::NothingIdentifiable);
    }
    let k_mat = DMatrix::from_fn(js.nrows(), rank, |r, c| js[(r, kept_idx[c])]);
    let gram = k_mat.transpose() * &k_mat;
    let gram_inv = gram
        .clone()
        .try_inverse()
        .ok_or(CalibrationError::NothingIdentifiable)?;
    let eig = SymmetricEigen::new(gram);
    let smax = eig.eigenvalues.max().max(0.0).sqrt();
    let smin = eig.eigenvalues.min().max(0.0).sqrt();
    // Each dropped parameter's null combination: e_p − Σ w_i e_kept_i.
    let dropped: Vec<usize> = (0..np).filter(|i| !kept_idx.contains(i)).collect();
    let mut discarded = DMatrix::zeros(np, dropped.len());
    for (c, &p) in dropped.iter().enumerate() {
        discarded[(p, c)] = 1.0;
        if scale[p] > 0.0 {
            let w = &gram_inv * (k_mat.transpose() * js.column(p));
            for (r, &k) in kept_idx.iter().enumerate() {
                discarded[(k, c)] = -w[r];
            }
        }
        let n = discarded.column(c).norm();
        discarded.column_mut(c).scale_mut(1.0 / n);
    }
    let kept = DMatrix::from_fn(np, rank, |i, c| if kept_idx[c] == i { 1.0 } else { 0.0 });
    // θ = D · V_r · z: steps stay in the identified subspace.
    let basis = DMatrix::from_diagonal(&scale) * &kept;

    let before = stats(&current.apply(model), samples.iter());
    let mut chosen = all.clone();
    let mut iterations = 0;
    let mut status = CalibrationStatus::MaxIterations;
    for round in 0..=settings.outlier_rounds {
        status = CalibrationStatus::MaxIterations;
        let mut lambda = 1e-3;
        let mut cost = problem.cost(&current, &chosen);
        for _ in 0..settings.max_iterations {
            iterations += 1;
            let (r, j) = problem.linearise(&current, &chosen);
            let a = &j * &basis;
            let h = a.transpose() * &a;
            let g = a.transpose() * &r;
            let mut improved = false;
            for _ in 0..10 {
                let mut damped = h.clone();
                for d in 0..rank {
                    damped[(d, d)] += lambda * h[(d, d)].max(1e-12);
                }
                let Some(step) = damped.cholesky().map(|c| c.solve(&g)) else {
                    lambda *= 10.0;
                    continue;
                };
                let delta = &basis * step;
                let trial = current.step(&layout, model, delta.as_slice());
                let trial_cost = problem.cost(&trial, &chosen);
                if trial_cost < cost {
                    let relative = (cost - trial_cost) / cost.max(f64::MIN_POSITIVE);
                    current = trial;
                    cost = trial_cost;
                    lambda = (lambda * 0.3).max(1e-9);
                    improved = true;
                    if relative < settings.cost_tolerance {
                        status = CalibrationStatus::Converged;
                    }
                    break;
                }
                lambda *= 10.0;
            }
            if !improved {
                // No step lowers the cost: the minimum within rounding.
                status = CalibrationStatus::Converged;
            }
            if status == CalibrationStatus::Converged {
                break;
            }
        }
        if settings.outlier_threshold <= 0.0 || round == settings.outlier_rounds {
            break;
        }
        let norms = problem.sample_norms(&current);
        let med = median(norms.clone());
        let mad = median(norms.iter().map(|d| (d - med).abs()).collect());
        let limit = med + settings.outlier_threshold * 1.4826 * mad;
        let inliers: Vec<usize> = (0..samples.len())
            .filter(|&i| mad == 0.0 || norms[i] <= limit)
            .collect();
        if inliers == chosen || inliers.len() < settings.min_samples.max(1) {
            break;
        }
        chosen = inliers;
    }

    // Standard errors: σ² (AᵀA)⁻¹ mapped back through the basis.
    let (r, j) = problem.linearise(&current, &chosen);
    let a = &j * &basis;
    let theta = current.values(&layout);
    let dof = (r.len() as f64 - rank as f64).max(1.0);
    let inflation = correlation_inflation(&r, &chosen, samples);
    let sigma2 = r.norm_squared() / dof * inflation;
    let h_inv = (a.transpose() * &a)
        .try_inverse()
        .unwrap_or_else(|| DMatrix::zeros(rank, rank));
    let cov = &basis * h_inv * basis.transpose() * sigma2;
    let estimates = layout
        .parameters
        .iter()
        .enumerate()
        .map(|(i, p)| ParameterEstimate {
            parameter: p.clone(),
            value: theta[i],
            standard_error: cov[(i, i)].max(0.0).sqrt(),
            // 1/√(VIF): the share of the column no other identified one explains.
            identifiability: kept_idx
                .iter()
                .position(|&k| k == i)
                .map_or(0.0, |r| (1.0 / gram_inv[(r, r)].max(1.0)).sqrt()),
        })
        .collect();
    let weak_directions = dropped
        .iter()
        .enumerate()
        .map(|(c, _)| {
            let v = discarded.column(c);
            let mut loadings: Vec<(usize, f64)> = v
                .iter()
                .enumerate()
                .filter(|(_, w)| w.abs() > 0.15)
                .map(|(i, w)| (i, *w))
                .collect();
            loadings.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
            WeakDirection {
                relative_singular_value: (&js * v).norm() / smax,
                loadings,
            }
        })
        .collect();
    let corrections = current;
    let after = stats(&corrections.apply(model), samples.iter());
    Ok(Calibration {
        status,
        iterations,
        estimates,
        corrections,
        rank,
        condition: smax / smin.max(f64::MIN_POSITIVE),
        weak_directions,
        before,
        after,
        outliers: samples.len() - chosen.len(),
        correlation_inflation: inflation,
        scale,
        discarded,
        largest_singular_value: smax,
        samples_used: chosen.len(),
        layout,
    })
}

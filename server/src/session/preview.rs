//! What the operator reviews before approving a command.

use serde::Serialize;

use crate::learning::{PlanId, PlannedCommand};
use ilc_core::kinematics::RobotModel;

/// The convergence check's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ConvergenceVerdict {
    /// The error shrinks at every frequency, across the model's uncertainty.
    Monotonic,
    /// The error will grow at `worst_hz` on `worst_axis`.
    NotMonotonic,
    /// The trials so far cannot tell (`reason`).
    Unknown,
}

/// The ILC convergence condition `|1 − L(ω)·G(ω)| ≤ 1` for this plan's
/// law, Γ and filter, on the servo dynamics identified from the trials so
/// far (a delay and a second-order lag per task axis).
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct ConvergenceView {
    pub verdict: ConvergenceVerdict,
    /// The largest factor across the model's uncertainty (above 1: growth).
    pub worst_factor: Option<f64>,
    pub worst_hz: Option<f64>,
    /// `x`, `y`, `z`, `rx`, `ry` or `rz`.
    pub worst_axis: Option<&'static str>,
    /// Why the verdict is unknown: `too_few_trials`, `not_excited` or
    /// `poor_fit`, and the axis.
    pub reason: Option<String>,
    /// The frequencies (Hz) of `factor`.
    pub hz: Vec<f64>,
    /// Per axis, the factor across the uncertainty at each of `hz`.
    pub factor: Vec<Vec<f64>>,
}

/// Points per axis a preview carries of the factor's curve.
const CURVE_POINTS: usize = 64;
const AXES: [&str; 6] = ["x", "y", "z", "rx", "ry", "rz"];

impl ConvergenceView {
    pub fn of(c: &ilc_core::ilc::Convergence) -> ConvergenceView {
        use ilc_core::ilc::Verdict;
        let stride = (ilc_core::ilc::CHECK_FREQUENCIES / CURVE_POINTS).max(1);
        ConvergenceView {
            verdict: match c.verdict {
                Verdict::Monotonic => ConvergenceVerdict::Monotonic,
                Verdict::NotMonotonic => ConvergenceVerdict::NotMonotonic,
                Verdict::Unknown => ConvergenceVerdict::Unknown,
            },
            worst_factor: c.worst.map(|w| w.0),
            worst_hz: c.worst.map(|w| w.2),
            worst_axis: c.worst.map(|w| AXES[w.1]),
            reason: c
                .unknown
                .map(|(axis, why)| format!("{} ({})", why.as_str(), AXES[axis])),
            hz: c
                .axes
                .first()
                .map(|a| a.hz.iter().step_by(stride).copied().collect())
                .unwrap_or_default(),
            factor: c
                .axes
                .iter()
                .map(|a| a.robust.iter().step_by(stride).copied().collect())
                .collect(),
        }
    }
}

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct IkFailure {
    pub sample: usize,
    pub status: &'static str,
    pub position_error_m: f64,
    pub orientation_error_rad: f64,
    /// Seeds the IK tried after its first attempt.
    pub restarts: u32,
}

/// A sample where the IK's solution moves a joint faster than its velocity
/// limit (a restart that changed branch, or a gap in the path).
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct IkJump {
    pub sample: usize,
    pub joint: String,
    pub rate: f64,
    pub limit: f64,
}

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Preview {
    pub trial: usize,
    /// The hash of the exact joint command; `approve` must quote it.
    pub plan_id: PlanId,
    pub samples: usize,
    pub sample_period_s: f64,
    /// Tool path the nominal model predicts for the command (every `stride`-th sample), `[x, y, z]`.
    pub predicted_path: Vec<[f64; 3]>,
    /// The reference path at the same samples.
    pub reference_path: Vec<[f64; 3]>,
    /// The commanded joints (config order, rad or m) at the same samples:
    /// what the 3D view animates.
    pub joint_path: Vec<Vec<f64>>,
    pub stride: usize,
    pub joint_names: Vec<String>,
    /// Smallest distance to the lower and upper limit over the command, per joint.
    pub limit_margin_lower: Vec<f64>,
    pub limit_margin_upper: Vec<f64>,
    /// Per joint: the command comes within the joint's near-limit margin
    /// (5 % of its range or 0.05 rad or m, whichever is larger) of a limit.
    pub near_limit: Vec<bool>,
    /// Largest |Δθ|/Δt per joint (rad/s).
    pub peak_speed: Vec<f64>,
    /// Largest |θ^i − θ^(i−1)| per joint against the previous trial's command.
    pub change_from_previous: Option<Vec<f64>>,
    pub ik_failures: Vec<IkFailure>,
    pub ik_jumps: Vec<IkJump>,
    pub ik_seconds: f64,
    /// The reference's own plane (principal axes), to draw the paths in.
    pub plane: Option<PlaneView>,
    /// Whether the learning that made this command contracts the error, as
    /// far as the trials so far tell.
    pub convergence: ConvergenceView,
}

/// A task plane for drawing: origin and unit axes in the base frame.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct PlaneView {
    pub origin: [f64; 3],
    pub u: [f64; 3],
    pub v: [f64; 3],
    pub normal: [f64; 3],
    /// `+y`, or the components when the axis is not a coordinate axis.
    pub u_name: String,
    pub v_name: String,
}

impl Preview {
    pub fn build(
        model: &RobotModel,
        planned: &PlannedCommand,
        reference: &[ilc_core::kinematics::Pose],
        period_s: f64,
        previous: Option<&Vec<Vec<f64>>>,
        convergence: ConvergenceView,
    ) -> Preview {
        let joints = planned.joints();
        let n = model.dof();
        let stride = (joints.len() / 300).max(1);
        let xyz = |p: &ilc_core::kinematics::Pose| [p.translation.x, p.translation.y, p.translation.z];
        let predicted_path = joints.iter().step_by(stride).map(|q| xyz(&model.forward(q))).collect();
        let reference_path = reference.iter().step_by(stride).map(xyz).collect();
        let mut lower = vec![f64::INFINITY; n];
        let mut upper = vec![f64::INFINITY; n];
        let mut speed = vec![0.0_f64; n];
        for (j, q) in joints.iter().enumerate() {
            for k in 0..n {
                lower[k] = lower[k].min(q[k] - model.joints()[k].lower);
                upper[k] = upper[k].min(model.joints()[k].upper - q[k]);
                if j > 0 {
                    speed[k] = speed[k].max((q[k] - joints[j - 1][k]).abs() / period_s);
                }
            }
        }
        let change_from_previous = previous.map(|prev| {
            let mut c = vec![0.0_f64; n];
            for (a, b) in joints.iter().zip(prev) {
                for k in 0..n {
                    c[k] = c[k].max((a[k] - b[k]).abs());
                }
            }
            c
        });
        let ik_failures = planned
            .ik
            .failures()
            .into_iter()
            .map(|i| {
                let s = &planned.ik.samples[i];
                IkFailure {
                    sample: i,
                    status: s.status.as_str(),
                    position_error_m: s.position_error_m(),
                    orientation_error_rad: s.orientation_error_rad(),
                    restarts: s.restarts,
                }
            })
            .collect();
        let near_limit = model
            .joints()
            .iter()
            .zip(lower.iter().zip(&upper))
            .map(|(j, (&lo, &hi))| lo.min(hi) < j.near_limit_margin())
            .collect();
        // JSON cannot carry infinity; unlimited joints report a large margin.
        let finite = |v: Vec<f64>| v.into_iter().map(|x| if x.is_finite() { x } else { 1e9 }).collect();
        Preview {
            trial: planned.trial,
            plan_id: PlanId::of(planned.trial, &joints),
            samples: joints.len(),
            sample_period_s: period_s,
            predicted_path,
            reference_path,
            joint_path: joints.iter().step_by(stride).cloned().collect(),
            stride,
            joint_names: model.joint_names().map(String::from).collect(),
            limit_margin_lower: finite(lower),
            limit_margin_upper: finite(upper),
            near_limit,
            peak_speed: speed,
            change_from_previous,
            ik_failures,
            ik_jumps: planned
                .ik
                .samples
                .iter()
                .enumerate()
                .filter_map(|(i, s)| {
                    s.velocity_excess.map(|v| IkJump {
                        sample: i,
                        joint: model.joints()[v.joint].name.clone(),
                        rate: v.rate,
                        limit: v.limit,
                    })
                })
                .collect(),
            ik_seconds: planned.ik_seconds,
            plane: {
                use ilc_core::nalgebra::Vector3;
                let pts: Vec<Vector3<f64>> = reference.iter().map(|p| p.translation.vector).collect();
                ilc_core::tasks::TaskPlane::of(&pts).map(|t| PlaneView {
                    origin: t.origin.into(),
                    u: t.u.into(),
                    v: t.v.into(),
                    normal: t.normal.into(),
                    u_name: ilc_core::tasks::axis_name(&t.u),
                    v_name: ilc_core::tasks::axis_name(&t.v),
                })
            },
            convergence,
        }
    }

    /// What the journal keeps of the preview an operator approved.
    pub fn summary(&self) -> serde_json::Value {
        let max = |v: &[f64]| v.iter().cloned().fold(0.0_f64, f64::max);
        let min = |v: &[f64]| v.iter().cloned().fold(f64::INFINITY, f64::min);
        serde_json::json!({
            "trial": self.trial,
            "samples": self.samples,
            "peak_speed_rad_s": max(&self.peak_speed),
            "largest_change_rad": self.change_from_previous.as_deref().map(max),
            "smallest_limit_margin": min(&self.limit_margin_lower).min(min(&self.limit_margin_upper)),
            "joints_near_limit": self.joint_names.iter().zip(&self.near_limit).filter(|(_, near)| **near).map(|(n, _)| n).collect::<Vec<_>>(),
            "ik_failures": self.ik_failures.len(),
            "ik_jumps": self.ik_jumps.len(),
        })
    }
}

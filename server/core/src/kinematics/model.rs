//! The kinematic model of one serial chain, from the URDF root to a tool frame.

use std::collections::HashMap;

use nalgebra::{Isometry3, Matrix6xX, Translation3, Unit, UnitQuaternion, Vector3};

use super::pose::Pose;

/// How a controlled joint moves its child.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    Revolute,
    Prismatic,
}

/// A controlled joint as the solver sees it.
#[derive(Debug, Clone)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    /// Unit axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Lower and upper position limit (rad or m); infinite for continuous joints.
    pub lower: f64,
    pub upper: f64,
    /// Velocity limit from the URDF (rad/s or m/s), if it gave one above zero.
    pub velocity_limit: Option<f64>,
}

impl Joint {
    /// How close to a limit counts as near it (rad or m): 5 % of the range
    /// or 0.05, whichever is larger, so that an operator sees a joint
    /// approach its limit before the safety limits refuse the command.
    /// Infinite for a continuous joint, which has no limit to be near.
    pub fn near_limit_margin(&self) -> f64 {
        let range = self.upper - self.lower;
        if range.is_finite() {
            (0.05 * range).max(0.05)
        } else {
            f64::INFINITY
        }
    }
}

/// Everything besides the URDF that defines the model: which joints are
/// controlled, the tool frame and the IK's cost (eq. 1).
#[derive(Debug, Clone)]
pub struct ModelSpec {
    /// Controlled joints, in the order commands and CSV columns use.
    pub controlled_joints: Vec<String>,
    pub end_effector_link: String,
    /// `link_from_tool`: the pen tip or glass frame relative to the end-effector link.
    pub link_from_tool: Pose,
    /// One positive weight per controlled joint.
    pub weights: Vec<f64>,
    /// Reference pose by joint name (rad or m); joints absent here are 0.
    pub reference: HashMap<String, f64>,
}

/// Why a model could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    #[error("URDF does not parse: {0}")]
    UrdfParse(String),
    #[error("URDF has no link named `{0}`")]
    UnknownLink(String),
    #[error("URDF has no joint named `{0}`")]
    UnknownJoint(String),
    #[error("joint `{0}` is listed more than once")]
    DuplicateJoint(String),
    #[error("joint `{joint}` is not between the root and `{link}`, so it cannot move the tool")]
    JointNotOnChain { joint: String, link: String },
    #[error("joint `{0}` is fixed and cannot be controlled")]
    FixedJointControlled(String),
    #[error("joint `{joint}` has type `{kind}`, which is not supported")]
    UnsupportedJointType { joint: String, kind: String },
    #[error("link `{0}` has more than one parent joint")]
    MultipleParents(String),
    #[error("joint `{joint}` has limits with min {lower} > max {upper}")]
    InvertedLimits { joint: String, lower: f64, upper: f64 },
    #[error("joint `{0}` has a zero-length axis")]
    ZeroAxis(String),
    #[error("expected {expected} weights (one per controlled joint), got {got}")]
    WeightCount { expected: usize, got: usize },
    #[error("weight of joint `{joint}` is {weight}; weights must be finite and > 0")]
    BadWeight { joint: String, weight: f64 },
    #[error("reference names unknown joint `{0}`")]
    UnknownReferenceJoint(String),
    #[error("non-finite number in {0}")]
    NotFinite(String),
    #[error("no controlled joints")]
    NoJoints,
}

/// One step of the chain: a constant transform, then (optionally) the motion
/// of one controlled joint. Uncontrolled joints are folded into the constant
/// transforms at their reference value, so FK touches only what moves.
#[derive(Debug, Clone)]
pub(crate) struct Segment {
    pub parent_from_joint: Isometry3<f64>,
    /// Index into the controlled joints (config order).
    pub joint: usize,
}

/// A joint's index, its axis and its origin in the root frame.
pub type JointFrame = (usize, Vector3<f64>, Vector3<f64>);

/// A serial chain from the URDF root frame to the tool frame.
#[derive(Debug, Clone)]
pub struct RobotModel {
    pub(crate) joints: Vec<Joint>,
    pub(crate) segments: Vec<Segment>,
    /// `last_joint_from_tool` (or `root_from_tool` when no joint moves it).
    pub(crate) tail: Isometry3<f64>,
    pub(crate) weights: Vec<f64>,
    pub(crate) reference: Vec<f64>,
    pub(crate) root_link: String,
    pub(crate) end_effector_link: String,
}

impl RobotModel {
    /// Number of controlled joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }
    pub fn joint_names(&self) -> impl Iterator<Item = &str> {
        self.joints.iter().map(|j| j.name.as_str())
    }
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }
    /// Reference configuration of the controlled joints (eq. 1's θʳᵉᶠ).
    pub fn reference(&self) -> &[f64] {
        &self.reference
    }
    pub fn lower_limits(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.lower).collect()
    }
    pub fn upper_limits(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.upper).collect()
    }
    pub fn root_link(&self) -> &str {
        &self.root_link
    }
    pub fn end_effector_link(&self) -> &str {
        &self.end_effector_link
    }
    /// Index of a controlled joint by name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Replaces the limits of one joint (used to impose tighter operating limits).
    pub fn set_limits(&mut self, joint: usize, lower: f64, upper: f64) -> Result<(), ModelError> {
        if lower.is_nan() || upper.is_nan() {
            return Err(ModelError::NotFinite(format!(
                "limits of `{}`",
                self.joints[joint].name
            )));
        }
        if lower > upper {
            return Err(ModelError::InvertedLimits {
                joint: self.joints[joint].name.clone(),
                lower,
                upper,
            });
        }
        self.joints[joint].lower = lower;
        self.joints[joint].upper = upper;
        Ok(())
    }

    /// The constant transform before each controlled joint, in chain order,
    /// with the controlled joint it precedes (config index).
    pub fn segments(&self) -> impl Iterator<Item = (&Isometry3<f64>, usize)> {
        self.segments.iter().map(|s| (&s.parent_from_joint, s.joint))
    }

    /// `last_joint_from_tool`.
    pub fn tail(&self) -> &Isometry3<f64> {
        &self.tail
    }

    /// A copy with every constant transform passed through `adjust`
    /// (chain order; the tail last, with `None`) and joint axes replaced by
    /// `axis(config_index, axis)`. Used to build a robot that differs from
    /// its model the way real ones do.
    pub fn with_adjusted_geometry(
        &self,
        mut adjust: impl FnMut(Option<usize>, &Isometry3<f64>) -> Isometry3<f64>,
        mut axis: impl FnMut(usize, &Unit<Vector3<f64>>) -> Unit<Vector3<f64>>,
    ) -> RobotModel {
        let mut m = self.clone();
        for s in &mut m.segments {
            s.parent_from_joint = adjust(Some(s.joint), &s.parent_from_joint);
        }
        m.tail = adjust(None, &m.tail);
        for (k, j) in m.joints.iter_mut().enumerate() {
            j.axis = axis(k, &j.axis);
        }
        m
    }

    /// World-frame origin and axis of every controlled joint (chain order,
    /// with config index) and the tool pose, at configuration `q`.
    pub fn joint_frames(&self, q: &[f64]) -> (Vec<JointFrame>, Pose) {
        let mut frames = Vec::with_capacity(self.segments.len());
        let mut root_from = Isometry3::identity();
        for s in &self.segments {
            root_from *= s.parent_from_joint;
            let a = root_from.rotation * self.joints[s.joint].axis.into_inner();
            frames.push((s.joint, root_from.translation.vector, a));
            root_from *= self.joint_motion(s.joint, q[s.joint]);
        }
        (frames, root_from * self.tail)
    }

    /// A sphere that contains every tool position the joint limits allow:
    /// centred on the first controlled joint (which nothing before it moves)
    /// with a radius of every later link length, the tool offset and each
    /// prismatic joint's travel added up. A target outside it is provably
    /// unreachable.
    pub fn reach(&self) -> (Vector3<f64>, f64) {
        let Some(first) = self.segments.first() else {
            return (self.tail.translation.vector, 0.0);
        };
        let centre = first.parent_from_joint.translation.vector;
        let links: f64 = self.segments[1..]
            .iter()
            .map(|s| s.parent_from_joint.translation.vector.norm())
            .sum();
        let travel: f64 = self
            .joints
            .iter()
            .filter(|j| j.kind == JointKind::Prismatic)
            .map(|j| j.lower.abs().max(j.upper.abs()))
            .sum();
        (centre, links + travel + self.tail.translation.vector.norm())
    }

    pub(crate) fn joint_motion(&self, joint: usize, q: f64) -> Isometry3<f64> {
        let j = &self.joints[joint];
        match j.kind {
            JointKind::Revolute => {
                Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&j.axis, q))
            }
            JointKind::Prismatic => {
                Isometry3::from_parts(Translation3::from(j.axis.into_inner() * q), UnitQuaternion::identity())
            }
        }
    }

    /// `root_from_tool` at configuration `q` (controlled joints, config order).
    pub fn forward(&self, q: &[f64]) -> Pose {
        debug_assert_eq!(q.len(), self.dof());
        let mut root_from = Isometry3::identity();
        for s in &self.segments {
            root_from = root_from * s.parent_from_joint * self.joint_motion(s.joint, q[s.joint]);
        }
        root_from * self.tail
    }

    /// Tool pose and the 6×n geometric Jacobian `[v; ω]` in the root frame,
    /// columns in config order. `jacobian` is resized if needed.
    pub fn forward_with_jacobian(&self, q: &[f64], jacobian: &mut Matrix6xX<f64>) -> Pose {
        let n = self.dof();
        if jacobian.ncols() != n {
            *jacobian = Matrix6xX::zeros(n);
        }
        // The tool position is only known at the end of the chain, so each
        // revolute column first stores ω = a and v = -a×o; v = a×p - a×o is
        // completed in a second pass without any scratch storage.
        jacobian.fill(0.0);
        let mut root_from = Isometry3::identity();
        for s in &self.segments {
            root_from *= s.parent_from_joint;
            let a = root_from.rotation * self.joints[s.joint].axis.into_inner();
            let mut col = jacobian.column_mut(s.joint);
            match self.joints[s.joint].kind {
                JointKind::Revolute => {
                    col.fixed_rows_mut::<3>(0)
                        .copy_from(&-a.cross(&root_from.translation.vector));
                    col.fixed_rows_mut::<3>(3).copy_from(&a);
                }
                JointKind::Prismatic => col.fixed_rows_mut::<3>(0).copy_from(&a),
            }
            root_from *= self.joint_motion(s.joint, q[s.joint]);
        }
        let root_from_tool = root_from * self.tail;
        let p = root_from_tool.translation.vector;
        for s in &self.segments {
            if self.joints[s.joint].kind == JointKind::Revolute {
                let mut col = jacobian.column_mut(s.joint);
                let a = Vector3::new(col[3], col[4], col[5]);
                let v = a.cross(&p) + Vector3::new(col[0], col[1], col[2]);
                col.fixed_rows_mut::<3>(0).copy_from(&v);
            }
        }
        root_from_tool
    }
}

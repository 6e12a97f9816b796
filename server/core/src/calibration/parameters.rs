//! What calibration can change in a model, and the prediction it makes.
//!
//! Every correction is a small transform inserted where the real robot
//! differs from its URDF:
//! - the mocap registration, left of everything (`base_from_world` error);
//! - each controlled joint's frame, right after its URDF origin: a
//!   translation (link-length errors) and a tilt about the two directions
//!   perpendicular to the joint axis (axis errors);
//! - each joint's zero, a rotation about (or a shift along) its own axis;
//! - the tool, right of everything (tool offset, and the mocap body-to-tool
//!   error, which no data can tell apart from it).
//!
//! A tilt about the joint's own axis would be the joint offset again, so it
//! is left out; the other redundancies (the registration against the first
//! joint's frame, translations along parallel axes) depend on the robot and
//! are found numerically by the solver.

use nalgebra::{DMatrix, Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::kinematics::{JointKind, Pose, RobotModel};

/// What one parameter moves. `component` is the axis (x, y, z = 0, 1, 2) or,
/// for a tilt, which of the two perpendicular directions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParameterKind {
    /// `base_from_world` error, translation (m) in the base frame.
    RegistrationTranslation,
    /// `base_from_world` error, rotation vector (rad) in the base frame.
    RegistrationRotation,
    /// Joint frame translation (m) in the frame of the joint's URDF origin.
    FrameTranslation,
    /// Joint frame tilt (rad) about a direction perpendicular to the axis.
    FrameTilt,
    /// Joint zero (rad, or m for a prismatic joint).
    JointOffset,
    /// Tool offset translation (m) in the tool frame.
    ToolTranslation,
    /// Tool offset rotation vector (rad) in the tool frame.
    ToolRotation,
}

impl ParameterKind {
    pub fn as_str(self) -> &'static str {
        match self {
            ParameterKind::RegistrationTranslation => "registration_translation",
            ParameterKind::RegistrationRotation => "registration_rotation",
            ParameterKind::FrameTranslation => "frame_translation",
            ParameterKind::FrameTilt => "frame_tilt",
            ParameterKind::JointOffset => "joint_offset",
            ParameterKind::ToolTranslation => "tool_translation",
            ParameterKind::ToolRotation => "tool_rotation",
        }
    }
    /// `m` or `rad`.
    pub fn unit(self, prismatic: bool) -> &'static str {
        match self {
            ParameterKind::RegistrationTranslation
            | ParameterKind::FrameTranslation
            | ParameterKind::ToolTranslation => "m",
            ParameterKind::JointOffset if prismatic => "m",
            _ => "rad",
        }
    }
}

/// One calibration parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    pub kind: ParameterKind,
    /// Controlled joint (config index) for frame and offset parameters.
    pub joint: Option<usize>,
    pub component: usize,
    /// Human-readable, unique: `j23_r_elbow.offset`, `tool.x`, `registration.rz`.
    pub name: String,
    pub unit: &'static str,
}

/// The parameters of one model, in a fixed order.
#[derive(Debug, Clone)]
pub struct ParameterLayout {
    pub parameters: Vec<Parameter>,
    /// Per controlled joint: two unit directions perpendicular to its axis.
    tilt_basis: Vec<[Vector3<f64>; 2]>,
}

fn perpendicular_basis(axis: &Unit<Vector3<f64>>) -> [Vector3<f64>; 2] {
    let a = axis.into_inner();
    // The coordinate axis least aligned with `a` gives a well-conditioned cross product.
    let pick = if a.x.abs() <= a.y.abs() && a.x.abs() <= a.z.abs() {
        Vector3::x()
    } else if a.y.abs() <= a.z.abs() {
        Vector3::y()
    } else {
        Vector3::z()
    };
    let u = a.cross(&pick).normalize();
    [u, a.cross(&u)]
}

const XYZ: [&str; 3] = ["x", "y", "z"];

impl ParameterLayout {
    /// Every parameter of `model`; the registration's six only when asked for.
    pub fn new(model: &RobotModel, identify_registration: bool) -> ParameterLayout {
        let mut p = Vec::new();
        let mut push = |kind, joint: Option<usize>, component, name: String, prismatic| {
            p.push(Parameter {
                kind,
                joint,
                component,
                name,
                unit: ParameterKind::unit(kind, prismatic),
            })
        };
        if identify_registration {
            for (c, axis) in XYZ.iter().enumerate() {
                push(
                    ParameterKind::RegistrationTranslation,
                    None,
                    c,
                    format!("registration.{axis}"),
                    false,
                );
            }
            for (c, axis) in XYZ.iter().enumerate() {
                push(
                    ParameterKind::RegistrationRotation,
                    None,
                    c,
                    format!("registration.r{axis}"),
                    false,
                );
            }
        }
        for (k, j) in model.joints().iter().enumerate() {
            let prismatic = j.kind == JointKind::Prismatic;
            for (c, axis) in XYZ.iter().enumerate() {
                push(
                    ParameterKind::FrameTranslation,
                    Some(k),
                    c,
                    format!("{}.{axis}", j.name),
                    false,
                );
            }
            for c in 0..2 {
                push(
                    ParameterKind::FrameTilt,
                    Some(k),
                    c,
                    format!("{}.tilt{}", j.name, c + 1),
                    false,
                );
            }
            push(
                ParameterKind::JointOffset,
                Some(k),
                0,
                format!("{}.offset", j.name),
                prismatic,
            );
        }
        for (c, axis) in XYZ.iter().enumerate() {
            push(ParameterKind::ToolTranslation, None, c, format!("tool.{axis}"), false);
        }
        for (c, axis) in XYZ.iter().enumerate() {
            push(ParameterKind::ToolRotation, None, c, format!("tool.r{axis}"), false);
        }
        ParameterLayout {
            parameters: p,
            tilt_basis: model.joints().iter().map(|j| perpendicular_basis(&j.axis)).collect(),
        }
    }

    /// Parameter indices in the order identification prefers them: joint
    /// offsets first (what an operator can act on), then the tool, the
    /// registration, frame tilts and frame translations. Where data cannot
    /// tell parameters apart, the earlier one carries the combination.
    pub fn priority(&self) -> Vec<usize> {
        let rank = |k: ParameterKind| match k {
            ParameterKind::JointOffset => 0,
            ParameterKind::ToolTranslation | ParameterKind::ToolRotation => 1,
            ParameterKind::RegistrationTranslation | ParameterKind::RegistrationRotation => 2,
            ParameterKind::FrameTilt => 3,
            ParameterKind::FrameTranslation => 4,
        };
        let mut order: Vec<usize> = (0..self.parameters.len()).collect();
        order.sort_by_key(|&i| rank(self.parameters[i].kind));
        order
    }

    pub fn len(&self) -> usize {
        self.parameters.len()
    }
    pub fn is_empty(&self) -> bool {
        self.parameters.is_empty()
    }

    /// The corrections that parameter values `theta` describe.
    pub fn corrections(&self, model: &RobotModel, theta: &[f64]) -> Corrections {
        let n = model.dof();
        let mut c = Corrections::none(n);
        let mut reg_t = Vector3::zeros();
        let mut reg_r = Vector3::zeros();
        let mut tool_t = Vector3::zeros();
        let mut tool_r = Vector3::zeros();
        let mut frame_t = vec![Vector3::zeros(); n];
        let mut tilt = vec![Vector3::zeros(); n];
        for (p, &v) in self.parameters.iter().zip(theta) {
            match p.kind {
                ParameterKind::RegistrationTranslation => reg_t[p.component] = v,
                ParameterKind::RegistrationRotation => reg_r[p.component] = v,
                ParameterKind::FrameTranslation => {
                    frame_t[p.joint.expect("frame parameters name a joint")][p.component] = v
                }
                ParameterKind::FrameTilt => {
                    let k = p.joint.expect("tilts name a joint");
                    tilt[k] += self.tilt_basis[k][p.component] * v;
                }
                ParameterKind::JointOffset => c.joint_offsets[p.joint.expect("offsets name a joint")] = v,
                ParameterKind::ToolTranslation => tool_t[p.component] = v,
                ParameterKind::ToolRotation => tool_r[p.component] = v,
            }
        }
        c.base_from_world = Isometry3::from_parts(Translation3::from(reg_t), UnitQuaternion::from_scaled_axis(reg_r));
        c.tool = Isometry3::from_parts(Translation3::from(tool_t), UnitQuaternion::from_scaled_axis(tool_r));
        for k in 0..n {
            c.joint_frames[k] = Isometry3::from_parts(
                Translation3::from(frame_t[k]),
                UnitQuaternion::from_scaled_axis(tilt[k]),
            );
        }
        c
    }

    /// Fills `rows` (6 × parameters) with the derivative of the predicted
    /// tool pose `[p; ω]` (base frame) at `q`, and returns the prediction.
    /// Derivatives are taken as small transforms applied on the right of the
    /// current corrections, which matches additive parameter steps to first
    /// order in the (small) corrections.
    pub fn predict_with_jacobian(&self, corrected: &CorrectedModel, q: &[f64], rows: &mut DMatrix<f64>) -> Pose {
        let model = &corrected.model;
        let n = model.dof();
        let mut frames: Vec<Option<Pose>> = vec![None; n];
        let mut root_from = Isometry3::identity();
        for (seg, joint) in model.segments() {
            root_from *= seg;
            frames[joint] = Some(root_from);
            root_from *= model.joint_motion(joint, q[joint]);
        }
        let root_from_tool = root_from * model.tail();
        let w = corrected.base_from_world;
        let world_tool = w * root_from_tool;
        let p_root = root_from_tool.translation.vector;
        let p_world = world_tool.translation.vector;
        rows.fill(0.0);
        let mut set = |col: usize, dp: Vector3<f64>, dw: Vector3<f64>| {
            for i in 0..3 {
                rows[(i, col)] = dp[i];
                rows[(i + 3, col)] = dw[i];
            }
        };
        for (col, p) in self.parameters.iter().enumerate() {
            let e = |c: usize| Vector3::ith(c, 1.0);
            match p.kind {
                ParameterKind::RegistrationTranslation => set(col, e(p.component), Vector3::zeros()),
                ParameterKind::RegistrationRotation => {
                    let a = e(p.component);
                    set(col, a.cross(&p_world), a)
                }
                ParameterKind::FrameTranslation | ParameterKind::FrameTilt | ParameterKind::JointOffset => {
                    let k = p.joint.expect("frame parameters name a joint");
                    let Some(f) = frames[k] else { continue };
                    let local = match p.kind {
                        ParameterKind::FrameTranslation => {
                            set(col, w.rotation * (f.rotation * e(p.component)), Vector3::zeros());
                            continue;
                        }
                        ParameterKind::FrameTilt => self.tilt_basis[k][p.component],
                        _ => model.joints()[k].axis.into_inner(),
                    };
                    let a = f.rotation * local;
                    if p.kind == ParameterKind::JointOffset && model.joints()[k].kind == JointKind::Prismatic {
                        set(col, w.rotation * a, Vector3::zeros());
                    } else {
                        set(
                            col,
                            w.rotation * a.cross(&(p_root - f.translation.vector)),
                            w.rotation * a,
                        );
                    }
                }
                ParameterKind::ToolTranslation => set(col, world_tool.rotation * e(p.component), Vector3::zeros()),
                ParameterKind::ToolRotation => set(col, Vector3::zeros(), world_tool.rotation * e(p.component)),
            }
        }
        world_tool
    }
}

/// Corrections to a model, as transforms: what a calibration hands on.
#[derive(Debug, Clone, PartialEq)]
pub struct Corrections {
    /// Correction to the mocap registration: `base_from_world_true = this · base_from_world`.
    pub base_from_world: Pose,
    /// Per controlled joint (config order): inserted right after its URDF origin.
    pub joint_frames: Vec<Pose>,
    /// Per controlled joint: added to the measured position (rad or m).
    pub joint_offsets: Vec<f64>,
    /// `link_from_tool_true = link_from_tool · this`.
    pub tool: Pose,
}

impl Corrections {
    pub fn none(dof: usize) -> Corrections {
        Corrections {
            base_from_world: Pose::identity(),
            joint_frames: vec![Pose::identity(); dof],
            joint_offsets: vec![0.0; dof],
            tool: Pose::identity(),
        }
    }

    /// The transform to append to joint `k`'s URDF origin: its frame
    /// correction, then its zero offset as a constant joint motion.
    pub fn origin_correction(&self, model: &RobotModel, k: usize) -> Pose {
        self.joint_frames[k] * model.joint_motion(k, self.joint_offsets[k])
    }

    /// These corrections after a small step `delta` (one value per layout
    /// parameter), each applied as the small transform its Jacobian column
    /// describes: left of the registration, right of each joint frame
    /// (after its offset) and right of the tool.
    pub fn step(&self, layout: &ParameterLayout, model: &RobotModel, delta: &[f64]) -> Corrections {
        let small = layout.corrections(model, delta);
        let mut next = self.clone();
        next.base_from_world = small.base_from_world * self.base_from_world;
        next.tool = self.tool * small.tool;
        for k in 0..model.dof() {
            let total = self.origin_correction(model, k) * small.origin_correction(model, k);
            let axis = model.joints()[k].axis.into_inner();
            if model.joints()[k].kind == JointKind::Prismatic {
                // A shift along the axis is the offset; the rest is the frame.
                let along = total.translation.vector.dot(&axis);
                next.joint_offsets[k] = along;
                next.joint_frames[k] = Isometry3::from_parts(
                    Translation3::from(total.translation.vector - axis * along),
                    total.rotation,
                );
            } else {
                // Swing–twist: the twist about the axis is the offset.
                let twist = twist_angle(&total.rotation, &axis);
                let swing = total.rotation * UnitQuaternion::from_axis_angle(&Unit::new_normalize(axis), -twist);
                next.joint_offsets[k] = twist;
                next.joint_frames[k] = Isometry3::from_parts(total.translation, swing);
            }
        }
        next
    }

    /// The parameter values these corrections amount to, in layout order
    /// (what [`ParameterLayout::corrections`] turns back into them).
    pub fn values(&self, layout: &ParameterLayout) -> Vec<f64> {
        let reg_r = self.base_from_world.rotation.scaled_axis();
        let tool_r = self.tool.rotation.scaled_axis();
        layout
            .parameters
            .iter()
            .map(|p| match p.kind {
                ParameterKind::RegistrationTranslation => self.base_from_world.translation.vector[p.component],
                ParameterKind::RegistrationRotation => reg_r[p.component],
                ParameterKind::FrameTranslation => {
                    self.joint_frames[p.joint.expect("frame parameters name a joint")]
                        .translation
                        .vector[p.component]
                }
                ParameterKind::FrameTilt => {
                    let k = p.joint.expect("tilts name a joint");
                    self.joint_frames[k]
                        .rotation
                        .scaled_axis()
                        .dot(&layout.tilt_basis[k][p.component])
                }
                ParameterKind::JointOffset => self.joint_offsets[p.joint.expect("offsets name a joint")],
                ParameterKind::ToolTranslation => self.tool.translation.vector[p.component],
                ParameterKind::ToolRotation => tool_r[p.component],
            })
            .collect()
    }

    /// Every controlled joint's origin correction, by name, for
    /// [`crate::kinematics::corrected_urdf`]. The registration correction is
    /// folded into the first joint of the chain (`W·S₁·C₁ = S₁·(S₁⁻¹·W·S₁)·C₁`),
    /// so the written chain predicts what motion capture sees; other
    /// branches of the URDF do not get it.
    pub fn origin_corrections(&self, model: &RobotModel) -> Vec<(String, Pose)> {
        let first = model.segments().next().map(|(s, k)| (*s, k));
        (0..model.dof())
            .map(|k| {
                let mut c = self.origin_correction(model, k);
                if let Some((s1, k1)) = first
                    && k1 == k
                {
                    c = s1.inverse() * self.base_from_world * s1 * c;
                }
                (model.joints()[k].name.clone(), c)
            })
            .collect()
    }

    /// The model with these corrections folded in.
    pub fn apply(&self, model: &RobotModel) -> CorrectedModel {
        let mut m = model.clone();
        for s in &mut m.segments {
            s.parent_from_joint *= self.origin_correction(model, s.joint);
        }
        m.tail *= self.tool;
        CorrectedModel {
            model: m,
            base_from_world: self.base_from_world,
        }
    }
}

/// A model with corrections applied, and the registration correction that
/// maps its base frame to where motion capture sees it.
#[derive(Debug, Clone)]
pub struct CorrectedModel {
    pub model: RobotModel,
    pub base_from_world: Pose,
}

impl CorrectedModel {
    /// The tool pose motion capture should report at measured joints `q`.
    pub fn predict(&self, q: &[f64]) -> Pose {
        self.base_from_world * self.model.forward(q)
    }
}

/// The angle of `rotation`'s twist about `axis` (swing–twist
/// decomposition): the part of a frame error that is a joint offset.
pub fn twist_angle(rotation: &UnitQuaternion<f64>, axis: &Vector3<f64>) -> f64 {
    let a = axis.normalize();
    let q = rotation.quaternion();
    2.0 * q.imag().dot(&a).atan2(q.w)
}

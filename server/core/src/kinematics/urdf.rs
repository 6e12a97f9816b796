//! Building a [`RobotModel`] from URDF text (parsed by `urdf-rs`).

use std::collections::{HashMap, HashSet};

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use urdf_rs::JointType;

use super::model::{Joint, JointKind, ModelError, ModelSpec, RobotModel, Segment};
use super::pose::pose_from_xyz_rpy;

fn kind_name(t: &JointType) -> &'static str {
    match t {
        JointType::Revolute => "revolute",
        JointType::Continuous => "continuous",
        JointType::Prismatic => "prismatic",
        JointType::Fixed => "fixed",
        JointType::Floating => "floating",
        JointType::Planar => "planar",
        JointType::Spherical => "spherical",
    }
}

fn finite(values: &[f64], what: impl FnOnce() -> String) -> Result<(), ModelError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(ModelError::NotFinite(what()))
    }
}

impl RobotModel {
    /// Builds the chain from the URDF root to `spec.end_effector_link`.
    /// Meshes are never loaded; only joints, links and origins matter.
    pub fn from_urdf(urdf: &str, spec: &ModelSpec) -> Result<RobotModel, ModelError> {
        let robot = urdf_rs::read_from_string(urdf).map_err(|e| ModelError::UrdfParse(e.to_string()))?;

        let link_names: HashSet<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
        let joints_by_name: HashMap<&str, &urdf_rs::Joint> =
            robot.joints.iter().map(|j| (j.name.as_str(), j)).collect();
        let mut parent_joint: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
        for j in &robot.joints {
            for link in [&j.parent.link, &j.child.link] {
                if !link_names.contains(link.as_str()) {
                    return Err(ModelError::UrdfParse(format!(
                        "joint `{}` refers to undefined link `{link}`",
                        j.name
                    )));
                }
            }
            if parent_joint.insert(j.child.link.as_str(), j).is_some() {
                return Err(ModelError::MultipleParents(j.child.link.clone()));
            }
        }
        if !link_names.contains(spec.end_effector_link.as_str()) {
            return Err(ModelError::UnknownLink(spec.end_effector_link.clone()));
        }

        // Walk from the end effector up to the root, then reverse.
        let mut chain: Vec<&urdf_rs::Joint> = Vec::new();
        let mut link = spec.end_effector_link.as_str();
        while let Some(j) = parent_joint.get(link) {
            if chain.len() > robot.joints.len() {
                return Err(ModelError::UrdfParse("the joint tree contains a cycle".into()));
            }
            chain.push(j);
            link = j.parent.link.as_str();
        }
        chain.reverse();
        let root_link = link.to_string();
        let on_chain: HashSet<&str> = chain.iter().map(|j| j.name.as_str()).collect();

        if spec.controlled_joints.is_empty() {
            return Err(ModelError::NoJoints);
        }
        let mut index: HashMap<&str, usize> = HashMap::new();
        let mut joints = Vec::with_capacity(spec.controlled_joints.len());
        for (i, name) in spec.controlled_joints.iter().enumerate() {
            let j = joints_by_name
                .get(name.as_str())
                .ok_or_else(|| ModelError::UnknownJoint(name.clone()))?;
            if index.insert(name.as_str(), i).is_some() {
                return Err(ModelError::DuplicateJoint(name.clone()));
            }
            let kind = match j.joint_type {
                JointType::Revolute | JointType::Continuous => JointKind::Revolute,
                JointType::Prismatic => JointKind::Prismatic,
                JointType::Fixed => return Err(ModelError::FixedJointControlled(name.clone())),
                ref other => {
                    return Err(ModelError::UnsupportedJointType {
                        joint: name.clone(),
                        kind: kind_name(other).into(),
                    });
                }
            };
            if !on_chain.contains(name.as_str()) {
                return Err(ModelError::JointNotOnChain {
                    joint: name.clone(),
                    link: spec.end_effector_link.clone(),
                });
            }
            let axis = Vector3::from(j.axis.xyz.0);
            finite(axis.as_slice(), || format!("axis of `{name}`"))?;
            let axis = Unit::try_new(axis, 1e-12).ok_or_else(|| ModelError::ZeroAxis(name.clone()))?;
            let (lower, upper) = match j.joint_type {
                JointType::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
                _ => (j.limit.lower, j.limit.upper),
            };
            if lower.is_nan() || upper.is_nan() {
                return Err(ModelError::NotFinite(format!("limits of `{name}`")));
            }
            if lower > upper {
                return Err(ModelError::InvertedLimits {
                    joint: name.clone(),
                    lower,
                    upper,
                });
            }
            let velocity_limit = (j.limit.velocity.is_finite() && j.limit.velocity > 0.0).then_some(j.limit.velocity);
            joints.push(Joint {
                name: name.clone(),
                kind,
                axis,
                lower,
                upper,
                velocity_limit,
            });
        }

        if spec.weights.len() != joints.len() {
            return Err(ModelError::WeightCount {
                expected: joints.len(),
                got: spec.weights.len(),
            });
        }
        for (j, &w) in joints.iter().zip(&spec.weights) {
            if !(w.is_finite() && w > 0.0) {
                return Err(ModelError::BadWeight {
                    joint: j.name.clone(),
                    weight: w,
                });
            }
        }
        for (name, value) in &spec.reference {
            if !joints_by_name.contains_key(name.as_str()) {
                return Err(ModelError::UnknownReferenceJoint(name.clone()));
            }
            finite(&[*value], || format!("reference of `{name}`"))?;
        }
        let reference: Vec<f64> = joints
            .iter()
            .map(|j| spec.reference.get(&j.name).copied().unwrap_or(0.0))
            .collect();
        let tool = spec.link_from_tool;
        finite(tool.translation.vector.as_slice(), || "tool offset".into())?;
        finite(tool.rotation.coords.as_slice(), || "tool offset".into())?;

        // Fold everything that does not move into constant transforms.
        let mut segments = Vec::new();
        let mut acc = Isometry3::identity();
        for j in &chain {
            finite(&j.origin.xyz.0, || format!("origin of `{}`", j.name))?;
            finite(&j.origin.rpy.0, || format!("origin of `{}`", j.name))?;
            acc *= pose_from_xyz_rpy(j.origin.xyz.0, j.origin.rpy.0);
            if let Some(&i) = index.get(j.name.as_str()) {
                segments.push(Segment {
                    parent_from_joint: acc,
                    joint: i,
                });
                acc = Isometry3::identity();
                continue;
            }
            let q = spec.reference.get(&j.name).copied().unwrap_or(0.0);
            let axis = Unit::try_new(Vector3::from(j.axis.xyz.0), 1e-12);
            match (&j.joint_type, axis) {
                (JointType::Fixed, _) => {}
                (JointType::Revolute | JointType::Continuous, Some(a)) => {
                    acc *= Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&a, q));
                }
                (JointType::Prismatic, Some(a)) => {
                    acc *= Isometry3::from_parts(Translation3::from(a.into_inner() * q), UnitQuaternion::identity());
                }
                (JointType::Revolute | JointType::Continuous | JointType::Prismatic, None) => {
                    return Err(ModelError::ZeroAxis(j.name.clone()));
                }
                (other, _) => {
                    return Err(ModelError::UnsupportedJointType {
                        joint: j.name.clone(),
                        kind: kind_name(other).into(),
                    });
                }
            }
        }
        // Segments must follow chain order for FK; `joint` maps to config order.
        Ok(RobotModel {
            joints,
            segments,
            tail: acc * tool,
            weights: spec.weights.clone(),
            reference,
            root_link,
            end_effector_link: spec.end_effector_link.clone(),
        })
    }
}

/// The URDF text with each named joint's `<origin>` replaced by
/// `origin · correction` (what calibration found). Only joints, links and
/// origins are read and written: elements urdf-rs does not model (gazebo
/// tags, transmissions) are not carried over.
pub fn corrected_urdf(urdf: &str, corrections: &[(String, Isometry3<f64>)]) -> Result<String, ModelError> {
    let mut robot = urdf_rs::read_from_string(urdf).map_err(|e| ModelError::UrdfParse(e.to_string()))?;
    for (name, correction) in corrections {
        let joint = robot
            .joints
            .iter_mut()
            .find(|j| &j.name == name)
            .ok_or_else(|| ModelError::UnknownJoint(name.clone()))?;
        let origin = pose_from_xyz_rpy(joint.origin.xyz.0, joint.origin.rpy.0) * correction;
        let t = origin.translation.vector;
        let (r, p, y) = origin.rotation.euler_angles();
        joint.origin.xyz = urdf_rs::Vec3([t.x, t.y, t.z]);
        joint.origin.rpy = urdf_rs::Vec3([r, p, y]);
    }
    urdf_rs::write_to_string(&robot).map_err(|e| ModelError::UrdfParse(e.to_string()))
}

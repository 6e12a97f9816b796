//! Building a [`RobotModel`] from a URDF ([`UrdfDocument`], parsed once).

use std::collections::{HashMap, HashSet};

use super::document::{UrdfDocument, UrdfJoint, UrdfJointType as JointType};
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use super::model::{Joint, JointKind, ModelError, ModelSpec, RobotModel, Segment};
use super::pose::pose_from_xyz_rpy;

fn kind_name(t: &JointType) -> &'static str {
    t.name()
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
        RobotModel::from_document(&UrdfDocument::parse(urdf)?, spec)
    }

    /// As [`RobotModel::from_urdf`], from a URDF already parsed.
    pub fn from_document(robot: &UrdfDocument, spec: &ModelSpec) -> Result<RobotModel, ModelError> {
        let link_names: HashSet<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
        let joints_by_name: HashMap<&str, &UrdfJoint> = robot.joints.iter().map(|j| (j.name.as_str(), j)).collect();
        let mut parent_joint: HashMap<&str, &UrdfJoint> = HashMap::new();
        for j in &robot.joints {
            for link in [&j.parent, &j.child] {
                if !link_names.contains(link.as_str()) {
                    return Err(ModelError::UrdfParse(format!(
                        "joint `{}` refers to undefined link `{link}`",
                        j.name
                    )));
                }
            }
            if parent_joint.insert(j.child.as_str(), j).is_some() {
                return Err(ModelError::MultipleParents(j.child.clone()));
            }
        }
        if !link_names.contains(spec.end_effector_link.as_str()) {
            return Err(ModelError::UnknownLink(spec.end_effector_link.clone()));
        }

        // Walk from the end effector up to the root, then reverse.
        let mut chain: Vec<&UrdfJoint> = Vec::new();
        let mut link = spec.end_effector_link.as_str();
        while let Some(j) = parent_joint.get(link) {
            if chain.len() > robot.joints.len() {
                return Err(ModelError::UrdfParse("the joint tree contains a cycle".into()));
            }
            chain.push(j);
            link = j.parent.as_str();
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
            let kind = match j.kind {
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
            let axis = Vector3::from(j.axis);
            finite(axis.as_slice(), || format!("axis of `{name}`"))?;
            let axis = Unit::try_new(axis, 1e-12).ok_or_else(|| ModelError::ZeroAxis(name.clone()))?;
            let (lower, upper) = match j.kind {
                JointType::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
                _ => (j.lower, j.upper),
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
            let velocity_limit = (j.velocity.is_finite() && j.velocity > 0.0).then_some(j.velocity);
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
            finite(&j.xyz, || format!("origin of `{}`", j.name))?;
            finite(&j.rpy, || format!("origin of `{}`", j.name))?;
            acc *= pose_from_xyz_rpy(j.xyz, j.rpy);
            if let Some(&i) = index.get(j.name.as_str()) {
                segments.push(Segment {
                    parent_from_joint: acc,
                    joint: i,
                });
                acc = Isometry3::identity();
                continue;
            }
            let q = spec.reference.get(&j.name).copied().unwrap_or(0.0);
            let axis = Unit::try_new(Vector3::from(j.axis), 1e-12);
            match (&j.kind, axis) {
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
/// `origin · correction` (what calibration found). Everything else in the
/// text is kept as it was.
pub fn corrected_urdf(urdf: &str, corrections: &[(String, Isometry3<f64>)]) -> Result<String, ModelError> {
    let doc = UrdfDocument::parse(urdf)?;
    let mut edits = Vec::new();
    for (name, correction) in corrections {
        let joint = doc.joint(name).ok_or_else(|| ModelError::UnknownJoint(name.clone()))?;
        let origin = pose_from_xyz_rpy(joint.xyz, joint.rpy) * correction;
        let t = origin.translation.vector;
        let (r, p, y) = origin.rotation.euler_angles();
        let element = UrdfDocument::origin_element([t.x, t.y, t.z], [r, p, y]);
        edits.push(match &joint.origin_span {
            Some(span) => (span.clone(), element),
            None => {
                // No origin yet: one goes right after the opening tag.
                let open = doc.text[joint.span.clone()].find('>').expect("an element's tag ends") + 1;
                let at = joint.span.start + open;
                (at..at, element)
            }
        });
    }
    Ok(doc.spliced(edits))
}

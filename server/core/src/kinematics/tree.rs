//! Every link of a URDF, not only the tool's chain: what a 3D view or a
//! recording's `/tf` needs to draw the whole robot. Controlled joints move
//! with the command; every other joint stays at its reference value.

use std::collections::{HashMap, HashSet};

use super::document::{UrdfDocument, UrdfJoint, UrdfJointType as JointType};
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use super::model::{JointKind, ModelError};
use super::pose::{Pose, pose_from_xyz_rpy};

/// How a tree joint moves its child link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TreeMotion {
    Fixed,
    Moving(JointKind),
}

/// One URDF joint: the transform from its parent link to its child link is
/// `origin · motion(q)`.
#[derive(Debug, Clone)]
pub struct TreeJoint {
    pub name: String,
    pub parent: String,
    pub child: String,
    pub origin: Isometry3<f64>,
    pub motion: TreeMotion,
    /// Unit axis in the joint frame (z for fixed joints, which never use it).
    pub axis: Unit<Vector3<f64>>,
    /// Position limits (rad or m); infinite when the URDF sets none.
    pub lower: f64,
    pub upper: f64,
    /// Index into the controlled joints (config order), when controlled.
    pub controlled: Option<usize>,
    /// The value used when the joint is not controlled.
    pub reference: f64,
}

/// The URDF's links and joints, parents before children.
#[derive(Debug, Clone)]
pub struct LinkTree {
    pub root: String,
    /// Topological order: a joint's parent link is the root or the child of
    /// an earlier joint.
    pub joints: Vec<TreeJoint>,
}

impl LinkTree {
    /// `controlled` names the commanded joints in config order; `reference`
    /// gives the value of any other joint by name (absent: 0).
    pub fn from_urdf(urdf: &str, controlled: &[String], reference: &HashMap<String, f64>) -> Result<Self, ModelError> {
        LinkTree::from_document(&UrdfDocument::parse(urdf)?, controlled, reference)
    }

    /// As [`LinkTree::from_urdf`], from a URDF already parsed.
    pub fn from_document(
        robot: &UrdfDocument,
        controlled: &[String],
        reference: &HashMap<String, f64>,
    ) -> Result<Self, ModelError> {
        let children: HashSet<&str> = robot.joints.iter().map(|j| j.child.as_str()).collect();
        let roots: Vec<&str> = robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|l| !children.contains(l))
            .collect();
        let [root] = roots[..] else {
            return Err(ModelError::UrdfParse(format!(
                "expected one root link, found {}",
                roots.len()
            )));
        };
        let index: HashMap<&str, usize> = controlled.iter().enumerate().map(|(i, n)| (n.as_str(), i)).collect();
        for name in controlled {
            if !robot.joints.iter().any(|j| &j.name == name) {
                return Err(ModelError::UnknownJoint(name.clone()));
            }
        }
        let mut placed: HashSet<&str> = HashSet::from([root]);
        let mut joints = Vec::with_capacity(robot.joints.len());
        // Repeated passes place each joint once its parent is placed; a pass
        // that places nothing means a link hangs off nothing (a cycle).
        let mut left: Vec<&UrdfJoint> = robot.joints.iter().collect();
        while !left.is_empty() {
            let before = left.len();
            let mut next = Vec::new();
            for j in left {
                if !placed.contains(j.parent.as_str()) {
                    next.push(j);
                    continue;
                }
                if !placed.insert(j.child.as_str()) {
                    return Err(ModelError::MultipleParents(j.child.clone()));
                }
                joints.push(tree_joint(j, index.get(j.name.as_str()).copied(), reference)?);
            }
            if next.len() == before {
                return Err(ModelError::UrdfParse("the joint tree contains a cycle".into()));
            }
            left = next;
        }
        Ok(LinkTree {
            root: root.to_string(),
            joints,
        })
    }

    /// `parent_from_child` of every joint (tree order) at the controlled
    /// joint positions `q` (config order).
    pub fn transforms(&self, q: &[f64]) -> Vec<Pose> {
        self.joints
            .iter()
            .map(|j| {
                let value = j.controlled.and_then(|i| q.get(i).copied()).unwrap_or(j.reference);
                j.origin * motion(j, value)
            })
            .collect()
    }

    /// `root_from_link` of every link, the root first, then each joint's child.
    pub fn link_poses(&self, q: &[f64]) -> Vec<(&str, Pose)> {
        let mut poses: Vec<(&str, Pose)> = vec![(self.root.as_str(), Pose::identity())];
        let mut by_name: HashMap<&str, Pose> = HashMap::from([(self.root.as_str(), Pose::identity())]);
        for (j, t) in self.joints.iter().zip(self.transforms(q)) {
            let pose = by_name[j.parent.as_str()] * t;
            by_name.insert(j.child.as_str(), pose);
            poses.push((j.child.as_str(), pose));
        }
        poses
    }
}

/// Radius of the generated rods (m): visible in a 3D view at arm's length.
const ROD_RADIUS_M: f64 = 0.02;

/// The URDF with a stick figure for links that have no `<visual>`: a rod
/// from the link's frame to each child joint's origin, and a ball at the
/// frame. A viewer that draws URDF visuals (Foxglove) then shows the robot,
/// not only its frames. Everything else in the text is kept as it was.
pub fn display_urdf(urdf: &str) -> Result<String, ModelError> {
    Ok(display_urdf_of(&UrdfDocument::parse(urdf)?))
}

/// As [`display_urdf`], from a URDF already parsed.
pub fn display_urdf_of(robot: &UrdfDocument) -> String {
    const MATERIAL: &str = r#"<material name="ilc_stick"><color rgba="0.54 0.58 0.65 1"/></material>"#;
    let mut edits = Vec::new();
    for link in robot.links.iter().filter(|l| !l.has_visual) {
        let mut visuals = format!(
            r#"<visual name="{}_ball"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="{}"/></geometry>{MATERIAL}</visual>"#,
            xml_escape(&link.name),
            1.5 * ROD_RADIUS_M
        );
        for (k, j) in robot.joints.iter().filter(|j| j.parent == link.name).enumerate() {
            let rod = Vector3::from(j.xyz);
            let length = rod.norm();
            if !(length >= 1e-4 && length.is_finite()) {
                continue;
            }
            // A URDF cylinder lies along its own z axis, centred on its origin.
            let turn = UnitQuaternion::rotation_between(&Vector3::z(), &rod)
                .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI));
            let (r, p, y) = turn.euler_angles();
            let centre = rod / 2.0;
            visuals.push_str(&format!(
                r#"<visual name="{}_rod{k}">{}<geometry><cylinder radius="{ROD_RADIUS_M}" length="{length}"/></geometry>{MATERIAL}</visual>"#,
                xml_escape(&link.name),
                UrdfDocument::origin_element([centre.x, centre.y, centre.z], [r, p, y]),
            ));
        }
        edits.push(robot.link_append(link, &visuals));
    }
    robot.spliced(edits)
}

/// Text for an XML attribute value.
fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('"', "&quot;")
}

fn motion(j: &TreeJoint, value: f64) -> Isometry3<f64> {
    match j.motion {
        TreeMotion::Fixed => Isometry3::identity(),
        TreeMotion::Moving(JointKind::Revolute) => Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&j.axis, value),
        ),
        TreeMotion::Moving(JointKind::Prismatic) => Isometry3::from_parts(
            Translation3::from(j.axis.into_inner() * value),
            UnitQuaternion::identity(),
        ),
    }
}

fn tree_joint(
    j: &UrdfJoint,
    controlled: Option<usize>,
    reference: &HashMap<String, f64>,
) -> Result<TreeJoint, ModelError> {
    let origin_values = j.xyz.iter().chain(&j.rpy);
    if !origin_values.into_iter().all(|v| v.is_finite()) {
        return Err(ModelError::NotFinite(format!("origin of `{}`", j.name)));
    }
    let (motion, lower, upper) = match j.kind {
        JointType::Fixed => (TreeMotion::Fixed, 0.0, 0.0),
        JointType::Continuous => (
            TreeMotion::Moving(JointKind::Revolute),
            f64::NEG_INFINITY,
            f64::INFINITY,
        ),
        JointType::Revolute => (TreeMotion::Moving(JointKind::Revolute), j.lower, j.upper),
        JointType::Prismatic => (TreeMotion::Moving(JointKind::Prismatic), j.lower, j.upper),
        ref other => {
            return Err(ModelError::UnsupportedJointType {
                joint: j.name.clone(),
                kind: format!("{other:?}").to_lowercase(),
            });
        }
    };
    if motion == TreeMotion::Fixed && controlled.is_some() {
        return Err(ModelError::FixedJointControlled(j.name.clone()));
    }
    let axis = match motion {
        TreeMotion::Fixed => Vector3::z_axis(),
        TreeMotion::Moving(_) => Unit::try_new(Vector3::from(j.axis), 1e-12)
            .filter(|a| a.iter().all(|v| v.is_finite()))
            .ok_or_else(|| ModelError::ZeroAxis(j.name.clone()))?,
    };
    let reference = reference.get(&j.name).copied().unwrap_or(0.0);
    if !reference.is_finite() {
        return Err(ModelError::NotFinite(format!("reference of `{}`", j.name)));
    }
    Ok(TreeJoint {
        name: j.name.clone(),
        parent: j.parent.clone(),
        child: j.child.clone(),
        origin: pose_from_xyz_rpy(j.xyz, j.rpy),
        motion,
        axis,
        lower,
        upper,
        controlled,
        reference,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{ModelSpec, RobotModel};

    const URDF: &str = r#"<robot name="t">
      <link name="base"/><link name="a"/><link name="b"/><link name="tip"/><link name="side"/>
      <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
        <origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
      <joint name="side_fixed" type="fixed"><parent link="a"/><child link="side"/><origin xyz="0 0.2 0" rpy="0 0 0"/></joint>
      <joint name="j2" type="revolute"><parent link="a"/><child link="b"/>
        <origin xyz="0.3 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
      <joint name="tip_fixed" type="fixed"><parent link="b"/><child link="tip"/><origin xyz="0.2 0 0" rpy="0 0 0"/></joint>
    </robot>"#;

    #[test]
    fn the_tool_link_lands_where_the_chain_model_puts_it() {
        let controlled = vec!["j1".to_string(), "j2".to_string()];
        let reference = HashMap::new();
        let tree = LinkTree::from_urdf(URDF, &controlled, &reference).unwrap();
        assert_eq!(tree.root, "base");
        assert_eq!(tree.joints.len(), 4);
        let spec = ModelSpec {
            controlled_joints: controlled.clone(),
            end_effector_link: "tip".into(),
            link_from_tool: Pose::identity(),
            weights: vec![1.0, 1.0],
            reference,
        };
        let model = RobotModel::from_urdf(URDF, &spec).unwrap();
        let q = [0.7, -0.4];
        let poses = tree.link_poses(&q);
        assert_eq!(poses.len(), 5);
        let tip = poses.iter().find(|(n, _)| *n == "tip").unwrap().1;
        let chain = model.forward(&q);
        assert!((tip.translation.vector - chain.translation.vector).norm() < 1e-12);
        assert!(tip.rotation.angle_to(&chain.rotation) < 1e-12);
    }

    #[test]
    fn links_without_visuals_get_a_rod_to_each_child_joint() {
        let display = display_urdf(URDF).unwrap();
        let xml = roxmltree::Document::parse(&display).unwrap();
        let a = xml
            .descendants()
            .find(|n| n.has_tag_name("link") && n.attribute("name") == Some("a"))
            .unwrap();
        let visuals: Vec<_> = a.children().filter(|n| n.has_tag_name("visual")).collect();
        // A ball, a rod to `side` (0.2 m along y) and one to `b` (0.3 m along x).
        assert_eq!(visuals.len(), 3);
        let three = |s: &str| -> [f64; 3] {
            let v: Vec<f64> = s.split_whitespace().map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        };
        for (v, (length, dir)) in visuals[1..].iter().zip([(0.2, Vector3::y()), (0.3, Vector3::x())]) {
            let cylinder = v
                .descendants()
                .find(|n| n.has_tag_name("cylinder"))
                .expect("a cylinder");
            let l: f64 = cylinder.attribute("length").unwrap().parse().unwrap();
            assert!((l - length).abs() < 1e-12);
            let origin = v.children().find(|n| n.has_tag_name("origin")).unwrap();
            let pose = pose_from_xyz_rpy(
                three(origin.attribute("xyz").unwrap()),
                three(origin.attribute("rpy").unwrap()),
            );
            // The cylinder's axis points at the child joint, and it is centred halfway.
            assert!((pose.rotation * Vector3::z() - dir).norm() < 1e-9);
            assert!((pose.translation.vector - dir * length / 2.0).norm() < 1e-9);
        }
        // The kinematics read from it are unchanged.
        let q = [0.3, 0.2];
        let controlled = vec!["j1".to_string(), "j2".to_string()];
        let before = LinkTree::from_urdf(URDF, &controlled, &HashMap::new()).unwrap();
        let after = LinkTree::from_urdf(&display, &controlled, &HashMap::new()).unwrap();
        for ((n1, p1), (n2, p2)) in before.link_poses(&q).iter().zip(&after.link_poses(&q)) {
            assert_eq!(n1, n2);
            assert!((p1.translation.vector - p2.translation.vector).norm() < 1e-12);
        }
    }

    #[test]
    fn a_fixed_joint_cannot_be_controlled_and_unknown_joints_are_named() {
        let e = LinkTree::from_urdf(URDF, &["tip_fixed".into()], &HashMap::new()).unwrap_err();
        assert_eq!(e, ModelError::FixedJointControlled("tip_fixed".into()));
        let e = LinkTree::from_urdf(URDF, &["nope".into()], &HashMap::new()).unwrap_err();
        assert_eq!(e, ModelError::UnknownJoint("nope".into()));
    }
}

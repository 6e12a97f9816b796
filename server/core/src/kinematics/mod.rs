//! Robot model, forward kinematics, Jacobian and the pose error.

mod document;
mod model;
mod pose;
mod tree;
mod urdf;

pub use document::{UrdfDocument, UrdfJoint, UrdfJointType, UrdfLink};
pub use model::{Joint, JointKind, ModelError, ModelSpec, RobotModel};
pub use pose::{Pose, PoseError, pose_error, pose_from_xyz_quat, pose_from_xyz_rpy};
pub use tree::{LinkTree, TreeJoint, TreeMotion, display_urdf, display_urdf_of};
pub use urdf::corrected_urdf;

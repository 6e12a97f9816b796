//! Where the tracked body and the mocap world sit: the tool frame in the
//! rigid body's frame (`body_from_tool`), the mocap world in the robot's
//! base frame (`base_from_world`, the registration) and which axis of the
//! world points up. Every pose source applies them the same way:
//! `base_from_world · (Y-up turn) · world_from_body · body_from_tool`.
//!
//! Each source's config section keeps the three keys at its top level
//! (`[server.mocap]`); serde cannot refuse unknown keys through a
//! flattened struct, so each section names them and hands over a
//! [`Placement`].

use ilc_core::kinematics::{Pose, pose_from_xyz_rpy};
use serde::Deserialize;

/// A rigid offset as configs write it: metres and roll-pitch-yaw radians.
#[derive(Debug, Clone, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct Offset {
    #[serde(default)]
    pub xyz: [f64; 3],
    #[serde(default)]
    pub rpy: [f64; 3],
}

impl Offset {
    pub fn pose(&self) -> Pose {
        pose_from_xyz_rpy(self.xyz, self.rpy)
    }
}

/// `up_axis`: which axis of the mocap world points up.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    Y,
    #[default]
    Z,
}

impl UpAxis {
    /// `base_from_world` of a Z-up world, with the turn from this axis first.
    pub fn registration(self, base_from_world: &Offset) -> Pose {
        match self {
            UpAxis::Z => base_from_world.pose(),
            UpAxis::Y => base_from_world.pose() * y_up_turn(),
        }
    }
}

/// The +90° turn about X that takes a Y-up world to a Z-up one.
pub fn y_up_turn() -> Pose {
    pose_from_xyz_rpy([0.0; 3], [std::f64::consts::FRAC_PI_2, 0.0, 0.0])
}

/// A pose source's placement, as configured.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Placement {
    pub body_from_tool: Offset,
    pub base_from_world: Offset,
    pub up_axis: UpAxis,
}

impl Placement {
    /// `base_from_world`, with the turn from a Y-up world first.
    pub fn registration(&self) -> Pose {
        self.up_axis.registration(&self.base_from_world)
    }

    /// `(registration, body_from_tool)`, as sources apply them.
    pub fn poses(&self) -> (Pose, Pose) {
        (self.registration(), self.body_from_tool.pose())
    }
}

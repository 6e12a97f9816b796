//! The solved registration as the operator sees it: the two transforms in
//! the form `[server.mocap]` takes them, the residuals, and the TOML to paste.

use ilc_core::kinematics::Pose;
use ilc_core::registration::{HeldPose, RegistrationError, register};
use serde::Serialize;

use crate::mocap::{UpAxis, y_up_turn};

/// A transform as the config writes it: metres and URDF roll-pitch-yaw (rad).
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct OffsetView {
    pub xyz: [f64; 3],
    pub rpy: [f64; 3],
}

impl OffsetView {
    fn of(p: &Pose) -> OffsetView {
        let (r, pi, y) = p.rotation.euler_angles();
        let t = p.translation.vector;
        OffsetView {
            xyz: [t.x, t.y, t.z],
            rpy: [r, pi, y],
        }
    }
}

/// What `register` found.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct RegistrationReport {
    /// Held poses used.
    pub poses: usize,
    /// `base_from_world` to configure, for the mocap world's `up_axis`
    /// (with `"y"` the turn to Z-up is applied before it).
    pub base_from_world: OffsetView,
    pub body_from_tool: OffsetView,
    pub up_axis: String,
    /// Root-mean-square and worst residual over the poses.
    pub rms_position_m: f64,
    pub rms_rotation_deg: f64,
    pub max_position_m: f64,
    pub max_rotation_deg: f64,
    /// Per pose: position (m) and rotation (°) residual.
    pub residuals: Vec<[f64; 2]>,
    /// Conditioning of the solution (large: the poses leave a direction undetermined).
    pub condition: f64,
    /// The `[server.mocap]` lines to paste.
    pub toml: String,
}

fn toml_array(v: &[f64; 3]) -> String {
    format!("[{:.6}, {:.6}, {:.6}]", v[0], v[1], v[2])
}

/// Solves the held poses for a mocap world whose vertical axis is `up_axis`.
pub fn solve(poses: &[HeldPose], up_axis: UpAxis) -> Result<RegistrationReport, RegistrationError> {
    let r = register(poses)?;
    let (configured, up) = match up_axis {
        UpAxis::Z => (r.base_from_world, "z"),
        UpAxis::Y => (r.base_from_world * y_up_turn().inverse(), "y"),
    };
    let world = OffsetView::of(&configured);
    let tool = OffsetView::of(&r.body_from_tool);
    let toml = format!(
        "# in [server.mocap]\nup_axis = \"{up}\"\n\n[server.mocap.base_from_world]\nxyz = {}\nrpy = {}\n\n[server.mocap.body_from_tool]\nxyz = {}\nrpy = {}\n",
        toml_array(&world.xyz),
        toml_array(&world.rpy),
        toml_array(&tool.xyz),
        toml_array(&tool.rpy)
    );
    let deg = f64::to_degrees;
    Ok(RegistrationReport {
        poses: poses.len(),
        base_from_world: world,
        body_from_tool: tool,
        up_axis: up.into(),
        rms_position_m: r.rms_position_m,
        rms_rotation_deg: deg(r.rms_rotation_rad),
        max_position_m: r.residuals.iter().map(|x| x.0).fold(0.0, f64::max),
        max_rotation_deg: deg(r.residuals.iter().map(|x| x.1).fold(0.0, f64::max)),
        residuals: r.residuals.iter().map(|(p, a)| [*p, deg(*a)]).collect(),
        condition: r.condition,
        toml,
    })
}

/// The console's registration in progress (`/api/registration`).
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct RegistrationView {
    /// Held poses captured so far.
    pub poses: usize,
    /// The solution from them, once they determine one.
    pub solution: Option<RegistrationReport>,
    /// Why there is no solution yet.
    pub unsolved: Option<String>,
}

impl RegistrationView {
    pub fn of(poses: &[HeldPose], up_axis: UpAxis) -> RegistrationView {
        let (solution, unsolved) = match solve(poses, up_axis) {
            Ok(r) => (Some(r), None),
            Err(e) => (None, Some(e.to_string())),
        };
        RegistrationView {
            poses: poses.len(),
            solution,
            unsolved,
        }
    }
}

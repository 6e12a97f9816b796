//! One held pose: the measured joints and the mocap rigid body, averaged
//! over a short window while the robot holds still.

use std::time::Duration;

use ilc_core::kinematics::{Pose, RobotModel};
use ilc_core::nalgebra::{Quaternion, Translation3, UnitQuaternion, Vector3};
use ilc_core::registration::HeldPose;

use crate::clock::Pacer;
use crate::mocap::MocapSource;
use crate::robot::{RobotLink, RobotStatus};

/// How a held pose is captured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CaptureSettings {
    /// Averaging window: long enough to beat mocap noise down, short
    /// enough that an operator waits for it (0.5 s = 60 frames at 120 Hz).
    pub window: Duration,
    /// Fewer tracked frames than this in the window: the tool was occluded.
    pub min_frames: usize,
    /// The mocap positions may spread this much (m) in the window; more
    /// means the robot or the rigid body was moving.
    pub max_spread_m: f64,
    /// The same for the measured joints (rad or m).
    pub max_joint_spread: f64,
}

impl Default for CaptureSettings {
    fn default() -> CaptureSettings {
        CaptureSettings {
            window: Duration::from_millis(500),
            min_frames: 20,
            max_spread_m: 0.002,
            max_joint_spread: 0.002,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CaptureError {
    #[error("the emergency stop (or a shutdown) ended the capture")]
    Stopped,
    #[error("the robot is not holding (it says {0:?}); capture a pose only while it holds still")]
    NotHolding(RobotStatus),
    #[error("the robot link failed: {0}")]
    Link(String),
    #[error("joint {joint} measured a non-finite position")]
    NonFinite { joint: usize },
    #[error("motion capture failed: {0}")]
    Mocap(String),
    #[error("only {got} tracked mocap frames in the window (at least {needed}): is the rigid body visible?")]
    TooFewFrames { got: usize, needed: usize },
    #[error("the tool moved {spread_m:.4} m during the capture (at most {limit_m} m): wait until it holds still")]
    Moving { spread_m: f64, limit_m: f64 },
    #[error("joint {joint} moved {spread:.4} during the capture (at most {limit}): wait until it holds still")]
    JointsMoving { joint: usize, spread: f64, limit: f64 },
}

/// The quaternion mean of nearby rotations: sign-aligned sum, normalised.
fn mean_rotation(qs: &[UnitQuaternion<f64>]) -> UnitQuaternion<f64> {
    let first = qs[0].coords;
    let sum = qs.iter().fold(ilc_core::nalgebra::Vector4::zeros(), |acc, q| {
        let c = q.coords;
        if c.dot(&first) < 0.0 { acc - c } else { acc + c }
    });
    UnitQuaternion::from_quaternion(Quaternion::from(sum))
}

/// Captures one held pose: `base_from_tool` from the measured joints (the
/// model's forward kinematics) and `world_from_body` as mocap streams it,
/// the source's present registration undone. Nothing is commanded: the link
/// gets heartbeats, one per control period of the window. `stop` is asked
/// every period (the e-stop): the capture ends at once when it says so.
pub fn capture_held_pose(
    link: &mut dyn RobotLink,
    mocap: &mut dyn MocapSource,
    pacer: &mut dyn Pacer,
    model: &RobotModel,
    settings: &CaptureSettings,
    stop: &dyn Fn() -> bool,
) -> Result<HeldPose, CaptureError> {
    // Drop what arrived before the window; an error here (silence, say)
    // recurs on the first poll in the window and is reported there.
    let _ = mocap.poll();
    let period = link.period_s();
    let periods = (settings.window.as_secs_f64() / period).ceil().max(1.0) as usize;
    let mut joints: Vec<Vec<f64>> = Vec::new();
    let mut poses: Vec<Pose> = Vec::new();
    for _ in 0..periods {
        if stop() {
            return Err(CaptureError::Stopped);
        }
        pacer.wait_period(period);
        mocap.idle(period);
        link.heartbeat().map_err(|e| CaptureError::Link(e.to_string()))?;
        let s = link.state().map_err(|e| CaptureError::Link(e.to_string()))?;
        if s.status != RobotStatus::Holding {
            return Err(CaptureError::NotHolding(s.status));
        }
        // A NaN would pass every spread check and poison the solve for good.
        if let Some(joint) = s.positions.iter().position(|v| !v.is_finite()) {
            return Err(CaptureError::NonFinite { joint });
        }
        joints.push(s.positions);
        let frames = mocap.poll().map_err(|e| CaptureError::Mocap(e.to_string()))?;
        poses.extend(frames.into_iter().filter_map(|f| f.pose));
    }
    if poses.len() < settings.min_frames {
        return Err(CaptureError::TooFewFrames {
            got: poses.len(),
            needed: settings.min_frames,
        });
    }
    let n = poses.len() as f64;
    let mean_t = poses.iter().map(|p| p.translation.vector).sum::<Vector3<f64>>() / n;
    let spread_m = poses
        .iter()
        .map(|p| (p.translation.vector - mean_t).norm())
        .fold(0.0, f64::max);
    if spread_m > settings.max_spread_m {
        return Err(CaptureError::Moving {
            spread_m,
            limit_m: settings.max_spread_m,
        });
    }
    let dof = joints[0].len();
    let mut q = vec![0.0; dof];
    for j in 0..dof {
        let (lo, hi) = joints
            .iter()
            .map(|s| s[j])
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
        if hi - lo > settings.max_joint_spread {
            return Err(CaptureError::JointsMoving {
                joint: j,
                spread: hi - lo,
                limit: settings.max_joint_spread,
            });
        }
        q[j] = joints.iter().map(|s| s[j]).sum::<f64>() / joints.len() as f64;
    }
    let rotations: Vec<UnitQuaternion<f64>> = poses.iter().map(|p| p.rotation).collect();
    let measured = Pose::from_parts(Translation3::from(mean_t), mean_rotation(&rotations));
    let (base_from_world, body_from_tool) = mocap.registration();
    Ok(HeldPose {
        base_from_tool: model.forward(&q),
        world_from_body: base_from_world.inverse() * measured * body_from_tool.inverse(),
    })
}

//! The paper's tasks as reference trajectories `X_ref(j)` of the tool frame,
//! sampled at the control rate, plus custom trajectories from timed poses.
//!
//! Both built-in tasks move rest to rest: the path parameter follows a
//! minimum-jerk profile, so velocity and acceleration are zero at both ends
//! and the robot can start from and stop at standstill.

mod custom;
mod plane;
mod shapes;

pub use custom::{TimedPose, TrajectoryError, resample};
pub use plane::{TaskPlane, axis_name};
pub use shapes::{GlassTask, LemniscateTask, minimum_jerk};

use crate::kinematics::Pose;

/// A reference trajectory: poses at a fixed sample period.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    pub sample_period_s: f64,
    pub poses: Vec<Pose>,
}

impl Trajectory {
    pub fn len(&self) -> usize {
        self.poses.len()
    }
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }
    pub fn duration_s(&self) -> f64 {
        self.poses.len().saturating_sub(1) as f64 * self.sample_period_s
    }
    /// Time of sample `j` (s).
    pub fn time_s(&self, j: usize) -> f64 {
        j as f64 * self.sample_period_s
    }
}

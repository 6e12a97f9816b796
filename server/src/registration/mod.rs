//! Mocap registration from held poses (`register`): capture what the robot
//! and motion capture say while the robot holds, and solve the hand–eye
//! problem of `ilc_core::registration` for `base_from_world` and
//! `body_from_tool`, reported as the `[server.mocap]` settings to use.
//! `Registration` (`held.rs`) is the console's component: the poses held
//! so far.

mod capture;
mod held;
mod solve;

pub use capture::{CaptureError, CaptureSettings, capture_held_pose};
pub use held::Registration;
pub use solve::{OffsetView, RegistrationReport, RegistrationView, solve};

/// Held poses one registration keeps (the console refuses more).
pub const MAX_POSES: usize = 64;

/// A capture refused: the registration holds [`MAX_POSES`] already.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("at most {MAX_POSES} held poses; clear them to start again")]
pub struct PosesFull;

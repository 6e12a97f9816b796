//! Mocap registration from held poses (`register`): capture what the robot
//! and motion capture say while the robot holds, and solve the hand–eye
//! problem of `ilc_core::registration` for `base_from_world` and
//! `body_from_tool`, reported as the `[server.mocap]` settings to use.

mod capture;
mod report;

pub use capture::{CaptureError, CaptureSettings, capture_held_pose};
pub use report::{OffsetView, RegistrationReport, RegistrationView, solve};

/// Held poses one registration keeps (the console refuses more).
pub const MAX_POSES: usize = 64;

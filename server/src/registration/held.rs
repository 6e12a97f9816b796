//! The `Registration` component: the held poses captured for mocap
//! registration (at most [`MAX_POSES`]) and the solve over them. Its one
//! lock guards the list and is never held during a capture or a solve.

use std::sync::Mutex;

use ilc_core::registration::HeldPose;

use super::{MAX_POSES, PosesFull, RegistrationView};
use crate::mocap::UpAxis;
use crate::sync::lock;

pub struct Registration {
    poses: Mutex<Vec<HeldPose>>,
    /// The mocap world's vertical axis, for the settings it suggests.
    up_axis: UpAxis,
}

impl Registration {
    pub fn new(up_axis: UpAxis) -> Registration {
        Registration {
            poses: Mutex::new(Vec::new()),
            up_axis,
        }
    }

    /// Refuses a capture that could not be kept: checked before the
    /// half-second capture, and again by [`Registration::keep`].
    pub fn check_room(&self) -> Result<(), PosesFull> {
        if lock(&self.poses).len() >= MAX_POSES {
            return Err(PosesFull);
        }
        Ok(())
    }

    /// Keeps a captured pose; the registration is solved outside the lock.
    pub fn keep(&self, pose: HeldPose) -> Result<RegistrationView, PosesFull> {
        let poses = {
            let mut kept = lock(&self.poses);
            if kept.len() >= MAX_POSES {
                return Err(PosesFull);
            }
            kept.push(pose);
            kept.clone()
        };
        Ok(RegistrationView::of(&poses, self.up_axis))
    }

    /// The poses so far and, once they determine it, the registration.
    pub fn view(&self) -> RegistrationView {
        let poses = lock(&self.poses).clone();
        RegistrationView::of(&poses, self.up_axis)
    }

    pub fn clear(&self) -> RegistrationView {
        lock(&self.poses).clear();
        // No poses: nothing to solve (cheap enough for an async handler).
        RegistrationView::of(&[], self.up_axis)
    }
}

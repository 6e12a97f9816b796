//! Motion capture: frames of the tool's pose (or its labeled markers) with
//! capture timestamps, and their alignment to the command timeline.

mod align;
pub mod natnet;
mod placement;
mod ros2;
mod source;

pub use align::{AlignedPoses, align_to_timeline};
pub use placement::{Offset, Placement, UpAxis, y_up_turn};
pub use ros2::{Ros2Mocap, Ros2MocapConfig};
pub use source::{MocapError, MocapFrame, MocapHealth, MocapSource};

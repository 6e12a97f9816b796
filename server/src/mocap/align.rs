//! Aligning motion-capture frames to the 120 Hz command timeline.

use ilc_core::kinematics::Pose;

use super::source::MocapFrame;

/// Poses at the timeline's instants, with the ones that could not be
/// measured marked.
#[derive(Debug, Clone, PartialEq)]
pub struct AlignedPoses {
    /// One pose per timeline instant; unmeasured instants hold the nearest
    /// measured pose so downstream arithmetic stays finite, and are flagged.
    pub poses: Vec<Pose>,
    /// `true` where no valid frames bracket the instant closely enough.
    pub gap: Vec<bool>,
}

impl AlignedPoses {
    pub fn gap_count(&self) -> usize {
        self.gap.iter().filter(|g| **g).count()
    }
    pub fn gap_fraction(&self) -> f64 {
        if self.gap.is_empty() {
            0.0
        } else {
            self.gap_count() as f64 / self.gap.len() as f64
        }
    }
}

/// Interpolates valid frames at each of `times_s` (position linearly,
/// orientation by slerp). An instant is a gap when the valid frames around it
/// are more than `max_bracket_s` apart or it lies outside them.
/// Returns `None` when there is no valid frame at all.
pub fn align_to_timeline(frames: &[MocapFrame], times_s: &[f64], max_bracket_s: f64) -> Option<AlignedPoses> {
    let valid: Vec<(f64, &Pose)> = frames
        .iter()
        .filter_map(|f| f.pose.as_ref().map(|p| (f.capture_time_s, p)))
        .collect();
    if valid.is_empty() {
        return None;
    }
    let mut poses = Vec::with_capacity(times_s.len());
    let mut gap = Vec::with_capacity(times_s.len());
    let mut i = 0;
    for &t in times_s {
        while i + 1 < valid.len() && valid[i + 1].0 <= t {
            i += 1;
        }
        let (t0, p0) = valid[i];
        if t < t0 {
            poses.push(*p0);
            gap.push(t0 - t > max_bracket_s / 2.0);
            continue;
        }
        match valid.get(i + 1) {
            Some(&(t1, p1)) => {
                let u = (t - t0) / (t1 - t0);
                poses.push(p0.lerp_slerp(p1, u));
                gap.push(t1 - t0 > max_bracket_s);
            }
            None => {
                poses.push(*p0);
                gap.push(t - t0 > max_bracket_s / 2.0);
            }
        }
    }
    Some(AlignedPoses { poses, gap })
}

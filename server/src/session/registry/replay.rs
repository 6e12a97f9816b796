//! Stored trial data and the learner's trial records, converted both ways
//! exactly: what a restart replays is bit for bit what was learned from.

use ilc_core::kinematics::Pose;
use ilc_core::nalgebra::{Quaternion, Translation3, UnitQuaternion};

use crate::control::{Fault, StopCause, TrialOutcome, TrialRecord};
use crate::mocap::AlignedPoses;
use crate::recording::TrialData;
use crate::session::Outcome;

/// A stored trial as the learner's record.
pub fn record_from(data: &TrialData, outcome: Outcome) -> TrialRecord {
    let poses = data.measured_poses.as_ref().map(|p| AlignedPoses {
        poses: p.iter().map(pose_from_row).collect(),
        gap: data.mocap_gap.clone().unwrap_or_else(|| vec![false; p.len()]),
    });
    let samples = data.times_s.len();
    let reason = data.aborted.clone().unwrap_or_default();
    TrialRecord {
        times_s: data.times_s.clone(),
        commanded: data.commanded.clone(),
        measured_joints: data.measured_joints.clone(),
        poses,
        mocap_frames: data.mocap_frames,
        invalid_mocap_frames: data.invalid_mocap_frames,
        // Counted among the invalid frames; not stored on its own.
        rejected_mocap_jumps: 0,
        started_unix_ns: 0,
        outcome: match (outcome, &data.aborted) {
            (Outcome::Completed, None) => TrialOutcome::Completed,
            (Outcome::Failed, _) => TrialOutcome::Failed {
                fault: Fault::Recorded(reason),
                samples,
            },
            _ => TrialOutcome::Aborted {
                cause: StopCause::Recorded(reason),
                samples,
            },
        },
    }
}

/// Rebuilt bit for bit (no renormalisation), so that replay is exact.
pub fn pose_from_row(r: &[f64; 7]) -> Pose {
    Pose::from_parts(
        Translation3::new(r[0], r[1], r[2]),
        UnitQuaternion::new_unchecked(Quaternion::new(r[6], r[3], r[4], r[5])),
    )
}

pub fn pose_row(p: &Pose) -> [f64; 7] {
    let t = p.translation.vector;
    let q = p.rotation.coords;
    [t.x, t.y, t.z, q.x, q.y, q.z, q.w]
}

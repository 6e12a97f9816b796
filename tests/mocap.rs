//! Marker fitting and alignment of mocap frames to the command timeline.

use ilc_console::mocap::{MocapFrame, align_to_timeline};
use ilc_core::kinematics::{pose_error, pose_from_xyz_rpy};
use ilc_core::markers::{FitError, fit_rigid};
use ilc_core::nalgebra::{Point3, Vector3};
use ilc_core::random::Rng;

fn markers() -> Vec<Vector3<f64>> {
    vec![
        Vector3::new(0.0, 0.06, 0.02),
        Vector3::new(0.04, -0.04, 0.02),
        Vector3::new(-0.05, -0.03, 0.02),
    ]
}

#[test]
fn rigid_fit_recovers_the_pose_exactly_and_degrades_gracefully_with_noise() {
    let mut rng = Rng::new(9);
    for _ in 0..50 {
        let truth = pose_from_xyz_rpy(
            [rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(0.0, 2.0)],
            [rng.range(-3.0, 3.0), rng.range(-1.5, 1.5), rng.range(-3.0, 3.0)],
        );
        let world: Vec<_> = markers().iter().map(|m| (truth * Point3::from(*m)).coords).collect();
        let fit = fit_rigid(&markers(), &world).unwrap();
        assert!(pose_error(&truth, &fit.world_from_body).amax() < 1e-12);
        assert!(fit.rms_residual_m < 1e-12);

        // 0.1 mm marker noise: sub-millimetre position, a few mrad orientation.
        let noisy: Vec<_> = world
            .iter()
            .map(|w| w + Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 1e-4)
            .collect();
        let fit = fit_rigid(&markers(), &noisy).unwrap();
        let e = pose_error(&truth, &fit.world_from_body);
        assert!(e.fixed_rows::<3>(0).norm() < 5e-4, "{e}");
        assert!(e.fixed_rows::<3>(3).norm() < 1e-2, "{e}");
    }
}

#[test]
fn rigid_fit_refuses_what_it_cannot_solve() {
    let m = markers();
    assert_eq!(fit_rigid(&m[..2], &m[..2]), Err(FitError::TooFewMarkers(2)));
    assert!(matches!(fit_rigid(&m, &m[..2]), Err(FitError::CountMismatch { .. })));
    let line = vec![Vector3::zeros(), Vector3::x(), Vector3::x() * 2.0];
    assert_eq!(fit_rigid(&line, &line), Err(FitError::Degenerate));
}

#[test]
fn alignment_interpolates_between_frames_and_flags_gaps() {
    let pose = |x: f64| pose_from_xyz_rpy([x, 0.0, 1.0], [0.0, 0.0, x]);
    // 100 Hz frames of x = t, with frames 10..16 lost.
    let frames: Vec<MocapFrame> = (0..50)
        .map(|i| {
            let t = i as f64 * 0.01;
            MocapFrame {
                capture_time_s: t,
                pose: if (10..16).contains(&i) { None } else { Some(pose(t)) },
            }
        })
        .collect();
    let times: Vec<f64> = (0..66).map(|j| j as f64 / 120.0).collect();
    let aligned = align_to_timeline(&frames, &times, 0.035).unwrap();
    for (j, &t) in times.iter().enumerate() {
        if !aligned.gap[j] && t <= 0.49 {
            assert!((aligned.poses[j].translation.x - t).abs() < 1e-12, "sample {j}");
            assert!((aligned.poses[j].rotation.euler_angles().2 - t).abs() < 1e-9);
        }
    }
    // Frames 9 and 16 are 70 ms apart: the samples between are gaps; after
    // the last frame (0.49 s) samples more than half a bracket later are too.
    let gaps: Vec<usize> = (0..66).filter(|&j| aligned.gap[j]).collect();
    assert!(
        gaps.iter()
            .all(|&j| (times[j] > 0.09 && times[j] < 0.16) || times[j] > 0.49 + 0.0175),
        "{gaps:?}"
    );
    assert!(gaps.contains(&12) && gaps.contains(&65) && !gaps.contains(&54));
    assert!(
        align_to_timeline(
            &[MocapFrame {
                capture_time_s: 0.0,
                pose: None
            }],
            &times,
            0.035
        )
        .is_none()
    );
}

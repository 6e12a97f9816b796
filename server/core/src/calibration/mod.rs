//! Kinematic calibration from measured joints and measured tool poses.
//!
//! Every recorded trial is calibration data: the joints the robot reported
//! and the tool pose motion capture saw at the same instant. Calibration
//! finds the corrections to the model ([`parameters`]) that make forward
//! kinematics of the measured joints agree with the measured poses:
//!
//! 1. it linearises the prediction at the nominal model and keeps only the
//!    combinations of parameters the data determine (an SVD of the
//!    column-scaled regressor, cut at a relative singular value), and
//!    reports the condition number and the combinations it dropped;
//! 2. it fits those by Levenberg–Marquardt, drops outlier samples by a
//!    robust (median/MAD) rule and refits;
//! 3. it reports every parameter with a standard error and how
//!    identifiable it is, and the residuals before and after.
//!
//! [`advise_postures`] then says which further postures would identify the
//! rest. Like [`crate::registration`], outcomes are values; nothing here
//! reads files or clocks.
//!
//! Gravity deflection is not modelled: without masses in the model it
//! cannot be told from joint offsets at the postures recorded, and is
//! absorbed by them near those postures.

mod advice;
mod parameters;
mod solve;

pub use advice::{PostureAdvice, PostureReport, advise_postures};
pub use parameters::{CorrectedModel, Corrections, Parameter, ParameterKind, ParameterLayout, twist_angle};
pub use solve::{
    Calibration, CalibrationError, CalibrationSample, CalibrationSettings, CalibrationStatus, ParameterEstimate,
    ResidualStats, WeakDirection, calibrate, residual_stats,
};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{ModelSpec, RobotModel, pose_from_xyz_rpy};
    use crate::random::Rng;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

    const ARM: &str = r#"<robot name="arm">
      <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="l4"/><link name="hand"/>
      <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.1"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.3 0 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/><origin xyz="0.25 0 0"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <joint name="j5" type="revolute"><parent link="l4"/><child link="hand"/><origin xyz="0.05 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
    </robot>"#;

    fn arm() -> RobotModel {
        let spec = ModelSpec {
            controlled_joints: ["j1", "j2", "j3", "j4", "j5"].map(String::from).to_vec(),
            end_effector_link: "hand".into(),
            link_from_tool: pose_from_xyz_rpy([0.1, 0.0, 0.02], [0.0, 0.3, 0.0]),
            weights: vec![1.0; 5],
            reference: Default::default(),
        };
        RobotModel::from_urdf(ARM, &spec).unwrap()
    }

    fn samples(truth: &CorrectedModel, n: usize, seed: u64) -> Vec<CalibrationSample> {
        let mut rng = Rng::new(seed);
        (0..n)
            .map(|i| {
                let q: Vec<f64> = (0..5).map(|_| rng.range(-1.2, 1.2)).collect();
                CalibrationSample {
                    trial: i / 10,
                    measured: truth.predict(&q),
                    joints: q,
                }
            })
            .collect()
    }

    fn perturbed(model: &RobotModel, seed: u64, frames: bool) -> Corrections {
        let mut rng = Rng::new(seed);
        let mut c = Corrections::none(model.dof());
        for k in 0..model.dof() {
            let t = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.003;
            let r = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.01;
            if frames {
                c.joint_frames[k] = Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_scaled_axis(r));
            }
            c.joint_offsets[k] = rng.normal() * 0.02;
        }
        if frames {
            c.tool = pose_from_xyz_rpy([0.004, -0.003, 0.002], [0.01, 0.0, -0.02]);
        }
        c
    }

    #[test]
    fn noise_free_poses_are_explained_exactly() {
        let model = arm();
        let truth = perturbed(&model, 3, true).apply(&model);
        let data = samples(&truth, 80, 5);
        let settings = CalibrationSettings {
            identify_registration: false,
            ..Default::default()
        };
        let cal = calibrate(&model, &data, &settings).unwrap();
        assert!(cal.before.rms_position_m > 5e-3, "{:?}", cal.before);
        assert!(cal.after.rms_position_m < 1e-7, "{:?}", cal.after);
        assert!(cal.after.rms_rotation_rad < 1e-7, "{:?}", cal.after);
        assert!(cal.rank < cal.estimates.len(), "redundancies exist and are found");
        assert_eq!(cal.outliers, 0);
    }

    #[test]
    fn an_outlier_is_rejected_and_noise_gives_honest_standard_errors() {
        let model = arm();
        let corrections = perturbed(&model, 7, false);
        let truth = corrections.apply(&model);
        let mut data = samples(&truth, 200, 11);
        let mut noise = Rng::new(13);
        for s in &mut data {
            let dp = Vector3::new(noise.normal(), noise.normal(), noise.normal()) * 2e-4;
            s.measured = Translation3::from(dp) * s.measured;
        }
        data[17].measured = Translation3::new(0.05, 0.0, 0.0) * data[17].measured;
        let settings = CalibrationSettings {
            identify_registration: false,
            ..Default::default()
        };
        let cal = calibrate(&model, &data, &settings).unwrap();
        assert_eq!(cal.outliers, 1);
        let mut inliers = data.clone();
        inliers.remove(17);
        let kept = residual_stats(&model, &cal.corrections, &inliers);
        assert!(kept.rms_position_m < 4e-4, "{kept:?}");
        // Without frame and tool errors the offsets are the truth itself
        // (nothing is regrouped into them): each within 4 standard errors.
        for k in 0..5 {
            let e = cal
                .estimates
                .iter()
                .find(|e| e.parameter.name == format!("j{}.offset", k + 1))
                .unwrap();
            if e.identifiability == 0.0 {
                continue;
            }
            assert!(e.standard_error > 0.0 && e.standard_error < 2e-3, "{e:?}");
            let truth = corrections.joint_offsets[k];
            assert!((e.value - truth).abs() < 4.0 * e.standard_error, "{e:?} vs {truth}");
        }
    }

    #[test]
    fn the_corrected_urdf_and_tool_give_the_corrected_model() {
        let model = arm();
        let mut c = perturbed(&model, 9, true);
        c.base_from_world = pose_from_xyz_rpy([0.01, -0.02, 0.005], [0.01, 0.02, -0.03]);
        let urdf = crate::kinematics::corrected_urdf(ARM, &c.origin_corrections(&model)).unwrap();
        let spec = ModelSpec {
            controlled_joints: ["j1", "j2", "j3", "j4", "j5"].map(String::from).to_vec(),
            end_effector_link: "hand".into(),
            link_from_tool: pose_from_xyz_rpy([0.1, 0.0, 0.02], [0.0, 0.3, 0.0]) * c.tool,
            weights: vec![1.0; 5],
            reference: Default::default(),
        };
        let written = RobotModel::from_urdf(&urdf, &spec).unwrap();
        let corrected = c.apply(&model);
        for q in [[0.0; 5], [0.3, -0.7, 1.1, 0.4, -1.9]] {
            let e = crate::kinematics::pose_error(&written.forward(&q), &corrected.predict(&q));
            assert!(e.norm() < 1e-9, "{e:?}");
        }
    }

    #[test]
    fn too_few_samples_and_bad_samples_are_refused() {
        let model = arm();
        let truth = Corrections::none(5).apply(&model);
        let data = samples(&truth, 5, 1);
        assert!(matches!(
            calibrate(&model, &data, &CalibrationSettings::default()),
            Err(CalibrationError::TooFewSamples { got: 5, .. })
        ));
        let mut data = samples(&truth, 40, 1);
        data[3].joints[2] = f64::NAN;
        assert_eq!(
            calibrate(&model, &data, &CalibrationSettings::default()).unwrap_err(),
            CalibrationError::NotFinite { index: 3 }
        );
    }

    #[test]
    fn posture_advice_finds_postures_for_an_unexcited_joint_and_names_structural_redundancy() {
        let model = arm();
        let truth = perturbed(&model, 3, true).apply(&model);
        // Only j1..j3 move: j4 and j5's frames are poorly seen.
        let mut rng = Rng::new(2);
        let data: Vec<CalibrationSample> = (0..60)
            .map(|i| {
                let q = vec![
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    0.0,
                    0.0,
                ];
                CalibrationSample {
                    trial: i / 10,
                    measured: truth.predict(&q),
                    joints: q,
                }
            })
            .collect();
        let cal = calibrate(&model, &data, &CalibrationSettings::default()).unwrap();
        let candidates: Vec<Vec<f64>> = (0..50)
            .map(|_| (0..5).map(|_| rng.range(-1.5, 1.5)).collect())
            .collect();
        let report = advise_postures(&model, &cal, &candidates, 3);
        assert!(!report.advice.is_empty());
        assert!(
            report
                .advice
                .iter()
                .any(|a| a.identifies.iter().any(|n| n.starts_with("j4") || n.starts_with("j5"))),
            "{report:?}"
        );
        assert!(!report.structural.is_empty(), "the registration duplicates j1's frame");
    }
}

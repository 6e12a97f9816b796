//! Forward kinematics and the Jacobian.

mod common;

use common::*;
use ilc_core::kinematics::{ModelError, RobotModel, pose_error};
use ilc_core::nalgebra::{Matrix6xX, Vector3};
use ilc_core::random::Rng;

#[test]
fn fk_matches_hand_computed_poses_of_a_small_chain() {
    let m = planar();
    let (a, b) = (0.4_f64, -0.9_f64);
    let d = 0.2;
    let p = m.forward(&[a, b, d]);
    // Tip: 1.0 along the first link, then (0.5 + d + 0.1) along the second.
    let expected = Vector3::new(
        a.cos() + (0.6 + d) * (a + b).cos(),
        a.sin() + (0.6 + d) * (a + b).sin(),
        0.2,
    );
    assert!((p.translation.vector - expected).norm() < 1e-12, "{p:?}");
    let yaw = p.rotation.euler_angles().2;
    assert!((yaw - (a + b)).abs() < 1e-12);
    // Zero configuration: straight along x.
    let p0 = m.forward(&[0.0, 0.0, 0.0]);
    assert!((p0.translation.vector - Vector3::new(1.6, 0.0, 0.2)).norm() < 1e-12);
    assert_eq!(m.root_link(), "base");
    assert!(m.joints()[1].upper.is_infinite(), "continuous joint has no limits");
}

#[test]
fn jacobian_matches_finite_differences_on_the_humanoid() {
    let robot = humanoid();
    let m = &robot.model;
    let mut rng = Rng::new(11);
    let mut jac = Matrix6xX::zeros(m.dof());
    for _ in 0..20 {
        let q = random_config(m, &mut rng, 0.8);
        let p = m.forward_with_jacobian(&q, &mut jac);
        assert!(pose_error(&p, &m.forward(&q)).norm() < 1e-12);
        let h = 1e-6;
        for k in 0..m.dof() {
            let mut qp = q.clone();
            let mut qm = q.clone();
            qp[k] += h;
            qm[k] -= h;
            // Central difference of the pose error: d/dθ of (X(θ+h) ⊖ X(θ-h)) / 2h.
            let fd = pose_error(&m.forward(&qp), &m.forward(&qm)) / (2.0 * h);
            let col = jac.column(k);
            assert!((fd - col).amax() < 1e-7, "joint {k}: fd {fd:?} vs J {col:?}");
        }
    }
}

#[test]
fn humanoid_matches_its_stated_dimensions() {
    let robot = humanoid();
    let m = &robot.model;
    assert_eq!(m.dof(), 15);
    assert_eq!(m.weights()[..7], [10.0; 7]);
    assert_eq!(m.weights()[7..], [1.0; 8]);
    // Zero pose: arm hanging; shoulder at 1.45 m, 0.14 m right; tool 0.67 + 0.05 m below.
    let p = m.forward(&[0.0; 15]);
    assert!(
        (p.translation.vector - Vector3::new(0.0, -0.14, 1.45 - 0.72)).norm() < 1e-12,
        "{p:?}"
    );
}

#[test]
fn model_errors_are_specific() {
    let urdf = planar_urdf();
    let mut spec = planar_spec();
    spec.controlled_joints[2] = "nope".into();
    assert_eq!(
        RobotModel::from_urdf(&urdf, &spec).unwrap_err(),
        ModelError::UnknownJoint("nope".into())
    );

    let mut spec = planar_spec();
    spec.end_effector_link = "hand".into();
    assert_eq!(
        RobotModel::from_urdf(&urdf, &spec).unwrap_err(),
        ModelError::UnknownLink("hand".into())
    );

    let mut spec = planar_spec();
    spec.controlled_joints.push("branch".into());
    spec.weights.push(1.0);
    assert!(matches!(
        RobotModel::from_urdf(&urdf, &spec),
        Err(ModelError::JointNotOnChain { .. })
    ));

    let mut spec = planar_spec();
    spec.controlled_joints.push("tip_joint".into());
    spec.weights.push(1.0);
    assert_eq!(
        RobotModel::from_urdf(&urdf, &spec).unwrap_err(),
        ModelError::FixedJointControlled("tip_joint".into())
    );

    let mut spec = planar_spec();
    spec.weights.pop();
    assert_eq!(
        RobotModel::from_urdf(&urdf, &spec).unwrap_err(),
        ModelError::WeightCount { expected: 3, got: 2 }
    );

    for bad in [0.0, -1.0, f64::NAN] {
        let mut spec = planar_spec();
        spec.weights[1] = bad;
        assert!(
            matches!(RobotModel::from_urdf(&urdf, &spec), Err(ModelError::BadWeight { .. })),
            "{bad}"
        );
    }

    let mut spec = planar_spec();
    spec.reference.insert("ghost".into(), 0.1);
    assert_eq!(
        RobotModel::from_urdf(&urdf, &spec).unwrap_err(),
        ModelError::UnknownReferenceJoint("ghost".into())
    );

    let inverted = urdf.replace(r#"lower="-3" upper="3""#, r#"lower="1" upper="-1""#);
    assert!(matches!(
        RobotModel::from_urdf(&inverted, &planar_spec()),
        Err(ModelError::InvertedLimits { joint, .. }) if joint == "shoulder"
    ));

    for broken in ["<robot name=\"x\"><link name=", "not xml at all", ""] {
        assert!(
            matches!(
                RobotModel::from_urdf(broken, &planar_spec()),
                Err(ModelError::UrdfParse(_))
            ),
            "{broken:?}"
        );
    }
    let dangling = urdf.replace(r#"<child link="tip"/>"#, r#"<child link="missing"/>"#);
    assert!(matches!(
        RobotModel::from_urdf(&dangling, &planar_spec()),
        Err(ModelError::UrdfParse(_))
    ));

    let mut m = planar();
    assert!(matches!(
        m.set_limits(0, 1.0, 0.0),
        Err(ModelError::InvertedLimits { .. })
    ));
}

#[test]
fn near_a_limit_is_five_percent_of_the_range_or_five_hundredths() {
    let model = planar();
    let margins: Vec<f64> = model.joints().iter().map(|j| j.near_limit_margin()).collect();
    // shoulder: range 6 rad → 0.3; elbow: continuous, never near; extend: range 0.3 m → the 0.05 floor.
    assert!((margins[0] - 0.3).abs() < 1e-12, "{margins:?}");
    assert_eq!(margins[1], f64::INFINITY);
    assert!((margins[2] - 0.05).abs() < 1e-12, "{margins:?}");
}

//! `ilc-console ik` end to end: CSV in, CSV out, summary, errors.

use crate::common;

use common::*;

#[test]
fn ik_command_solves_a_csv_and_reports_failures() {
    let robot = humanoid();
    let dir = tempfile::tempdir().unwrap();
    let centre = robot.model.forward(robot.model.reference());
    let mut targets = crate::core_fixtures::core_common::figure_eight(&centre, 0.1, 0.05, 10.0, 240);
    targets[100].translation.vector.x += 2.0; // one unreachable row
    let mut csv = String::from("x,y,z,qx,qy,qz,qw\n");
    for t in &targets {
        let v = t.translation.vector;
        let q = t.rotation.coords; // (i, j, k, w)
        csv += &format!("{},{},{},{},{},{},{}\n", v.x, v.y, v.z, q.x, q.y, q.z, q.w);
    }
    let input = write_temp(dir.path(), "targets.csv", &csv);
    let out = dir.path().join("joints.csv");
    let run = console_cli()
        .args(["ik", "--config", "config/humanoid.toml", "--targets"])
        .arg(&input)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(stdout.contains("samples:   240"), "{stdout}");
    assert!(stdout.contains("failures:  1"), "{stdout}");
    assert!(stdout.contains("row 101: infeasible"), "{stdout}");

    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let names: Vec<&str> = robot.model.joint_names().collect();
    assert_eq!(&header[..15], &names[..]);
    assert_eq!(
        &header[15..],
        [
            "status",
            "position_error_m",
            "orientation_error_rad",
            "restarts",
            "velocity_excess_joint"
        ]
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 240);
    // Each solved row's joints reproduce its target through FK.
    for (i, row) in rows.iter().enumerate() {
        let q: Vec<f64> = row[..15].iter().map(|v| v.parse().unwrap()).collect();
        let e = ilc_core::kinematics::pose_error(&targets[i], &robot.model.forward(&q));
        if i == 100 {
            assert_eq!(row[15], "infeasible");
            assert!(row[16].parse::<f64>().unwrap() > 1.0);
            // Beyond the reach sphere: provably unreachable, no restarts spent.
            assert_eq!(row[18], "0");
        } else {
            assert_eq!(row[15], "solved", "row {i}");
            row[18].parse::<u32>().unwrap();
            assert!(e.amax() <= 1e-5, "row {i}: {e:?}");
        }
    }
}

/// Runs `ik` with a config and returns what it printed on stderr.
fn ik_with_config(config: &std::path::Path, targets: &std::path::Path, out: &std::path::Path) -> String {
    let run = console_cli()
        .args(["ik", "--config"])
        .arg(config)
        .arg("--targets")
        .arg(targets)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(!run.status.success());
    String::from_utf8_lossy(&run.stderr).into_owned()
}

#[test]
fn ik_command_refuses_bad_files_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("header.csv", "a,b,c\n1,2,3\n", "header must be `x,y,z,qx,qy,qz,qw`"),
        ("empty.csv", "", "the file is empty"),
        (
            "nan.csv",
            "x,y,z,qx,qy,qz,qw\n0.5,0,1,0,0,0,1\n0.5,zz,1,0,0,0,1\n",
            "line 3, column `y`: `zz` is not a number",
        ),
        (
            "quat.csv",
            "x,y,z,qx,qy,qz,qw\n0.5,0,1,0,0,0,3\n",
            "line 2: quaternion is not unit length",
        ),
        (
            "width.csv",
            "x,y,z,qx,qy,qz,qw\n0.5,0,1\n",
            "line 2: expected 7 values, found 3",
        ),
    ];
    for (name, text, message) in cases {
        let input = write_temp(dir.path(), name, text);
        let run = console_cli()
            .args(["ik", "--targets"])
            .arg(&input)
            .arg("--out")
            .arg(dir.path().join("o.csv"))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success());
        assert!(stderr.contains(message), "{name}: {stderr}");
        assert!(!dir.path().join("o.csv").exists(), "nothing is written for bad input");
    }

    // Broken configs and URDFs.
    write_temp(dir.path(), "broken.urdf", "<robot name=\"x\"><link name=");
    let cfg = write_temp(
        dir.path(),
        "robot.toml",
        "urdf = \"broken.urdf\"\nend_effector_link = \"a\"\ncontrolled_joints = [\"j\"]\nweights = [1]\n",
    );
    let input = write_temp(dir.path(), "ok.csv", "x,y,z,qx,qy,qz,qw\n0.5,0,1,0,0,0,1\n");
    let stderr = ik_with_config(&cfg, &input, &dir.path().join("o.csv"));
    assert!(stderr.contains("broken.urdf: URDF does not parse"), "{stderr}");

    let cfg = write_temp(dir.path(), "bad.toml", "urdf = 3\n");
    let stderr = ik_with_config(&cfg, &input, &dir.path().join("o.csv"));
    assert!(stderr.contains("bad.toml") && stderr.contains("urdf"), "{stderr}");
}

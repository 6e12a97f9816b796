//! `ilc-console ik`: batch inverse kinematics from CSV to CSV.

use std::path::Path;
use std::time::Instant;

use super::anyhow_lite::Result;
use crate::config::{ConfigSource, load_robot_from};
use ilc_formats::csv::{parse_poses, write_rows};

pub fn run(config: Option<&Path>, targets: &Path, out: &Path) -> Result<()> {
    let robot = load_robot_from(&ConfigSource::from_arg(config))?;
    let text = std::fs::read_to_string(targets).map_err(|e| format!("cannot read {}: {e}", targets.display()))?;
    let poses = parse_poses(&text).map_err(|e| format!("{}: {e}", targets.display()))?;
    let mut ik = robot.solver();
    let started = Instant::now();
    let solution = ik.solve_trajectory(&poses)?;
    let seconds = started.elapsed().as_secs_f64();

    let names: Vec<&str> = robot.model.joint_names().collect();
    let header = names.iter().copied().chain([
        "status",
        "position_error_m",
        "orientation_error_rad",
        "restarts",
        "velocity_excess_joint",
    ]);
    let rows = solution.samples.iter().map(|s| {
        let mut row: Vec<String> = s.joints.iter().map(|v| v.to_string()).collect();
        row.push(s.status.as_str().into());
        row.push(format!("{:e}", s.position_error_m()));
        row.push(format!("{:e}", s.orientation_error_rad()));
        row.push(s.restarts.to_string());
        row.push(
            s.velocity_excess
                .map(|v| names[v.joint].to_string())
                .unwrap_or_default(),
        );
        row
    });
    std::fs::write(out, write_rows(header, rows)).map_err(|e| format!("cannot write {}: {e}", out.display()))?;

    let failures = solution.failures();
    let restarted = solution.samples.iter().filter(|s| s.restarts > 0).count();
    println!("samples:   {}", solution.samples.len());
    println!("failures:  {}", failures.len());
    println!("restarted: {restarted}");
    println!(
        "jumps:     {} (faster than the velocity limits)",
        solution.jumps().len()
    );
    for &i in failures.iter().take(10) {
        let s = &solution.samples[i];
        println!(
            "  row {}: {} (position {:.3e} m, orientation {:.3e} rad)",
            i + 1,
            s.status.as_str(),
            s.position_error_m(),
            s.orientation_error_rad()
        );
    }
    if failures.len() > 10 {
        println!("  ... and {} more", failures.len() - 10);
    }
    println!(
        "solve:     {:.1} ms total, {:.1} µs per sample (ε = {:e})",
        seconds * 1e3,
        seconds * 1e6 / solution.samples.len().max(1) as f64,
        robot.ik.tolerance
    );
    println!("wrote:     {}", out.display());
    Ok(())
}

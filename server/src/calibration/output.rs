//! What `calibrate` writes: a complete robot config that points at a
//! calibrated URDF, `calibration.json`, and an HTML report.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use ilc_core::calibration::{ParameterKind, ResidualStats};
use ilc_core::kinematics::{Pose, corrected_urdf, pose_from_xyz_rpy};
use ilc_plot::{Figure, LineStyle, Panel, Series, palette};
use serde_json::{Value, json};

use super::error::CalibrationError;
use super::run::CalibrationOutcome;
use crate::config::LoadedRobot;
use crate::recording::write_atomic;
use crate::report::{STYLE, esc, figure_html};

/// The files written, in the output folder.
#[derive(Debug, Clone)]
pub struct CalibrationFiles {
    pub robot_toml: PathBuf,
    pub urdf: PathBuf,
    pub json: PathBuf,
    pub html: PathBuf,
}

/// The calibrated URDF's name next to `robot.toml`.
pub const CALIBRATED_URDF: &str = "calibrated.urdf";

fn stats_json(s: &ResidualStats) -> Value {
    json!({
        "samples": s.samples,
        "rms_position_m": s.rms_position_m,
        "rms_rotation_rad": s.rms_rotation_rad,
        "max_position_m": s.max_position_m,
        "max_rotation_rad": s.max_rotation_rad,
    })
}

fn pose_json(p: &Pose) -> Value {
    let t = p.translation.vector;
    let (r, pi, y) = p.rotation.euler_angles();
    json!({"xyz": [t.x, t.y, t.z], "rpy": [r, pi, y]})
}

/// `calibration.json`: parameters with standard errors and identifiability,
/// the residuals before and after (training and held out), the weak
/// combinations and the posture advice.
pub fn calibration_json(robot: &LoadedRobot, outcome: &CalibrationOutcome) -> Value {
    let c = &outcome.calibration;
    let layout = &c.layout;
    json!({
        "robot_config": robot.source.path().display().to_string(),
        "status": c.status.as_str(),
        "iterations": c.iterations,
        "seconds": outcome.seconds,
        "parameters": c.estimates.iter().map(|e| json!({
            "name": e.parameter.name,
            "kind": e.parameter.kind.as_str(),
            "joint": e.parameter.joint.map(|k| robot.model.joints()[k].name.clone()),
            "unit": e.parameter.unit,
            "value": e.value,
            "standard_error": e.standard_error,
            "identifiability": e.identifiability,
            "identified": e.identifiability > 0.0,
        })).collect::<Vec<_>>(),
        "identifiability": {
            "parameters": c.estimates.len(),
            "identified": c.rank,
            "condition_number": c.condition,
            "correlation_inflation": c.correlation_inflation,
            "regrouped": c.weak_directions.iter().map(|w| json!({
                "relative_singular_value": w.relative_singular_value,
                "combination": w.loadings.iter().map(|&(i, v)| json!({"parameter": layout.parameters[i].name, "weight": v})).collect::<Vec<_>>(),
            })).collect::<Vec<_>>(),
        },
        "outliers": c.outliers,
        "residual": {"before": stats_json(&c.before), "after": stats_json(&c.after)},
        "held_out_residual": {
            "before": outcome.held_out_before.as_ref().map(stats_json),
            "after": outcome.held_out_after.as_ref().map(stats_json),
        },
        "recordings": outcome.recordings.iter().map(|r| json!({
            "path": r.path.display().to_string(),
            "task": r.task,
            "held_out": r.held_out,
            "samples": r.samples,
            "before": stats_json(&r.before),
            "after": stats_json(&r.after),
        })).collect::<Vec<_>>(),
        "corrections": {
            "registration": pose_json(&c.corrections.base_from_world),
            "tool": pose_json(&c.corrections.tool),
            "joint_offsets": robot.model.joint_names().zip(&c.corrections.joint_offsets).map(|(n, o)| json!({"joint": n, "offset": o})).collect::<Vec<_>>(),
        },
        "posture_advice": {
            "postures": outcome.postures.advice.iter().map(|a| json!({
                "joints": robot.model.joint_names().zip(&a.joints).map(|(n, q)| (n.to_string(), json!(q))).collect::<serde_json::Map<_, _>>(),
                "identifies": a.identifies,
                "strength": a.strength,
            })).collect::<Vec<_>>(),
            "not_identifiable_from_tool_poses": outcome.postures.structural,
        },
    })
}

/// `robot.toml`: the input config with `urdf` pointing at the calibrated
/// URDF and the tool offset corrected; joints, tasks, IK and simulation
/// sections as they were.
fn robot_toml(robot: &LoadedRobot, tool: &Pose) -> Result<String, CalibrationError> {
    let toml_error = |e: &dyn std::fmt::Display| CalibrationError::Toml {
        path: robot.path.clone(),
        message: e.to_string(),
    };
    let text = robot.source.text()?;
    let mut table: toml::Table = text.parse().map_err(|e| toml_error(&e))?;
    table.insert("urdf".into(), toml::Value::String(CALIBRATED_URDF.into()));
    let t = tool.translation.vector;
    let (r, p, y) = tool.rotation.euler_angles();
    let mut tool_table = toml::Table::new();
    tool_table.insert(
        "xyz".into(),
        toml::Value::try_from([t.x, t.y, t.z]).map_err(|e| toml_error(&e))?,
    );
    tool_table.insert(
        "rpy".into(),
        toml::Value::try_from([r, p, y]).map_err(|e| toml_error(&e))?,
    );
    table.insert("tool".into(), toml::Value::Table(tool_table));
    let body = toml::to_string(&table).map_err(|e| toml_error(&e))?;
    Ok(format!(
        "# Calibrated by `ilc-console calibrate` from {}.\n# See calibration.json and calibration.html next to this file.\n{body}",
        robot.path.display()
    ))
}

fn figures(robot: &LoadedRobot, outcome: &CalibrationOutcome) -> Vec<(String, Figure)> {
    let mut out = Vec::new();
    let mm = 1000.0;
    let mut fig = Figure::new(1100, 520, 96.0);
    fig.title = "Position residual per recording (rms), nominal and calibrated model".into();
    let series = |f: fn(&super::run::RecordingUse) -> f64, held: bool| -> Vec<[f64; 2]> {
        outcome
            .recordings
            .iter()
            .enumerate()
            .map(|(i, r)| {
                if r.held_out == held {
                    [i as f64 + 1.0, f(r) * mm]
                } else {
                    [i as f64 + 1.0, f64::NAN]
                }
            })
            .collect()
    };
    fig.panels.push(Panel {
        x_label: "recording".into(),
        y_label: "rms position residual (mm)".into(),
        y_log: true,
        x_range: Some((0.5, outcome.recordings.len() as f64 + 0.5)),
        series: vec![
            Series::line(
                "nominal",
                series(|r| r.before.rms_position_m, false),
                palette::RED,
                LineStyle::Solid,
            )
            .with_width(0.0)
            .with_markers(8.0),
            Series::line(
                "calibrated",
                series(|r| r.after.rms_position_m, false),
                palette::BLUE,
                LineStyle::Solid,
            )
            .with_width(0.0)
            .with_markers(8.0),
            Series::line(
                "nominal, held out",
                series(|r| r.before.rms_position_m, true),
                palette::ORANGE,
                LineStyle::Solid,
            )
            .with_width(0.0)
            .with_markers(11.0),
            Series::line(
                "calibrated, held out",
                series(|r| r.after.rms_position_m, true),
                palette::GREEN,
                LineStyle::Solid,
            )
            .with_width(0.0)
            .with_markers(11.0),
        ],
        legend: true,
        ..Default::default()
    });
    out.push(("Residual per recording".to_string(), fig));

    let mut fig = Figure::new(1100, 520, 96.0);
    fig.title = "Joint offsets with ±2σ (mrad); unidentified offsets are left out".into();
    let mut points = Vec::new();
    let mut bars = Vec::new();
    for e in &outcome.calibration.estimates {
        if e.parameter.kind != ParameterKind::JointOffset || e.identifiability == 0.0 {
            continue;
        }
        let x = e.parameter.joint.unwrap_or(0) as f64 + 1.0;
        points.push([x, e.value * mm]);
        bars.push(
            Series::line(
                "",
                vec![
                    [x, (e.value - 2.0 * e.standard_error) * mm],
                    [x, (e.value + 2.0 * e.standard_error) * mm],
                ],
                palette::BLUE,
                LineStyle::Solid,
            )
            .unlisted(),
        );
    }
    let mut series = vec![
        Series::line("offset", points, palette::BLUE, LineStyle::Solid)
            .with_width(0.0)
            .with_markers(8.0),
    ];
    series.extend(bars);
    fig.panels.push(Panel {
        x_label: format!("joint (1 = {}, config order)", robot.model.joints()[0].name),
        y_label: "offset (mrad)".into(),
        x_range: Some((0.5, robot.model.dof() as f64 + 0.5)),
        series,
        legend: true,
        ..Default::default()
    });
    out.push(("Joint offsets".to_string(), fig));
    out
}

fn stats_row(label: &str, s: Option<&ResidualStats>) -> String {
    match s {
        Some(s) => format!(
            "<tr><td>{}</td><td>{}</td><td>{:.2}</td><td>{:.3}</td><td>{:.2}</td><td>{:.3}</td></tr>",
            esc(label),
            s.samples,
            s.rms_position_m * 1000.0,
            s.rms_rotation_rad.to_degrees(),
            s.max_position_m * 1000.0,
            s.max_rotation_rad.to_degrees()
        ),
        None => format!(
            "<tr><td>{}</td><td colspan=\"5\" class=\"muted\">none held out</td></tr>",
            esc(label)
        ),
    }
}

/// The calibration report as one HTML page (plots embedded when a renderer is available).
pub fn calibration_html(
    robot: &LoadedRobot,
    outcome: &CalibrationOutcome,
    plots: &[(String, Vec<u8>)],
    plot_error: Option<&str>,
) -> String {
    let c = &outcome.calibration;
    let mut h = String::new();
    let _ = write!(
        h,
        r#"<!doctype html><html lang="en"><head><meta charset="utf-8"><title>Calibration report</title><style>{STYLE}</style></head><body>
<h1>Kinematic calibration</h1><p class="muted">Robot config {robot} · {n} recordings · {status} after {it} iterations in {secs:.2} s</p>
<dl><dt>Parameters</dt><dd>{np}, of which {rank} identified (condition number {cond:.1})</dd><dt>Outliers rejected</dt><dd>{out}</dd>
<dt>Residual correlation</dt><dd>standard errors inflated ×{infl:.2} for neighbouring samples</dd></dl>
<h2>Residuals</h2><table id="residuals"><thead><tr><th>data</th><th>samples</th><th>rms position (mm)</th><th>rms rotation (°)</th><th>max position (mm)</th><th>max rotation (°)</th></tr></thead><tbody>"#,
        robot = esc(&robot.path.display().to_string()),
        n = outcome.recordings.len(),
        status = c.status.as_str(),
        it = c.iterations,
        secs = outcome.seconds,
        np = c.estimates.len(),
        rank = c.rank,
        cond = c.condition,
        out = c.outliers,
        infl = c.correlation_inflation.sqrt(),
    );
    h.push_str(&stats_row("fit data, nominal model", Some(&c.before)));
    h.push_str(&stats_row("fit data, calibrated", Some(&c.after)));
    h.push_str(&stats_row("held out, nominal model", outcome.held_out_before.as_ref()));
    h.push_str(&stats_row("held out, calibrated", outcome.held_out_after.as_ref()));
    h.push_str("</tbody></table>");
    if let Some(e) = plot_error {
        let _ = write!(h, "<p class=\"muted\">Plots not drawn: {}</p>", esc(e));
    }
    for (title, png) in plots {
        h.push_str(&figure_html(title, png));
    }
    h.push_str("<h2>Parameters</h2><table id=\"parameters\"><thead><tr><th>parameter</th><th>value</th><th>standard error</th><th>unit</th><th>identifiability</th></tr></thead><tbody>");
    for e in &c.estimates {
        if e.identifiability == 0.0 {
            continue;
        }
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{:.3e}</td><td>{:.1e}</td><td>{}</td><td>{:.2}</td></tr>",
            esc(&e.parameter.name),
            e.value,
            e.standard_error,
            e.parameter.unit,
            e.identifiability
        );
    }
    h.push_str("</tbody></table><h2>Not identified</h2><p>Each parameter below is regrouped into the identified ones: the data determine only the combination shown.</p><ul>");
    for w in &c.weak_directions {
        let parts: Vec<String> = w
            .loadings
            .iter()
            .take(5)
            .map(|&(i, v)| format!("{:+.2}·{}", v, c.layout.parameters[i].name))
            .collect();
        let _ = write!(h, "<li>{}</li>", esc(&parts.join(" ")));
    }
    h.push_str("</ul><h2>Posture advice</h2>");
    if outcome.postures.advice.is_empty() {
        h.push_str("<p class=\"muted\">No candidate posture adds information the recordings lack.</p>");
    } else {
        h.push_str("<p>Holding these postures (or moving through them) would identify the parameters named.</p><table id=\"postures\"><thead><tr><th>#</th><th>joints (rad, config order)</th><th>identifies</th></tr></thead><tbody>");
        for (i, a) in outcome.postures.advice.iter().enumerate() {
            let q: Vec<String> = a.joints.iter().map(|v| format!("{v:.2}")).collect();
            let _ = write!(
                h,
                "<tr><td>{}</td><td>{}</td><td>{}</td></tr>",
                i + 1,
                q.join(", "),
                esc(&a.identifies.join(", "))
            );
        }
        h.push_str("</tbody></table>");
    }
    if !outcome.postures.structural.is_empty() {
        let _ = write!(
            h,
            "<p class=\"muted\">{} combinations cannot be identified from tool poses at any posture (the parameterisation is redundant there); they are harmless.</p>",
            outcome.postures.structural.len()
        );
    }
    h.push_str("</body></html>\n");
    h
}

/// Writes `robot.toml`, the calibrated URDF, `calibration.json` and
/// `calibration.html` into `dir` (each atomically). `render` draws the
/// report's figures as PNG (the console passes its warm renderer); a figure
/// it cannot draw is named in the report instead.
pub fn write_outputs(
    robot: &LoadedRobot,
    outcome: &CalibrationOutcome,
    dir: &Path,
    render: &dyn Fn(&Figure) -> Result<Vec<u8>, String>,
) -> Result<CalibrationFiles, CalibrationError> {
    std::fs::create_dir_all(dir).map_err(|source| CalibrationError::CreateDir {
        path: dir.to_path_buf(),
        source,
    })?;
    let c = &outcome.calibration.corrections;
    let (urdf_text, _) = robot.source.read_relative(&robot.config.urdf)?;
    let urdf = corrected_urdf(&urdf_text, &c.origin_corrections(&robot.model))?;
    let tool = pose_from_xyz_rpy(robot.config.tool.xyz, robot.config.tool.rpy) * c.tool;
    let files = CalibrationFiles {
        robot_toml: dir.join("robot.toml"),
        urdf: dir.join(CALIBRATED_URDF),
        json: dir.join("calibration.json"),
        html: dir.join("calibration.html"),
    };
    let write = |p: &Path, bytes: &[u8]| write_atomic(p, bytes);
    write(&files.urdf, urdf.as_bytes())?;
    write(&files.robot_toml, robot_toml(robot, &tool)?.as_bytes())?;
    let json = calibration_json(robot, outcome);
    write(
        &files.json,
        serde_json::to_string_pretty(&json).expect("serialises").as_bytes(),
    )?;
    let mut plots = Vec::new();
    let mut plot_error = None;
    for (title, fig) in figures(robot, outcome) {
        match render(&fig) {
            Ok(png) => plots.push((title, png)),
            Err(e) => plot_error = Some(e),
        }
    }
    write(
        &files.html,
        calibration_html(robot, outcome, &plots, plot_error.as_deref()).as_bytes(),
    )?;
    Ok(files)
}

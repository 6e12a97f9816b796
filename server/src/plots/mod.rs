//! The console's plots, in the spirit of the paper's Figs. 4–6, as
//! [`ilc_plot::Figure`]s built from a session's recorded data, and the
//! `Renderer` component (`renderer.rs`) that draws them.

mod renderer;

pub use renderer::Renderer;

use ilc_core::kinematics::{Pose, pose_error};
use ilc_plot::{Figure, LineStyle, Panel, Series, palette};

/// What the plots are made of (all from recordings; nothing from the simulator).
pub struct PlotData {
    pub sample_period_s: f64,
    pub reference: Vec<Pose>,
    /// (trial number, measured tool poses) for trial 1 and the trial shown against it.
    pub first: Option<(usize, Vec<Pose>)>,
    pub latest: Option<(usize, Vec<Pose>)>,
    /// (trial, e_norm) of evaluated trials.
    pub e_norms: Vec<(usize, f64)>,
    /// The shown trial's commanded joints, and the joints' names and limits.
    pub command: Option<(usize, Vec<Vec<f64>>)>,
    pub joint_names: Vec<String>,
    pub limits: Vec<(f64, f64)>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlotKind {
    /// The path in the task's own plane (its principal axes), with the
    /// out-of-plane deviation beside it.
    Path,
    PathXy,
    PathXz,
    PathYz,
    Convergence,
    Errors,
    Joints,
}

impl PlotKind {
    pub const ALL: [PlotKind; 7] = [
        PlotKind::Path,
        PlotKind::PathXy,
        PlotKind::PathXz,
        PlotKind::PathYz,
        PlotKind::Convergence,
        PlotKind::Errors,
        PlotKind::Joints,
    ];
    pub fn parse(name: &str) -> Option<PlotKind> {
        PlotKind::ALL.into_iter().find(|k| k.name() == name)
    }
    pub fn name(self) -> &'static str {
        match self {
            PlotKind::Path => "path",
            PlotKind::PathXy => "path-xy",
            PlotKind::PathXz => "path-xz",
            PlotKind::PathYz => "path-yz",
            PlotKind::Convergence => "convergence",
            PlotKind::Errors => "errors",
            PlotKind::Joints => "joints",
        }
    }
    pub fn title(self) -> &'static str {
        match self {
            PlotKind::Path => "Tool path in the task's plane",
            PlotKind::PathXy => "Tool path, x–y plane",
            PlotKind::PathXz => "Tool path, x–z plane",
            PlotKind::PathYz => "Tool path, y–z plane",
            PlotKind::Convergence => "Convergence",
            PlotKind::Errors => "Tracking errors",
            PlotKind::Joints => "Joint commands and limits",
        }
    }
}

fn xyz(p: &Pose) -> [f64; 3] {
    [p.translation.x, p.translation.y, p.translation.z]
}

/// Trial 1 (dash-dot, blue) and the shown trial (red, `latest_style`), if they exist and differ.
fn trial_series(d: &PlotData, values: &dyn Fn(&[Pose]) -> Vec<[f64; 2]>, latest_style: LineStyle) -> Vec<Series> {
    let mut series = Vec::new();
    if let Some((t, poses)) = &d.first {
        series.push(Series::line(
            format!("trial {t}"),
            values(poses),
            palette::BLUE,
            LineStyle::DashDot,
        ));
    }
    if let Some((t, poses)) = &d.latest
        && d.first.as_ref().is_none_or(|f| f.0 != *t)
    {
        series.push(Series::line(
            format!("trial {t}"),
            values(poses),
            palette::RED,
            latest_style,
        ));
    }
    series
}

fn path_panel(d: &PlotData, a: usize, b: usize, names: (&str, &str)) -> Panel {
    let pts = |poses: &[Pose]| poses.iter().map(|p| [xyz(p)[a], xyz(p)[b]]).collect::<Vec<_>>();
    let mut series =
        vec![Series::line("reference", pts(&d.reference), palette::BLACK, LineStyle::Solid).with_width(1.8)];
    series.extend(trial_series(d, &pts, LineStyle::Dashed));
    Panel {
        x_label: format!("{} (m)", names.0),
        y_label: format!("{} (m)", names.1),
        series,
        equal_aspect: true,
        legend: true,
        ..Default::default()
    }
}

/// The reference's plane: the path drawn in it (equal aspect, cm from the
/// path's centre) and, beside it, the distance from the plane over time.
fn task_plane_panels(fig: &mut Figure, d: &PlotData) {
    use ilc_core::nalgebra::Vector3;
    use ilc_core::tasks::{TaskPlane, axis_name};
    let at = |p: &Pose| Vector3::new(p.translation.x, p.translation.y, p.translation.z);
    let reference: Vec<Vector3<f64>> = d.reference.iter().map(at).collect();
    let Some(plane) = TaskPlane::of(&reference) else {
        fig.panels.push(Panel::default());
        return;
    };
    let cm = 100.0;
    let in_plane = |poses: &[Pose]| {
        poses
            .iter()
            .map(|p| {
                let q = plane.project(&at(p));
                [q[0] * cm, q[1] * cm]
            })
            .collect::<Vec<_>>()
    };
    let out_of_plane = |poses: &[Pose]| {
        poses
            .iter()
            .enumerate()
            .map(|(j, p)| [j as f64 * d.sample_period_s, plane.project(&at(p))[2] * cm])
            .collect::<Vec<_>>()
    };
    let mut series =
        vec![Series::line("reference", in_plane(&d.reference), palette::BLACK, LineStyle::Solid).with_width(1.8)];
    series.extend(trial_series(d, &in_plane, LineStyle::Dashed));
    fig.cols = 2;
    fig.panels.push(Panel {
        title: format!("plane of the reference (normal {})", axis_name(&plane.normal)),
        x_label: format!("along {} (cm)", axis_name(&plane.u)),
        y_label: format!("along {} (cm)", axis_name(&plane.v)),
        series,
        equal_aspect: true,
        legend: true,
        ..Default::default()
    });
    let mut side = vec![
        Series::line(
            "reference",
            out_of_plane(&d.reference),
            palette::BLACK,
            LineStyle::Solid,
        )
        .with_width(1.8),
    ];
    side.extend(trial_series(d, &out_of_plane, LineStyle::Dashed));
    fig.panels.push(Panel {
        title: "distance from the plane".into(),
        x_label: "time (s)".into(),
        y_label: format!("along {} (cm)", axis_name(&plane.normal)),
        series: side,
        legend: false,
        ..Default::default()
    });
}

/// Builds a plot of `kind` at the requested size.
pub fn figure(kind: PlotKind, d: &PlotData, width_px: u32, height_px: u32, dpi: f32) -> Figure {
    let mut fig = Figure::new(width_px, height_px, dpi);
    fig.title = kind.title().into();
    match kind {
        PlotKind::Path => task_plane_panels(&mut fig, d),
        PlotKind::PathXy => fig.panels.push(path_panel(d, 0, 1, ("x", "y"))),
        PlotKind::PathXz => fig.panels.push(path_panel(d, 0, 2, ("x", "z"))),
        PlotKind::PathYz => fig.panels.push(path_panel(d, 1, 2, ("y", "z"))),
        PlotKind::Convergence => {
            let pts: Vec<[f64; 2]> = d.e_norms.iter().map(|&(t, e)| [t as f64, e]).collect();
            let hi = pts.last().map(|p| p[0]).unwrap_or(1.0);
            fig.panels.push(Panel {
                x_label: "trial".into(),
                y_label: "e_norm (eq. 5)".into(),
                y_log: true,
                x_range: Some((0.5, hi + 0.5)),
                series: vec![Series::line("e_norm", pts, palette::BLUE, LineStyle::Solid).with_markers(7.0)],
                legend: true,
                ..Default::default()
            });
        }
        PlotKind::Errors => {
            fig.rows = 2;
            fig.cols = 3;
            let labels = ["x (cm)", "y (cm)", "z (cm)", "θx (deg)", "θy (deg)", "θz (deg)"];
            for (k, label) in labels.iter().enumerate() {
                let scale = if k < 3 { 100.0 } else { 180.0 / std::f64::consts::PI };
                let err = |poses: &[Pose]| -> Vec<[f64; 2]> {
                    d.reference
                        .iter()
                        .zip(poses)
                        .enumerate()
                        .map(|(j, (r, m))| [j as f64 * d.sample_period_s, pose_error(r, m)[k] * scale])
                        .collect()
                };
                let series = trial_series(d, &err, LineStyle::Solid);
                fig.panels.push(Panel {
                    title: format!("error in {}", &label[..label.find(' ').unwrap_or(label.len())]),
                    x_label: "time (s)".into(),
                    y_label: (*label).into(),
                    series,
                    legend: k == 0,
                    ..Default::default()
                });
            }
        }
        PlotKind::Joints => {
            let n = d.joint_names.len();
            fig.cols = 5;
            fig.rows = n.div_ceil(5).max(1);
            if let Some((t, cmd)) = &d.command {
                fig.title = format!("Joint commands of trial {t} and their limits");
                for k in 0..n {
                    let pts: Vec<[f64; 2]> = cmd
                        .iter()
                        .enumerate()
                        .map(|(j, q)| [j as f64 * d.sample_period_s, q[k]])
                        .collect();
                    let end = pts.last().map(|p| p[0]).unwrap_or(1.0);
                    let (lo, hi) = d.limits[k];
                    let mut series = vec![Series::line("command", pts, palette::BLUE, LineStyle::Solid)];
                    for (v, name) in [(lo, "lower limit"), (hi, "upper limit")] {
                        if v.is_finite() {
                            series.push(
                                Series::line(name, vec![[0.0, v], [end, v]], palette::GREY, LineStyle::Dashed)
                                    .unlisted(),
                            );
                        }
                    }
                    fig.panels.push(Panel {
                        title: d.joint_names[k].clone(),
                        x_label: "t (s)".into(),
                        y_label: "rad".into(),
                        series,
                        ..Default::default()
                    });
                }
            }
        }
    }
    fig
}

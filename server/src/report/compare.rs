//! The comparison of sessions as a report section: the convergence overlay
//! and a table of trials-to-target and final errors. Served as a page of its
//! own; its `<section>` can be pasted into any session report. The figure
//! (`comparison_figure`) is drawn here too, from the same comparison.

use std::fmt::Write as _;

use super::{STYLE, base64, esc, sci, utc};
use ilc_plot::{Figure, LineStyle, Panel, Series, palette};

use crate::session::{ComparedSession, Comparison};

/// The section alone (`<section id="comparison">…</section>`).
pub fn section(c: &Comparison, plot_png: &[u8]) -> String {
    let mut h = String::new();
    let ids: Vec<String> = c.sessions.iter().map(|s| format!("#{}", s.id)).collect();
    let _ = write!(
        h,
        r#"<section id="comparison"><h2>Comparison of sessions {}</h2>
<p class="muted">Target e_norm {:.3e}: the first trial at or below it counts as reached.</p>
<figure><img alt="Convergence of the compared sessions" src="data:image/png;base64,{}"></figure>
<table><thead><tr><th>Session</th><th>Task</th><th>Created</th><th>Law</th><th>Γ</th><th>Filter</th><th>Trials</th><th>Trials to target</th><th>Best e_norm</th><th>Final e_norm</th><th>Final max position error (mm)</th><th>Final max orientation error (deg)</th><th>Stopped because</th></tr></thead><tbody>"#,
        esc(&ids.join(", ")),
        c.target_e_norm,
        base64(plot_png)
    );
    for s in &c.sessions {
        let filter = if s.settings.filter_enabled {
            format!("order {}, {} Hz", s.settings.filter_order, s.settings.filter_cutoff_hz)
        } else {
            "off".into()
        };
        let created = utc(s.created_unix_s);
        let _ = write!(
            h,
            r#"<tr><td>#{}</td><td>{}</td><td><time datetime="{created}">{created}</time></td><td>{}</td><td>{:?}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>"#,
            s.id,
            esc(&s.task),
            s.settings.law.kind().as_str(),
            s.settings.gamma,
            filter,
            s.trials,
            s.trials_to_target.map_or("not reached".to_string(), |t| t.to_string()),
            sci(s.best_e_norm),
            sci(s.final_e_norm),
            s.final_max_position_error_m
                .map_or("–".into(), |v| format!("{:.2}", v * 1e3)),
            s.final_max_orientation_error_rad
                .map_or("–".into(), |v| format!("{:.2}", v.to_degrees())),
            esc(s.stopped_because.as_deref().unwrap_or("–")),
        );
    }
    h.push_str("</tbody></table></section>");
    h
}

/// The section as a self-contained page.
pub fn page(c: &Comparison, plot_png: &[u8]) -> String {
    format!(
        r#"<!doctype html><html lang="en"><head><meta charset="utf-8"><title>ILC session comparison</title>
<style>{STYLE}</style></head><body>
<h1>Session comparison</h1>{}</body></html>"#,
        section(c, plot_png)
    )
}

/// The convergence of compared sessions on one log axis, with the target.
pub fn comparison_figure(c: &Comparison, width_px: u32, height_px: u32, dpi: f32) -> Figure {
    let mut fig = Figure::new(width_px, height_px, dpi);
    fig.title = "Convergence of the compared sessions".into();
    let mut series = Vec::new();
    let mut last = 1.0_f64;
    for (k, s) in c.sessions.iter().enumerate() {
        let pts: Vec<[f64; 2]> = s.convergence.iter().map(|c| [c.trial as f64, c.e_norm]).collect();
        last = pts.iter().map(|p| p[0]).fold(last, f64::max);
        let style = if k < palette::CYCLE.len() {
            LineStyle::Solid
        } else {
            LineStyle::Dashed
        };
        series.push(
            Series::line(compared_label(s), pts, palette::CYCLE[k % palette::CYCLE.len()], style).with_markers(6.0),
        );
    }
    series.push(Series::line(
        "target",
        vec![[0.5, c.target_e_norm], [last + 0.5, c.target_e_norm]],
        palette::GREY,
        LineStyle::Dashed,
    ));
    fig.panels.push(Panel {
        x_label: "trial".into(),
        y_label: "e_norm (eq. 5)".into(),
        y_log: true,
        x_range: Some((0.5, last + 0.5)),
        series,
        legend: true,
        ..Default::default()
    });
    fig
}

/// `#3 secant γ 0.5 fc 1 Hz`: what tells compared sessions apart.
pub fn compared_label(s: &ComparedSession) -> String {
    let g = s.settings.gamma.0.values();
    let gamma = if g.iter().all(|v| *v == g[0]) {
        format!("{}", g[0])
    } else {
        format!("{g:?}")
    };
    let filter = if s.settings.filter_enabled {
        format!("fc {} Hz", s.settings.filter_cutoff_hz)
    } else {
        "no filter".into()
    };
    format!("#{} {} γ {gamma} {filter}", s.id, s.settings.law.kind().as_str())
}

//! Session reports: a self-contained HTML page (plots embedded, prints to
//! PDF cleanly) and a ZIP bundle with the report, `summary.json`, the learned
//! joint command and every trial's MCAP recording.

mod bundle;
pub mod compare;

use std::fmt::Write as _;
use std::path::PathBuf;

pub use bundle::{BundleEntry, EntrySource, write_zip};
pub use compare::comparison_figure;

use crate::journal::JournalRow;
use crate::recording::TrialData;
use crate::session::{Outcome, SessionView};

pub(crate) fn base64(data: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(data.len().div_ceil(3) * 4);
    for c in data.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= c.len() {
                out.push(T[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// A PNG as an embedded `<figure>` with its title as alt text and caption.
pub(crate) fn figure_html(title: &str, png: &[u8]) -> String {
    format!(
        "<figure><img alt=\"{t}\" src=\"data:image/png;base64,{}\"><figcaption>{t}</figcaption></figure>",
        base64(png),
        t = esc(title)
    )
}

pub(crate) fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn sci(v: Option<f64>) -> String {
    v.map(|v| format!("{v:.3e}")).unwrap_or_else(|| "–".into())
}

/// The reports' stylesheet (session and calibration reports look alike).
pub(crate) const STYLE: &str = r#"body{font:14px/1.45 system-ui,-apple-system,"Segoe UI",sans-serif;color:#1b1d22;margin:2rem auto;max-width:1100px;padding:0 1rem}
h1{font-size:1.6rem;margin-bottom:.2rem} h2{font-size:1.15rem;margin-top:2rem;border-bottom:1px solid #ccd;padding-bottom:.2rem}
table{border-collapse:collapse;width:100%;font-variant-numeric:tabular-nums} th,td{border-bottom:1px solid #e3e5ea;padding:.3rem .5rem;text-align:left}
th{background:#f4f5f8} .muted{color:#667} figure{margin:1rem 0;page-break-inside:avoid} figure img{width:100%;border:1px solid #e3e5ea}
.aborted{color:#a33} dl{display:grid;grid-template-columns:max-content 1fr;gap:.2rem 1rem} dt{color:#556}
@media print{body{margin:0;max-width:none} h2{page-break-after:avoid} table{page-break-inside:auto} tr{page-break-inside:avoid}}
"#;

/// What the report says about the learned command.
pub struct CommandSummary {
    pub trial: usize,
    pub samples: usize,
    /// (joint, min, max, peak speed rad/s)
    pub joints: Vec<(String, f64, f64, f64)>,
}

/// The report as one HTML document.
pub fn html(
    view: &SessionView,
    robot: &str,
    plots: &[(String, Vec<u8>)],
    command: Option<&CommandSummary>,
    audit: &[JournalRow],
    watchers: &[String],
) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        r#"<!doctype html><html lang="en"><head><meta charset="utf-8"><title>ILC session {id} report</title>
<style>{style}</style></head><body>
<h1>Session {id}: {task}</h1><p class="muted">Task-space iterative learning control · robot config {robot}</p>
<dl><dt>Robot</dt><dd>{robot}</dd><dt>Task</dt><dd>{task}</dd><dt>Created</dt><dd><time datetime="{created}">{created}</time> by {by}</dd><dt>Duration</dt><dd>{duration}</dd><dt>Operators</dt><dd>{operators}</dd><dt>Watched live</dt><dd>{watchers}</dd><dt>State</dt><dd>{state}{stopped}</dd><dt>Best trial</dt><dd>{best}</dd>
<dt>Law</dt><dd>{law}</dd><dt>Γ</dt><dd>{gamma:?}</dd><dt>Filter</dt><dd>{filter}</dd><dt>Stop rule</dt><dd>patience {patience}, budget {budget} trials</dd></dl>
"#,
        style = STYLE,
        id = view.id,
        task = esc(&view.task),
        robot = esc(robot),
        created = utc(view.created_unix_s),
        duration = duration(view),
        operators = esc(&operators(view).join(", ")),
        watchers = if watchers.is_empty() {
            "nobody".to_string()
        } else {
            esc(&watchers.join(", "))
        },
        by = esc(&view.created_by),
        state = view.state.as_str(),
        stopped = view
            .stopped_because
            .as_ref()
            .map(|s| format!(" ({})", esc(s)))
            .unwrap_or_default(),
        best = view
            .best_trial
            .map(|t| format!("trial {t}, e_norm {}", sci(view.best_e_norm)))
            .unwrap_or_else(|| "–".into()),
        law = esc(view.settings.law.kind().as_str()),
        gamma = view.settings.gamma.0.values(),
        filter = if view.settings.filter_enabled {
            format!(
                "Butterworth order {}, {} Hz, zero phase, {} samples of padding",
                view.settings.filter_order, view.settings.filter_cutoff_hz, view.settings.filter_padlen
            )
        } else {
            "off".into()
        },
        patience = view.settings.patience,
        budget = view.settings.max_trials,
    );
    h.push_str("<h2>Trials</h2><table id=\"trials\"><thead><tr><th>trial</th><th>e_norm</th><th>max position error (m)</th><th>max orientation error (rad)</th><th>approved by</th><th>outcome</th><th>learned from</th><th>mocap gaps</th></tr></thead><tbody>");
    for t in &view.trials {
        let _ = write!(
            h,
            "<tr class=\"{cls}\"><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.1} %</td></tr>",
            t.trial,
            sci(t.e_norm),
            sci(t.max_position_error_m),
            sci(t.max_orientation_error_rad),
            esc(&t.approved_by),
            esc(t.outcome.as_str()),
            if t.learned_from { "yes" } else { "no" },
            t.mocap_gap_fraction * 100.0,
            cls = if t.outcome == Outcome::Completed { "" } else { "aborted" },
        );
    }
    h.push_str("</tbody></table>");
    let notes: Vec<String> = view
        .trials
        .iter()
        .filter_map(|t| {
            let mut n = Vec::new();
            if let Some(r) = &t.abort_reason {
                n.push(format!("aborted after {} samples: {}", t.samples, esc(r)));
            }
            if t.mocap_gap_fraction > 0.0 {
                n.push(format!(
                    "{:.1} % of samples without motion capture{}",
                    t.mocap_gap_fraction * 100.0,
                    if t.learned_from { "" } else { ", not learned from" }
                ));
            }
            (!n.is_empty()).then(|| format!("<li>Trial {}: {}</li>", t.trial, n.join("; ")))
        })
        .collect();
    if !notes.is_empty() {
        let _ = write!(h, "<h2>Aborted trials and mocap gaps</h2><ul>{}</ul>", notes.join(""));
    }
    h.push_str("<h2>Parameter changes</h2>");
    if view.changes.is_empty() && view.rejected.is_empty() {
        h.push_str("<p class=\"muted\">None: the session ran with its initial settings.</p>");
    } else {
        h.push_str("<table id=\"changes\"><thead><tr><th>from trial</th><th>what</th><th>value</th><th>by</th></tr></thead><tbody>");
        for c in &view.changes {
            let _ = write!(
                h,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                c.before_trial,
                esc(c.change.field()),
                esc(&c.change.value().to_string()),
                esc(&c.by)
            );
        }
        for r in &view.rejected {
            let _ = write!(
                h,
                "<tr><td>{}</td><td>plan rejected</td><td>{}</td><td>{}</td></tr>",
                r.trial,
                esc(r.reason.as_deref().unwrap_or("")),
                esc(&r.by)
            );
        }
        h.push_str("</tbody></table>");
    }
    h.push_str("<h2>Notes</h2>");
    if view.notes.is_empty() {
        h.push_str("<p class=\"muted\">No notes.</p>");
    } else {
        h.push_str("<table id=\"notes\"><thead><tr><th>when (ISO 8601, UTC)</th><th>by</th><th>about</th><th>note</th></tr></thead><tbody>");
        for n in &view.notes {
            let _ = write!(
                h,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                esc(&utc(n.at_unix_s)),
                esc(&n.by),
                n.trial.map_or("the session".to_string(), |t| format!("trial {t}")),
                esc(&n.text).replace('\n', "<br>")
            );
        }
        h.push_str("</tbody></table>");
    }
    h.push_str("<h2>Plots</h2>");
    for (title, png) in plots {
        h.push_str(&figure_html(title, png));
    }
    h.push_str("<h2>Learned command</h2>");
    match command {
        Some(c) => {
            let _ = write!(
                h,
                "<p>The command of trial {} ({} samples). Per joint: range and peak speed.</p><table id=\"command\"><thead><tr><th>joint</th><th>min (rad)</th><th>max (rad)</th><th>peak speed (rad/s)</th></tr></thead><tbody>",
                c.trial, c.samples
            );
            for (n, lo, hi, v) in &c.joints {
                let _ = write!(
                    h,
                    "<tr><td>{}</td><td>{lo:.4}</td><td>{hi:.4}</td><td>{v:.3}</td></tr>",
                    esc(n)
                );
            }
            h.push_str("</tbody></table>");
        }
        None => h.push_str("<p class=\"muted\">No trial has been evaluated yet.</p>"),
    }
    h.push_str("<h2>Audit log</h2>");
    if audit.is_empty() {
        h.push_str("<p>No writes were recorded for this session.</p>");
    } else {
        h.push_str("<table id=\"audit\"><thead><tr><th>when (ISO 8601, UTC)</th><th>who</th><th>request</th><th>result</th></tr></thead><tbody>");
        for r in audit {
            let _ = write!(
                h,
                "<tr><td>{}</td><td>{}</td><td>{} {}</td><td>{}</td></tr>",
                esc(&utc(r.at_unix_s)),
                esc(&r.actor),
                esc(r.detail["method"].as_str().unwrap_or("")),
                esc(r.detail["path"].as_str().unwrap_or("")),
                r.detail["status"].as_u64().unwrap_or(0)
            );
        }
        h.push_str("</tbody></table>");
    }
    h.push_str("</body></html>\n");
    h
}

/// From the session's creation to the end of its last trial (its approval
/// plus its samples at the control rate), as `1 h 02 min 05 s`.
fn duration(view: &SessionView) -> String {
    let end = view
        .trials
        .iter()
        .map(|t| t.approved_at_unix_s + t.samples as f64 * view.sample_period_s)
        .fold(view.created_unix_s, f64::max);
    let s = (end - view.created_unix_s).max(0.0).round() as u64;
    match (s / 3600, s % 3600 / 60, s % 60) {
        (0, 0, sec) => format!("{sec} s"),
        (0, m, sec) => format!("{m} min {sec:02} s"),
        (h, m, sec) => format!("{h} h {m:02} min {sec:02} s"),
    }
}

/// Who acted: the creator, then every approver, each once.
fn operators(view: &SessionView) -> Vec<String> {
    let mut out = vec![view.created_by.clone()];
    for t in &view.trials {
        if !t.approved_by.is_empty() && !out.contains(&t.approved_by) {
            out.push(t.approved_by.clone());
        }
    }
    out
}

/// ISO 8601 in UTC, `2026-12-14T09:30:05Z`, from Unix seconds, without a
/// date library (the report runs no script, so it cannot show local time).
fn utc(unix_s: f64) -> String {
    let secs = unix_s.max(0.0) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil from days (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// A Foxglove layout for the bundle's recordings: the robot in 3D (URDF
/// from `/robot_description`, links from `/tf`), the tracking error and `/log`.
pub const FOXGLOVE_LAYOUT: &str = include_str!("../../../assets/foxglove/layout.json");

/// What a report is built from, gathered by the console.
pub struct ReportInput {
    pub view: SessionView,
    /// The robot config's path.
    pub robot: String,
    /// (title, PNG) of every plot, in order.
    pub plots: Vec<(String, Vec<u8>)>,
    pub joint_names: Vec<String>,
    /// The learned trial (the best one) and its data.
    pub learned: Option<(usize, TrialData)>,
    pub audit: Vec<JournalRow>,
    /// (trial, recording) of every recorded trial.
    pub recordings: Vec<(usize, PathBuf)>,
    /// Who watched live while it ran, as `name (how)`.
    pub watchers: Vec<String>,
}

/// The report and the bundle's files.
pub struct Built {
    pub html: String,
    /// Extra files of the bundle; recordings stay on disk until streamed.
    pub files: Vec<BundleEntry>,
}

/// Builds the report and the bundle's files of one session.
pub fn build(input: ReportInput) -> Built {
    let ReportInput {
        view,
        robot,
        plots,
        joint_names: names,
        learned,
        audit,
        recordings,
        watchers,
    } = input;
    let summary = learned.as_ref().map(|(t, d)| {
        let n = names.len();
        let period = view.sample_period_s;
        let joints = (0..n)
            .map(|k| {
                let col: Vec<f64> = d.commanded.iter().map(|q| q[k]).collect();
                let lo = col.iter().cloned().fold(f64::INFINITY, f64::min);
                let hi = col.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                let v = col.windows(2).map(|w| (w[1] - w[0]).abs() / period).fold(0.0, f64::max);
                (names[k].clone(), lo, hi, v)
            })
            .collect();
        CommandSummary {
            trial: *t,
            samples: d.commanded.len(),
            joints,
        }
    });
    let html = html(&view, &robot, &plots, summary.as_ref(), &audit, &watchers);
    let mut files = vec![BundleEntry::bytes("summary.json", summary_json(&view))];
    if let Some((_, d)) = &learned {
        files.push(BundleEntry::bytes(
            "learned_command.csv",
            command_csv(&names, d, view.sample_period_s),
        ));
    }
    files.push(BundleEntry::bytes(
        "foxglove-layout.json",
        FOXGLOVE_LAYOUT.as_bytes().to_vec(),
    ));
    for (trial, path) in recordings {
        files.push(BundleEntry::file(format!("trials/trial-{trial:03}.mcap"), path));
    }
    Built { html, files }
}

fn summary_json(view: &SessionView) -> Vec<u8> {
    let json = serde_json::json!({
        "task": view.task,
        "law": view.settings.law,
        "gamma": view.settings.gamma,
        "trials": view.trials.iter().map(|t| serde_json::json!({
            "trial": t.trial, "e_norm": t.e_norm, "max_position_error_m": t.max_position_error_m,
            "max_orientation_error_rad": t.max_orientation_error_rad, "ik_seconds": t.ik_seconds,
            "outcome": t.outcome, "approved_by": t.approved_by, "learned_from": t.learned_from,
        })).collect::<Vec<_>>(),
        "best_trial": view.best_trial,
        "stopped_because": view.stopped_because,
        "changes": view.changes,
    });
    serde_json::to_vec_pretty(&json).expect("serialises")
}

fn command_csv(names: &[String], d: &TrialData, period_s: f64) -> Vec<u8> {
    let mut csv = std::iter::once("t".to_string())
        .chain(names.iter().cloned())
        .collect::<Vec<_>>()
        .join(",");
    csv.push('\n');
    for (j, q) in d.commanded.iter().enumerate() {
        let _ = writeln!(
            csv,
            "{:.6},{}",
            j as f64 * period_s,
            q.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",")
        );
    }
    csv.into_bytes()
}

#[cfg(test)]
mod tests {
    #[test]
    fn utc_dates() {
        assert_eq!(super::utc(0.0), "1970-01-01T00:00:00Z");
        assert_eq!(super::utc(1_797_204_325.0), "2026-12-13T23:25:25Z");
    }

    #[test]
    fn base64_matches_rfc4648() {
        assert_eq!(super::base64(b"foobar"), "Zm9vYmFy");
        assert_eq!(super::base64(b"fooba"), "Zm9vYmE=");
        assert_eq!(super::base64(b"foob"), "Zm9vYg==");
    }
}

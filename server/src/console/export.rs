//! The session report and its bundle: gathered from the components, built
//! by `crate::report`. Slow (plots, file reads): call off the async runtime.

use super::{Console, Result};
use crate::ids::SessionId;
use crate::plots::{PlotKind, figure};
use crate::report::{Built, ReportInput, build};

/// The most audit rows a report lists (the newest).
pub const MAX_REPORT_AUDIT_ROWS: usize = 10_000;

impl Console {
    /// Who watched live while `view` ran (from its creation to the end of
    /// its last trial): closed connections from the journal, open ones now;
    /// each person and way once, as `grace (Foxglove)`.
    fn watchers_of(&self, view: &crate::session::SessionView) -> Result<Vec<String>> {
        let start = view.created_unix_s;
        let end = view
            .trials
            .iter()
            .map(|t| t.approved_at_unix_s + t.samples as f64 * view.sample_period_s)
            .fold(start, f64::max);
        let page = crate::journal::Page {
            limit: MAX_REPORT_AUDIT_ROWS,
            newest_first: true,
            before: None,
        };
        let mut seen: Vec<String> = Vec::new();
        let mut add = |name: &str, how: &str| {
            let entry = format!("{name} ({how})");
            if !seen.contains(&entry) {
                seen.push(entry);
            }
        };
        for r in self
            .sessions
            .journal_page(None, Some(crate::journal::EntryKind::Watched), page)?
        {
            let (from, to) = (
                r.detail["from_unix_s"].as_f64().unwrap_or(f64::INFINITY),
                r.detail["to_unix_s"].as_f64().unwrap_or(f64::NEG_INFINITY),
            );
            if from <= end && to >= start {
                add(&r.actor, r.detail["via"].as_str().unwrap_or("?"));
            }
        }
        for (name, how, since) in self.access.watchers() {
            if since <= end {
                add(&name, how.as_str());
            }
        }
        seen.sort();
        Ok(seen)
    }

    /// The report and the bundle's files for session `id`.
    pub fn report(&self, id: SessionId) -> Result<Built> {
        let view = self.sessions.view(id)?;
        let data = self.sessions.plot_data(id, None)?;
        let mut plots = Vec::new();
        for kind in PlotKind::ALL {
            let height = if kind == PlotKind::Joints { 900 } else { 620 };
            let png = self.renderer.png(&figure(kind, &data, 1100, height, 96.0))?;
            plots.push((kind.title().to_string(), png));
        }
        let learned = view
            .best_trial
            .and_then(|t| self.sessions.trial_data(id, t).ok().map(|(d, _, _)| (t, d)));
        // A trial that failed before its recording began has none.
        let recordings = view
            .trials
            .iter()
            .filter_map(|t| Some((t.trial, self.sessions.trial_recording(id, t.trial).ok()?)))
            .filter(|(_, path)| path.is_file())
            .collect();
        let watchers = self.watchers_of(&view)?;
        Ok(build(ReportInput {
            watchers,
            robot: self.sessions.robot().path.display().to_string(),
            audit: {
                // The newest rows, shown in the order they happened.
                let page = crate::journal::Page {
                    limit: MAX_REPORT_AUDIT_ROWS,
                    newest_first: true,
                    before: None,
                };
                let mut rows = self
                    .sessions
                    .journal_page(Some(id.0), Some(crate::journal::EntryKind::Audit), page)?;
                rows.reverse();
                rows
            },
            joint_names: data.joint_names,
            view,
            plots,
            learned,
            recordings,
        }))
    }
}

//! The session report and its bundle: gathered from the components, built
//! by `crate::report`. Slow (plots, file reads): call off the async runtime.

use super::{Console, Result};
use crate::plots::{PlotKind, figure};
use crate::report::{Built, ReportInput, build};

/// The most audit rows a report lists (the newest).
pub const MAX_REPORT_AUDIT_ROWS: usize = 10_000;

impl Console {
    /// The report and the bundle's files for session `id`.
    pub fn report(&self, id: u64) -> Result<Built> {
        let view = self.session(id)?;
        let data = self.plot_data(id, None)?;
        let mut plots = Vec::new();
        for kind in PlotKind::ALL {
            let height = if kind == PlotKind::Joints { 900 } else { 620 };
            let png = self.render_png(&figure(kind, &data, 1100, height, 96.0))?;
            plots.push((kind.title().to_string(), png));
        }
        let learned = view
            .best_trial
            .and_then(|t| self.trial_data(id, t).ok().map(|(d, _, _)| (t, d)));
        // A trial that failed before its recording began has none.
        let recordings = view
            .trials
            .iter()
            .filter_map(|t| Some((t.trial, self.trial_recording(id, t.trial).ok()?)))
            .filter(|(_, path)| path.is_file())
            .collect();
        Ok(build(ReportInput {
            robot: self.robot().path.display().to_string(),
            audit: {
                // The newest rows, shown in the order they happened.
                let page = crate::journal::Page {
                    limit: MAX_REPORT_AUDIT_ROWS,
                    newest_first: true,
                    before: None,
                };
                let mut rows = self.journal_page(Some(id), Some(crate::journal::EntryKind::Audit), page)?;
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

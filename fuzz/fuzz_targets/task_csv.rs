//! Custom-task and pose CSV files: parsing never panics, and a parsed task
//! within the documented duration bound resamples without panicking.
#![no_main]

use ilc_core::tasks::resample;
use ilc_formats::csv::{parse_poses, parse_timed_poses};
use libfuzzer_sys::fuzz_target;

/// The console's default `max_task_duration_s`: longer tasks are refused
/// before resampling (docs/config.md).
const MAX_DURATION_S: f64 = 600.0;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = parse_poses(text);
    if let Ok(points) = parse_timed_poses(text)
        && let (Some(first), Some(last)) = (points.first(), points.last())
        && (last.time_s - first.time_s).abs() <= MAX_DURATION_S
    {
        let _ = resample(&points, 120.0);
    }
});

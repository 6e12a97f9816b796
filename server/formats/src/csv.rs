//! Minimal numeric CSV: a header row, then rows of numbers. Errors name the
//! line and column so a user can fix the file.

use std::fmt::Write as _;

use ilc_core::kinematics::{Pose, PoseError, pose_from_xyz_quat};
use ilc_core::tasks::TimedPose;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CsvError {
    #[error("the file is empty")]
    Empty,
    #[error("header must be `{expected}`, found `{found}`")]
    Header { expected: String, found: String },
    #[error("line {line}: expected {expected} values, found {found}")]
    Width { line: usize, expected: usize, found: usize },
    #[error("line {line}, column `{column}`: `{text}` is not a number")]
    Number { line: usize, column: String, text: String },
    #[error("line {line}: {source}")]
    Pose { line: usize, source: PoseError },
    #[error("no data rows after the header")]
    NoRows,
}

/// A numeric table with a known header.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    pub header: Vec<String>,
    /// Rows with their 1-based line numbers in the file.
    pub rows: Vec<(usize, Vec<f64>)>,
}

/// Parses a CSV whose header must equal `expected` (case- and space-insensitive).
pub fn parse_table(text: &str, expected: &[&str]) -> Result<Table, CsvError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let (_, head) = lines.next().ok_or(CsvError::Empty)?;
    let header: Vec<String> = head.split(',').map(|h| h.trim().to_ascii_lowercase()).collect();
    if header != expected {
        return Err(CsvError::Header {
            expected: expected.join(","),
            found: head.trim().to_string(),
        });
    }
    let mut rows = Vec::new();
    for (i, line) in lines {
        let line_no = i + 1;
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != expected.len() {
            return Err(CsvError::Width {
                line: line_no,
                expected: expected.len(),
                found: cells.len(),
            });
        }
        let mut row = Vec::with_capacity(cells.len());
        for (c, cell) in cells.iter().enumerate() {
            let v: f64 = cell.parse().map_err(|_| CsvError::Number {
                line: line_no,
                column: expected[c].to_string(),
                text: cell.to_string(),
            })?;
            if !v.is_finite() {
                return Err(CsvError::Number {
                    line: line_no,
                    column: expected[c].to_string(),
                    text: cell.to_string(),
                });
            }
            row.push(v);
        }
        rows.push((line_no, row));
    }
    if rows.is_empty() {
        return Err(CsvError::NoRows);
    }
    Ok(Table { header, rows })
}

pub const POSE_HEADER: [&str; 7] = ["x", "y", "z", "qx", "qy", "qz", "qw"];

/// Reads `x,y,z,qx,qy,qz,qw` rows into poses.
pub fn parse_poses(text: &str) -> Result<Vec<Pose>, CsvError> {
    let table = parse_table(text, &POSE_HEADER)?;
    table
        .rows
        .iter()
        .map(|(line, r)| {
            pose_from_xyz_quat([r[0], r[1], r[2]], [r[3], r[4], r[5], r[6]])
                .map_err(|source| CsvError::Pose { line: *line, source })
        })
        .collect()
}

pub const TIMED_POSE_HEADER: [&str; 8] = ["t", "x", "y", "z", "qx", "qy", "qz", "qw"];

/// Reads `t,x,y,z,qx,qy,qz,qw` rows (a custom task).
pub fn parse_timed_poses(text: &str) -> Result<Vec<TimedPose>, CsvError> {
    let table = parse_table(text, &TIMED_POSE_HEADER)?;
    table
        .rows
        .iter()
        .map(|(line, r)| {
            let pose = pose_from_xyz_quat([r[1], r[2], r[3]], [r[4], r[5], r[6], r[7]])
                .map_err(|source| CsvError::Pose { line: *line, source })?;
            Ok(TimedPose { time_s: r[0], pose })
        })
        .collect()
}

/// Writes a header and rows of cells; numbers use Rust's shortest exact form.
pub fn write_rows<'a>(
    header: impl IntoIterator<Item = &'a str>,
    rows: impl IntoIterator<Item = Vec<String>>,
) -> String {
    let mut out = header.into_iter().collect::<Vec<_>>().join(",");
    out.push('\n');
    for row in rows {
        let _ = writeln!(out, "{}", row.join(","));
    }
    out
}

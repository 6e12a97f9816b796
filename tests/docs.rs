//! The documentation says what is there: every repository path the README,
//! the guides in `docs/` and the crates' READMEs name (as a relative link or
//! as a `code` span starting with a top-level folder) exists, and the
//! README stays a front page (at most 250 lines), linking every guide.

use std::path::{Path, PathBuf};

use crate::common::repo;

/// Top-level folders whose paths the documents name.
const ROOTS: [&str; 9] = [
    "server/", "web/", "assets/", "config/", "tests/", "docs/", "benches/", "fuzz/", ".ci/",
];

fn documents() -> Vec<PathBuf> {
    let root = repo();
    let mut docs = vec![root.join("README.md")];
    for dir in ["docs", "server/core", "server/formats", "server/plot"] {
        for e in std::fs::read_dir(root.join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "md") {
                docs.push(p);
            }
        }
    }
    docs.sort();
    docs
}

/// Relative link targets: `](target)`, without any `#anchor`.
fn links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("](") {
        rest = &rest[i + 2..];
        let Some(end) = rest.find(')') else { break };
        let target = rest[..end].split('#').next().unwrap_or("").trim();
        if !target.is_empty() && !target.contains("://") && !target.starts_with("mailto:") {
            out.push(target.to_string());
        }
    }
    out
}

/// `code` spans that are repository paths: a top-level folder first, no
/// placeholders or patterns; a trailing `:line` or `/` dropped.
fn code_paths(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut in_fence = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            in_fence = !in_fence;
            continue;
        }
        if in_fence {
            continue;
        }
        for (i, span) in line.split('`').enumerate() {
            if i % 2 == 0 || !ROOTS.iter().any(|r| span.starts_with(r)) {
                continue;
            }
            if span.contains(['<', '>', '*', '{', '}', ' ', '…', '|', '$']) {
                continue;
            }
            let path = span.split(':').next().unwrap().trim_end_matches('/');
            out.push(path.to_string());
        }
    }
    out
}

#[test]
fn every_path_the_documents_name_exists() {
    let root = repo();
    let (mut missing, mut checked) = (Vec::new(), 0);
    for doc in documents() {
        let text = std::fs::read_to_string(&doc).unwrap();
        let name = doc.strip_prefix(&root).unwrap().display().to_string();
        let here = doc.parent().unwrap();
        for target in links(&text) {
            checked += 1;
            if !here.join(&target).exists() {
                missing.push(format!("{name}: link ({target})"));
            }
        }
        for path in code_paths(&text) {
            checked += 1;
            if !root.join(&path).exists() {
                missing.push(format!("{name}: `{path}`"));
            }
        }
    }
    assert!(missing.is_empty(), "paths named but not there:\n{}", missing.join("\n"));
    assert!(checked > 100, "only {checked} paths found: the scan is broken");
}

#[test]
fn the_readme_is_a_front_page_that_links_every_guide() {
    let root = repo();
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let lines = readme.lines().count();
    assert!(lines <= 250, "README.md has {lines} lines; the manual belongs in docs/");
    for e in std::fs::read_dir(root.join("docs")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "md") {
            let rel = Path::new("docs").join(p.file_name().unwrap());
            let rel = rel.to_str().unwrap();
            assert!(readme.contains(&format!("]({rel})")), "README.md does not link {rel}");
        }
    }
}

//! The server crate's layout stays a layering: no import cycle between its
//! top-level modules, and none between the files and folders of any folder
//! (a folder counts with everything under it). A cycle fails with its path.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use crate::common::repo;

/// Every `.rs` file under `src`, by module path (`console/sessions/book` →
/// `["console", "sessions", "book"]`; a `mod.rs` is its folder).
fn modules(src: &Path) -> BTreeMap<Vec<String>, String> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let mut files = Vec::new();
    walk(src, &mut files);
    files
        .into_iter()
        .filter_map(|p| {
            let rel = p.strip_prefix(src).unwrap().with_extension("");
            let mut parts: Vec<String> = rel.iter().map(|s| s.to_string_lossy().into_owned()).collect();
            if parts.last().is_some_and(|l| l == "mod") {
                parts.pop();
            }
            if parts == ["lib"] || parts == ["main"] {
                return None;
            }
            Some((parts, strip(&std::fs::read_to_string(&p).unwrap())))
        })
        .collect()
}

/// The text without comments, string and char literals; a string that
/// is a module path (`deserialize_with = "super::json::integer"`) is kept,
/// since it is a reference too.
fn strip(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = String::with_capacity(text.len());
    let ident = |c: u8| c.is_ascii_alphanumeric() || c == b'_';
    let mut i = 0;
    while i < b.len() {
        if b[i..].starts_with(b"//") {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i..].starts_with(b"/*") {
            // Block comments nest.
            let mut depth = 0;
            while i < b.len() {
                if b[i..].starts_with(b"/*") {
                    depth += 1;
                    i += 2;
                } else if b[i..].starts_with(b"*/") {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
        } else if b[i] == b'r' && (i == 0 || !ident(b[i - 1])) && {
            let hashes = b[i + 1..].iter().take_while(|&&c| c == b'#').count();
            b.get(i + 1 + hashes) == Some(&b'"')
        } {
            // A raw string: r"…", r#"…"#.
            let hashes = b[i + 1..].iter().take_while(|&&c| c == b'#').count();
            let start = i + 2 + hashes;
            let close: Vec<u8> = std::iter::once(b'"').chain(std::iter::repeat_n(b'#', hashes)).collect();
            let end = (start..b.len())
                .find(|&k| b[k..].starts_with(&close))
                .unwrap_or(b.len());
            out.push_str(&kept(&text[start..end]));
            i = end + close.len();
        } else if b[i] == b'"' {
            let start = i + 1;
            i += 1;
            while i < b.len() && b[i] != b'"' {
                i += if b[i] == b'\\' { 2 } else { 1 };
            }
            out.push_str(&kept(&text[start..i.min(b.len())]));
            i += 1;
        } else if b[i] == b'\'' && (b.get(i + 2) == Some(&b'\'') || b.get(i + 1) == Some(&b'\\')) {
            // A char literal ('"', '\'', '\u{7f}'), not a lifetime.
            i += if b[i + 1] == b'\\' { 2 } else { 1 };
            while i < b.len() && b[i] != b'\'' {
                i += 1;
            }
            i += 1;
        } else {
            let c = text[i..].chars().next().unwrap();
            out.push(c);
            i += c.len_utf8();
        }
    }
    out
}

/// A string's text if it names a module path, else a space.
fn kept(s: &str) -> String {
    let path = (s.starts_with("crate::") || s.starts_with("super::"))
        && s.chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == ':');
    if path { format!(" {s} ") } else { " ".to_string() }
}

/// `a::{b, c::{d, e}}` written out as `a::b a::c::d a::c::e`.
fn expand_groups(text: &str) -> String {
    let mut text = text.to_string();
    while let Some(open) = text.find("::{") {
        let start = text[..open]
            .rfind(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
            .map_or(0, |i| i + 1);
        let prefix = text[start..open].to_string();
        let (mut depth, mut close) = (0, text.len());
        for (i, c) in text[open + 2..].char_indices() {
            match c {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        close = open + 2 + i;
                        break;
                    }
                }
                _ => {}
            }
        }
        let inner = &text[open + 3..close.min(text.len())];
        let (mut items, mut depth, mut from) = (Vec::new(), 0, 0);
        for (i, c) in inner.char_indices() {
            match c {
                '{' => depth += 1,
                '}' => depth -= 1,
                ',' if depth == 0 => {
                    items.push(&inner[from..i]);
                    from = i + 1;
                }
                _ => {}
            }
        }
        items.push(&inner[from..]);
        let written: Vec<String> = items
            .iter()
            .map(|i| i.trim())
            .filter(|i| !i.is_empty())
            .map(|i| format!("{prefix}::{i}"))
            .collect();
        text.replace_range(start..(close + 1).min(text.len()), &written.join(" "));
    }
    text
}

/// The module paths a file names through `crate::…` and `super::…`.
fn references(path: &[String], is_folder: bool, text: &str) -> Vec<Vec<String>> {
    let text = &expand_groups(text);
    let ident = |s: &str| {
        s.chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
            && !s.is_empty()
    };
    let mut out = Vec::new();
    let words: Vec<&str> = text
        .split(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
        .filter(|w| w.contains("::"))
        .collect();
    for w in words {
        let segs: Vec<&str> = w.split("::").collect();
        let (mut base, rest): (Vec<String>, &[&str]) = if segs[0] == "crate" {
            (Vec::new(), &segs[1..])
        } else if segs[0] == "super" {
            let ups = segs.iter().take_while(|s| **s == "super").count();
            // `super` of a file is its folder; of a folder (mod.rs), its parent.
            let here = if is_folder { path.len() } else { path.len() - 1 };
            let keep = here.saturating_sub(ups - if is_folder { 0 } else { 1 });
            (path[..keep.min(path.len())].to_vec(), &segs[ups..])
        } else {
            continue;
        };
        for s in rest {
            if !ident(s) {
                break;
            }
            base.push(s.to_string());
        }
        out.push(base);
    }
    out
}

fn cycle(nodes: &BTreeSet<String>, edges: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    // Depth-first search with colours; the first back edge gives the cycle.
    fn visit(
        n: &str,
        edges: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(n.to_string(), 1);
        stack.push(n.to_string());
        for m in edges.get(n).into_iter().flatten() {
            match state.get(m.as_str()).copied().unwrap_or(0) {
                0 => {
                    if let Some(c) = visit(m, edges, state, stack) {
                        return Some(c);
                    }
                }
                1 => {
                    let from = stack.iter().position(|s| s == m).unwrap();
                    let mut c = stack[from..].to_vec();
                    c.push(m.clone());
                    return Some(c);
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(n.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for n in nodes {
        if state.get(n.as_str()).copied().unwrap_or(0) == 0
            && let Some(c) = visit(n, edges, &mut state, &mut Vec::new())
        {
            return Some(c);
        }
    }
    None
}

/// Every cycle in the crate at `src`, one line each.
fn cycles_in(src: &Path) -> Vec<String> {
    let mods = modules(src);
    let folders: BTreeSet<Vec<String>> = mods
        .keys()
        .flat_map(|p| (0..p.len()).map(|n| p[..n].to_vec()))
        .collect();
    let mut found = Vec::new();
    for folder in &folders {
        // Children of `folder`, each with everything under it.
        let child = |p: &[String]| (p.len() > folder.len() && p.starts_with(folder)).then(|| p[folder.len()].clone());
        let nodes: BTreeSet<String> = mods.keys().filter_map(|p| child(p)).collect();
        let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for (path, text) in &mods {
            let Some(from) = child(path) else { continue };
            for r in references(path, folders.contains(path), text) {
                if let Some(to) = child(&r)
                    && to != from
                    && nodes.contains(&to)
                {
                    edges.entry(from.clone()).or_default().insert(to);
                }
            }
        }
        if let Some(c) = cycle(&nodes, &edges) {
            found.push(format!("in {}/: {}", folder.join("/"), c.join(" → ")));
        }
    }
    found
}

#[test]
fn no_import_cycle_between_modules_or_files() {
    let found = cycles_in(&repo().join("server/src"));
    assert!(found.is_empty(), "import cycles:\n{}", found.join("\n"));
}

#[test]
fn the_check_finds_cycles_between_modules_and_inside_folders() {
    let dir = tempfile::tempdir().unwrap();
    let write = |rel: &str, text: &str| {
        let p = dir.path().join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    };
    write("lib.rs", "pub mod a; pub mod b; pub mod c; pub mod d;");
    // a → b through a file deep inside a, b → a through a group import.
    write("a/mod.rs", "mod inner;");
    write("a/inner/deep.rs", "fn f() { crate::b::g(); }");
    write("a/inner/mod.rs", "mod deep;");
    write("b.rs", "use crate::{a::inner, c};");
    // Inside c/: x → y, y → x through `super`; z is no part of it.
    write("c/mod.rs", "mod x; mod y; mod z;");
    write("c/x.rs", "use super::y::Y; // crate::a in a comment is no reference");
    write("c/y.rs", "use super::{x::X, z};");
    // Strings are no references, but a path in an attribute's string is;
    // char literals and raw strings do not hide what follows them.
    write(
        "c/z.rs",
        "const S: &str = \"crate::a::b is text\"; const Q: char = '\"'; const R: &str = r#\"a \"quoted\" b\"#;",
    );
    // Inside d/: p → q through a path in an attribute's string, q → p
    // after a char literal that is a quote.
    write("d/mod.rs", "mod p; mod q;");
    write("d/p.rs", "#[serde(with = \"super::q::conv\")] struct A;");
    write("d/q.rs", "const C: char = '\"'; use super::p::A;");
    let found = cycles_in(dir.path());
    assert_eq!(found.len(), 3, "{found:?}");
    assert!(found[0].starts_with("in /: a → b → a"), "{found:?}");
    assert!(found[1].starts_with("in c/: x → y → x"), "{found:?}");
    assert!(found[2].starts_with("in d/: p → q → p"), "{found:?}");
}

/// A route's documented refusals follow from what its signature takes: a
/// handler taking `Holder` lists 403 (`OperatorsOnly`) and 409; one
/// taking `Operator` lists 403; one taking neither does not say viewers are
/// refused (they may call it).
#[test]
fn routes_document_the_refusals_their_extractors_make() {
    let dir = repo().join("server/src/http/routes");
    let (mut checked, mut wrong) = (0, Vec::new());
    for e in std::fs::read_dir(&dir).unwrap() {
        let path = e.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let mut rest = text.as_str();
        while let Some(at) = rest.find("#[utoipa::path(") {
            rest = &rest[at..];
            let attr_end = rest.find("pub async fn ").expect("a handler after its attribute");
            let attr = &rest[..attr_end];
            let sig_end = rest[attr_end..].find('{').unwrap() + attr_end;
            let sig = &rest[attr_end..sig_end];
            let name = sig["pub async fn ".len()..].split('(').next().unwrap();
            let at = format!("{}: {name}", path.display());
            let (holder, operator) = (sig.contains("Holder("), sig.contains("Operator("));
            let forbidden = attr.contains("OperatorsOnly") || attr.contains("status = 403");
            let conflict = attr.contains("Conflict") || attr.contains("status = 409");
            if holder && !(forbidden && conflict) {
                wrong.push(format!("{at} takes Holder: list 403 (OperatorsOnly) and 409"));
            } else if operator && !forbidden {
                wrong.push(format!("{at} takes Operator: list 403 (OperatorsOnly)"));
            } else if !holder && !operator && attr.contains("OperatorsOnly") {
                wrong.push(format!(
                    "{at} lists OperatorsOnly but takes neither Holder nor Operator"
                ));
            }
            checked += 1;
            rest = &rest[sig_end..];
        }
    }
    assert!(checked > 30, "only {checked} routes found");
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

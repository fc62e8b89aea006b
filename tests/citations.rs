//! No comment or doc in the repository cites a file outside it, and every `docs/….md` it cites exists.
//!
//! The specs the code was first written from lived outside the repository; their facts are now in
//! `docs/` (README, "Docs"). This test walks the repository's text files and fails, naming file and
//! line, on a citation of an outside file (the old spec names, paths into a shared folder, `spec §…`)
//! and on a `docs/….md` path that does not exist. Names of outside *repositories* (the paper's code,
//! ManiSkill) are provenance and stay allowed (`docs/sources.md`).
//!
//! Std only, no crate of the workspace: `rustc --edition 2024 --test tests/citations.rs` with
//! `CARGO_MANIFEST_DIR` set builds it alone.

use std::path::{Path, PathBuf};

/// Directories never scanned (relative to the repository root): build output, run output, history,
/// and the archived results, which are records of their time.
const SKIP_DIRS: &[&str] = &["target", "runs", ".git", "results/archive"];

/// Extensions of the files scanned.
const TEXT_EXTENSIONS: &[&str] = &["rs", "toml", "md", "py", "sh", "urdf", "txt", "yml", "yaml"];

/// Under `results/` only prose and scripts are scanned, not data (csv, json, resolved configs).
const RESULTS_EXTENSIONS: &[&str] = &["md", "py", "sh"];

/// Substrings that cite a file outside the repository. (Spelled in pieces so that this file does not
/// match itself.)
fn forbidden() -> Vec<String> {
    [
        ["tasks", ".md"].concat(),
        ["crates", ".md"].concat(),
        ["ARCHI", "TECTURE"].concat(),
        ["maniskill-cpu", ".md"].concat(),
        ["iceoryx2-python", ".md"].concat(),
        ["paper", ".tex"].concat(),
        ["../", "shared"].concat(),
        ["shared/", "specs"].concat(),
        ["/work/", "shared"].concat(),
        ["specs", "/"].concat(),
        ["spec ", "§"].concat(),
        ["spec `", "stream"].concat(),
    ]
    .into()
}

/// `stream-ac.md` is both the old spec's name and `docs/algorithms/stream-ac.md`: allowed only as that
/// path, or bare inside `docs/algorithms/` (a link to the sibling page).
const STREAM_AC: &str = "stream-ac.md";
const STREAM_AC_DOC: &str = "docs/algorithms/";

/// One bad citation.
#[derive(Debug, PartialEq)]
struct Violation {
    line: usize,
    what: String,
}

/// The bad citations in `text`, a file at `rel` (repository-relative, `/`-separated); `exists` says
/// whether a repository-relative path exists.
fn violations(rel: &str, text: &str, exists: &dyn Fn(&str) -> bool) -> Vec<Violation> {
    let forbidden = forbidden();
    let in_algorithms = rel.starts_with(STREAM_AC_DOC);
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        for f in &forbidden {
            if line.contains(f.as_str()) {
                out.push(Violation { line: line_no, what: format!("cites `{f}`, a file outside the repository") });
            }
        }
        for (at, _) in line.match_indices(STREAM_AC) {
            if !(in_algorithms || line[..at].ends_with(STREAM_AC_DOC)) {
                out.push(Violation {
                    line: line_no,
                    what: format!("cites `{STREAM_AC}` (outside spec); cite `{STREAM_AC_DOC}{STREAM_AC}`"),
                });
            }
        }
        // A `§` is a section of an outside spec, except the paper's own sections ("paper §5.3").
        for (at, _) in line.match_indices('§') {
            if !line[..at].ends_with("paper ") {
                out.push(Violation {
                    line: line_no,
                    what: "cites a `§` section of a file outside the repository".into(),
                });
            }
        }
        for path in doc_paths(line) {
            if !exists(&path) {
                out.push(Violation { line: line_no, what: format!("cites `{path}`, which does not exist") });
            }
        }
    }
    out
}

/// Every `docs/….md` path in `line` (a path starts at `docs/` not preceded by a path character).
fn doc_paths(line: &str) -> Vec<String> {
    let is_path_char = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '/');
    let mut out = Vec::new();
    for (at, _) in line.match_indices("docs/") {
        if line[..at].chars().next_back().is_some_and(is_path_char) {
            continue;
        }
        let path: String = line[at..].chars().take_while(|&c| is_path_char(c)).collect();
        let path = path.trim_end_matches('.');
        if path.ends_with(".md") {
            out.push(path.to_string());
        }
    }
    out
}

fn scanned(rel: &str) -> bool {
    let ext = rel.rsplit_once('.').map(|(_, e)| e).unwrap_or("");
    if rel.starts_with("results/") { RESULTS_EXTENSIONS.contains(&ext) } else { TEXT_EXTENSIONS.contains(&ext) }
}

fn walk(root: &Path, dir: &Path, files: &mut Vec<(String, PathBuf)>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir).expect("readable directory").map(|e| e.unwrap().path()).collect();
    entries.sort();
    for path in entries {
        let rel = path.strip_prefix(root).unwrap().to_string_lossy().replace('\\', "/");
        let name = path.file_name().unwrap().to_string_lossy();
        if path.is_dir() {
            if !(SKIP_DIRS.contains(&rel.as_str()) || name.starts_with('.') || name == "__pycache__") {
                walk(root, &path, files);
            }
        } else if scanned(&rel) {
            files.push((rel, path));
        }
    }
}

#[test]
fn no_citation_leaves_the_repository() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    walk(root, root, &mut files);
    assert!(files.iter().any(|(r, _)| r == "docs/algorithms/stream-ac.md"), "the walk found the docs");
    let this = file!().replace('\\', "/");
    let exists = |p: &str| root.join(p).is_file();
    let mut report = Vec::new();
    for (rel, path) in &files {
        if this == *rel {
            continue;
        }
        let Ok(text) = std::fs::read_to_string(path) else { continue };
        for v in violations(rel, &text, &exists) {
            report.push(format!("{rel}:{}: {}", v.line, v.what));
        }
    }
    assert!(
        report.is_empty(),
        "{} citation(s) of files outside the repository or of missing docs (cite docs/ instead):\n{}",
        report.len(),
        report.join("\n")
    );
}

#[test]
fn the_checks_catch_what_they_should() {
    let exists = |p: &str| p == "docs/algorithms/obgd.md" || p == "docs/algorithms/stream-ac.md";
    let bad = |rel: &str, text: &str| violations(rel, text, &exists);
    // Old spec citations, in every spelling the code used.
    for text in [
        &["/// (spec `stream", "-ac.md` §1.2)"].concat(),
        &["// ObGD (spec §", "1.2)"].concat(),
        &["/// Observation layout (`tasks", ".md` §2.4)"].concat(),
        &["//! (crates", ".md §2.5)"].concat(),
        &["//! lockstep (ARCHI", "TECTURE.md)"].concat(),
        &["# (spec shared/", "specs/tasks.md sections 1, 2)"].concat(),
        &["see ../", "shared/reference/paper.tex"].concat(),
        &["// see stream", "-ac.md"].concat(),
    ] {
        assert!(!bad("src/x.rs", text).is_empty(), "not caught: {text}");
    }
    // A missing docs page, at its line.
    let v = bad("src/x.rs", "ok\n/// see docs/algorithms/nope.md (O1).");
    assert_eq!(v.len(), 1);
    assert_eq!(v[0].line, 2);
    // What is allowed.
    for (rel, text) in [
        ("src/x.rs", "/// ObGD (docs/algorithms/obgd.md (O1)–(O5))."),
        ("src/x.rs", "/// see `docs/algorithms/stream-ac.md` (S5)."),
        ("docs/algorithms/adam.md", "as (S5) of `stream-ac.md`"),
        ("configs/x/README.md", "prone to divergence (paper §5.3)"),
        ("src/x.rs", "// the paper's code, tjvitchutripop/stream-rl-robotics"),
        ("src/x.rs", "// docs/ holds the pages; mydocs/x.md is not a docs path"),
    ] {
        assert_eq!(bad(rel, text), vec![], "flagged: {text}");
    }
}

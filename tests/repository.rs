//! The repository stands on its own: every section a comment cites (`reference §N`, `amx §N`)
//! exists in `docs/`, and no tracked file points at a path outside the checkout (a clone has no
//! `../shared`).

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Tracked text files (git's list; outside a git checkout the test has nothing to check).
fn tracked() -> Vec<(String, String)> {
    let out = Command::new("git").arg("-C").arg(root()).args(["ls-files", "-z"]).output();
    let Some(out) = out.ok().filter(|o| o.status.success()) else {
        eprintln!("not a git checkout: nothing to check");
        return Vec::new();
    };
    String::from_utf8_lossy(&out.stdout)
        .split('\0')
        .filter(|p| !p.is_empty())
        .filter_map(|p| std::fs::read_to_string(root().join(p)).ok().map(|t| (p.to_string(), t)))
        .collect()
}

/// Section numbers (`1`, `1.2`, …) of the `#`/`##`/`###` headings of a docs page.
fn sections(page: &str) -> BTreeSet<String> {
    let text = std::fs::read_to_string(root().join("docs").join(page)).expect("docs page");
    text.lines()
        .filter(|l| l.starts_with('#'))
        .filter_map(|l| l.trim_start_matches('#').split_whitespace().next())
        .map(|n| n.trim_end_matches('.').to_string())
        .filter(|n| n.chars().next().is_some_and(|c| c.is_ascii_digit()))
        .collect()
}

/// Every `<word> §N.M` after `marker` in `text`.
fn cited<'a>(text: &'a str, marker: &'a str) -> impl Iterator<Item = String> + 'a {
    text.match_indices(marker).filter_map(move |(i, _)| {
        let rest = text[i + marker.len()..].trim_start_matches(' ');
        let n: String = rest.chars().take_while(|c| c.is_ascii_digit() || *c == '.').collect();
        let n = n.trim_end_matches('.').to_string();
        (!n.is_empty()).then_some(n)
    })
}

#[test]
fn every_cited_section_exists_in_docs() {
    let files = tracked();
    for (page, markers) in [("reference.md", ["reference §", "reference.md §"]), ("amx.md", ["amx §", "amx.md §"])] {
        let have = sections(page);
        assert!(have.len() >= 6, "docs/{page} has too few numbered sections: {have:?}");
        let mut missing = Vec::new();
        for (path, text) in &files {
            if path.starts_with("experiments/evidence/") {
                continue; // records of past sessions, quoted as they were
            }
            for m in markers {
                for n in cited(text, m) {
                    if !have.contains(&n) {
                        missing.push(format!("{path}: {m}{n}"));
                    }
                }
            }
        }
        assert!(missing.is_empty(), "cited sections missing from docs/{page} ({have:?}):\n{}", missing.join("\n"));
    }
}

#[test]
fn no_tracked_file_points_outside_the_repository() {
    let files = tracked();
    let bad: Vec<String> = files
        .iter()
        .flat_map(|(path, text)| {
            text.lines()
                .enumerate()
                .filter(|(_, l)| l.contains("../shared") || l.contains("shared/spec/") || l.contains("/work/"))
                .map(move |(i, l)| format!("{path}:{}: {}", i + 1, l.trim()))
        })
        .filter(|l| !l.starts_with("tests/repository.rs"))
        .collect();
    assert!(bad.is_empty(), "tracked files that point outside the checkout:\n{}", bad.join("\n"));
}

//! The book (`docs/`, mdBook) and the README hold together: every chapter is in the summary and
//! every summary entry exists; every relative link and `#anchor` resolves; every Rust listing is
//! included from a source file that the workspace compiles (by an anchor that exists), so no
//! listing can rot; the README stays a front door (at most 250 lines). CI also builds the book
//! with mdbook itself (`.ci/run`).

use crate::common::shared;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn docs() -> PathBuf {
    Path::new(ROOT).join("docs")
}

fn chapters() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(docs())
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    v.sort();
    v
}

/// mdBook's id of a heading: lower case, spaces to `-`, only alphanumerics, `-` and `_` kept.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

fn anchors(text: &str) -> BTreeSet<String> {
    let mut in_code = false;
    let mut out = BTreeSet::new();
    for l in text.lines() {
        if l.trim_start().starts_with("```") {
            in_code = !in_code;
        } else if !in_code && l.starts_with('#') {
            out.insert(slug(l.trim_start_matches('#')));
        }
    }
    out
}

/// Every `](target)` outside code blocks and inline code.
fn links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut in_code = false;
    for l in text.lines() {
        if l.trim_start().starts_with("```") {
            in_code = !in_code;
            continue;
        }
        if in_code {
            continue;
        }
        // Drop inline code spans.
        let mut plain = String::new();
        for (i, part) in l.split('`').enumerate() {
            if i % 2 == 0 {
                plain.push_str(part);
            }
        }
        let mut rest = plain.as_str();
        while let Some(i) = rest.find("](") {
            let after = &rest[i + 2..];
            let Some(end) = after.find(')') else { break };
            out.push(after[..end].to_string());
            rest = &after[end..];
        }
    }
    out
}

fn check_links(file: &Path, errors: &mut Vec<String>) {
    let text = std::fs::read_to_string(file).unwrap();
    for target in links(&text) {
        if target.starts_with("http://")
            || target.starts_with("https://")
            || target.starts_with("mailto:")
        {
            continue;
        }
        let (path, anchor) = match target.split_once('#') {
            Some((p, a)) => (p, Some(a)),
            None => (target.as_str(), None),
        };
        let resolved = if path.is_empty() {
            file.to_path_buf()
        } else {
            file.parent().unwrap().join(path)
        };
        if !resolved.exists() {
            errors.push(format!(
                "{}: link `{target}`: no {}",
                file.display(),
                resolved.display()
            ));
            continue;
        }
        if let Some(a) = anchor {
            let t = std::fs::read_to_string(&resolved).unwrap_or_default();
            if !anchors(&t).contains(a) {
                errors.push(format!(
                    "{}: link `{target}`: no heading `#{a}` there",
                    file.display()
                ));
            }
        }
    }
}

#[test]
fn every_link_of_the_book_and_the_readme_resolves() {
    let _turn = shared();
    let mut errors = Vec::new();
    for c in chapters() {
        check_links(&c, &mut errors);
    }
    check_links(&Path::new(ROOT).join("README.md"), &mut errors);
    assert!(errors.is_empty(), "broken links:\n{}", errors.join("\n"));
}

#[test]
fn the_summary_lists_every_chapter_and_only_chapters_that_exist() {
    let _turn = shared();
    let summary = std::fs::read_to_string(docs().join("SUMMARY.md")).unwrap();
    let listed: BTreeSet<String> = links(&summary).into_iter().collect();
    for l in &listed {
        assert!(
            docs().join(l).exists(),
            "SUMMARY.md lists {l}, which does not exist"
        );
    }
    for c in chapters() {
        let name = c.file_name().unwrap().to_string_lossy().to_string();
        if name == "SUMMARY.md" {
            continue;
        }
        assert!(listed.contains(&name), "docs/{name} is not in SUMMARY.md");
    }
    let book = std::fs::read_to_string(docs().join("book.toml")).unwrap();
    assert!(
        book.contains("src = \".\""),
        "the book's sources are docs/ itself"
    );
}

/// Every Rust listing of the book is `{{#include FILE:ANCHOR}}` of a file the workspace builds,
/// with that anchor in it; the README's listing is lines of the example it cites.
#[test]
fn every_rust_listing_is_included_from_compiled_source() {
    let _turn = shared();
    let mut errors = Vec::new();
    for c in chapters() {
        let text = std::fs::read_to_string(&c).unwrap();
        let mut lines = text.lines();
        while let Some(l) = lines.next() {
            if l.trim() != "```rust" {
                continue;
            }
            let body: Vec<&str> = lines.by_ref().take_while(|l| l.trim() != "```").collect();
            let include = body.first().and_then(|b| {
                b.trim()
                    .strip_prefix("{{#include ")
                    .and_then(|r| r.strip_suffix("}}"))
            });
            let Some(spec) = include.filter(|_| body.len() == 1) else {
                errors.push(format!(
                    "{}: a Rust listing that is not one {{{{#include}}}}",
                    c.display()
                ));
                continue;
            };
            let (file, anchor) = spec.split_once(':').unwrap_or((spec, ""));
            let path = c.parent().unwrap().join(file);
            let Ok(src) = std::fs::read_to_string(&path) else {
                errors.push(format!(
                    "{}: includes {}, which does not exist",
                    c.display(),
                    path.display()
                ));
                continue;
            };
            let compiled = file.contains("examples/")
                || file.contains("crates/")
                || file.contains("gateways/");
            if !compiled {
                errors.push(format!(
                    "{}: includes {file}, not a crate the workspace builds",
                    c.display()
                ));
            }
            if !anchor.is_empty()
                && !(src.contains(&format!("ANCHOR: {anchor}"))
                    && src.contains(&format!("ANCHOR_END: {anchor}")))
            {
                errors.push(format!("{}: {file} has no anchor `{anchor}`", c.display()));
            }
        }
    }
    // The README shows a few lines of the yaw damper's main, as they are in the source.
    let readme = std::fs::read_to_string(Path::new(ROOT).join("README.md")).unwrap();
    let example =
        std::fs::read_to_string(Path::new(ROOT).join("examples/yaw-damper/src/main.rs")).unwrap();
    let mut lines = readme.lines();
    while let Some(l) = lines.next() {
        if l.trim() == "```rust" {
            for code in lines.by_ref().take_while(|l| l.trim() != "```") {
                let code = code.split("/*").next().unwrap().trim();
                if !code.is_empty() && !example.contains(code) {
                    errors.push(format!(
                        "README.md: `{code}` is not in examples/yaw-damper/src/main.rs"
                    ));
                }
            }
        }
    }
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}

#[test]
fn the_readme_is_a_front_door() {
    let _turn = shared();
    let readme = std::fs::read_to_string(Path::new(ROOT).join("README.md")).unwrap();
    let n = readme.lines().count();
    assert!(
        n <= 250,
        "README.md has {n} lines; move the manual into the book"
    );
    for cmd in ["cargo run --release", "cargo test --release"] {
        assert!(readme.contains(cmd), "the README names `{cmd}`");
    }
}

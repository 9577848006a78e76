//! Dependencies point one way: no two of skybus's modules import each other. Read from the
//! source (`crate::<module>` paths outside comments), so a new import that closes a cycle fails
//! here, naming both modules.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

const MODULES: [&str; 17] = [
    "msg",
    "status",
    "top",
    "flight",
    "time",
    "bus",
    "exec",
    "sched",
    "metrics",
    "config",
    "launch",
    "report",
    "component",
    "gateway",
    "algo",
    "sim",
    "analyze",
];

/// Cycles still to be untangled: none.
const KNOWN: [(&str, &str); 0] = [];

fn sources(dir: &Path, out: &mut String) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push_str(&std::fs::read_to_string(&p).unwrap());
        }
    }
}

#[test]
fn no_two_modules_import_each_other() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut deps: BTreeMap<&str, BTreeSet<&str>> = BTreeMap::new();
    for m in MODULES {
        let mut text = String::new();
        let dir = src.join(m);
        if dir.is_dir() {
            sources(&dir, &mut text);
        } else {
            text = std::fs::read_to_string(src.join(format!("{m}.rs"))).unwrap();
        }
        let code: String = text
            .lines()
            .filter(|l| !l.trim_start().starts_with("//"))
            .collect::<Vec<_>>()
            .join("\n");
        let used = deps.entry(m).or_default();
        for other in MODULES.iter().filter(|o| **o != m) {
            if code.contains(&format!("crate::{other}::"))
                || code.contains(&format!("crate::{other};"))
                || code.contains(&format!("crate::{other} "))
            {
                used.insert(other);
            }
        }
    }
    let mut cycles = Vec::new();
    for (a, used) in &deps {
        for b in used {
            if a < b && deps[b].contains(a) && !KNOWN.contains(&(*a, *b)) {
                cycles.push(format!("{a} <-> {b}"));
            }
        }
    }
    assert!(
        cycles.is_empty(),
        "modules importing each other: {cycles:?}"
    );
    // The core below the launcher knows neither the launcher nor the service API.
    for core in ["msg", "time", "bus", "exec", "sched", "metrics", "status"] {
        for up in ["launch", "component", "report", "config"] {
            assert!(!deps[core].contains(up), "{core} imports {up}");
        }
    }
    // The core knows no flight: no module of it imports the flight bundle, whose kinds,
    // messages, sections and scoring it is handed at run time (`config::Bundle`).
    let bundle = ["flight", "algo", "sim", "analyze"];
    for core in MODULES.iter().filter(|m| !bundle.contains(m)) {
        for b in bundle {
            assert!(
                !deps[core].contains(b),
                "the core module {core} imports the flight bundle's {b}"
            );
        }
    }
}

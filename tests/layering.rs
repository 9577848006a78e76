//! Dependencies point one way. Read from the source and the manifests, so a new import that
//! closes a cycle, or a core that learns of a bundle, fails here, naming both sides:
//!
//! - the core crate (`crates/skybus`) depends on no bundle, and no two of its modules import
//!   each other; the modules below the launcher know neither the launcher nor the service API;
//! - the flight bundle's modules import each other one way only;
//! - the `skybus` command (`src/`) uses the core alone, and its binary carries no code of the
//!   flight bundle (no symbol of `skybus_flight`).

use crate::common::shared;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

const CORE: [&str; 12] = [
    "msg",
    "status",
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
];

const FLIGHT: [&str; 12] = [
    "algo", "analyze", "cli", "kinds", "msg", "plots", "record", "score", "settings", "sim",
    "tasks", "tests",
];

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

/// The text of module `m` of the crate at `src`, comments dropped.
fn module_code(src: &Path, m: &str) -> String {
    let mut text = String::new();
    let dir = src.join(m);
    if dir.is_dir() {
        sources(&dir, &mut text);
    }
    if let Ok(t) = std::fs::read_to_string(src.join(format!("{m}.rs"))) {
        text.push_str(&t);
    }
    assert!(!text.is_empty(), "no module `{m}` in {}", src.display());
    text.lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// Module → the modules of the same crate it imports (`crate::<module>` paths).
fn deps_of<'a>(src: &Path, modules: &[&'a str]) -> BTreeMap<&'a str, BTreeSet<&'a str>> {
    let mut deps: BTreeMap<&str, BTreeSet<&str>> = BTreeMap::new();
    for &m in modules {
        let code = module_code(src, m);
        let used = deps.entry(m).or_default();
        for other in modules.iter().filter(|o| **o != m) {
            if code.contains(&format!("crate::{other}::"))
                || code.contains(&format!("crate::{other};"))
                || code.contains(&format!("crate::{other} "))
                || code.contains(&format!("crate::{other}::{{"))
            {
                used.insert(other);
            }
        }
    }
    deps
}

fn assert_no_cycles(what: &str, deps: &BTreeMap<&str, BTreeSet<&str>>) {
    let mut cycles = Vec::new();
    for (a, used) in deps {
        for b in used {
            if a < b && deps[b].contains(a) {
                cycles.push(format!("{a} <-> {b}"));
            }
        }
    }
    assert!(
        cycles.is_empty(),
        "{what}: modules importing each other: {cycles:?}"
    );
}

#[test]
fn no_two_modules_of_the_core_import_each_other_and_the_base_knows_no_launcher() {
    let _turn = shared();
    let deps = deps_of(&Path::new(ROOT).join("crates/skybus/src"), &CORE);
    assert_no_cycles("the core", &deps);
    for core in ["msg", "time", "bus", "exec", "sched", "metrics", "status"] {
        for up in ["launch", "component", "report", "config"] {
            assert!(!deps[core].contains(up), "{core} imports {up}");
        }
    }
}

#[test]
fn the_flight_bundles_modules_import_each_other_one_way() {
    let _turn = shared();
    let deps = deps_of(&Path::new(ROOT).join("crates/skybus-flight/src"), &FLIGHT);
    assert_no_cycles("the flight bundle", &deps);
    // The algorithms and simulators are pure: they know no task, scoring or command line.
    for low in ["algo", "sim"] {
        for up in ["tasks", "score", "record", "cli", "analyze", "plots"] {
            assert!(!deps[low].contains(up), "{low} imports {up}");
        }
    }
}

#[test]
fn the_core_and_the_command_know_no_bundle() {
    let _turn = shared();
    let manifest =
        std::fs::read_to_string(Path::new(ROOT).join("crates/skybus/Cargo.toml")).unwrap();
    assert!(
        !manifest.contains("skybus-flight"),
        "the core crate depends on the flight bundle"
    );
    let mut core = String::new();
    sources(&Path::new(ROOT).join("crates/skybus/src"), &mut core);
    assert!(
        !core.contains("skybus_flight"),
        "the core names the flight bundle's crate"
    );
    let mut cli = String::new();
    sources(&Path::new(ROOT).join("src"), &mut cli);
    assert!(
        !cli.contains("skybus_flight"),
        "the skybus command uses the flight bundle's crate"
    );
}

/// The `skybus` binary links no flight code: not one symbol of the `skybus_flight` crate (its
/// mangled names carry the crate's name), while the flight binaries have thousands.
#[test]
fn the_skybus_binary_carries_no_symbol_of_the_flight_bundle() {
    let _turn = shared();
    let bin_dir = Path::new(env!("CARGO_BIN_EXE_skybus")).parent().unwrap();
    let count = |bin: &Path| -> usize {
        let data = std::fs::read(bin).unwrap();
        data.windows(b"skybus_flight".len())
            .filter(|w| *w == b"skybus_flight")
            .count()
    };
    let cli = count(&bin_dir.join("skybus"));
    let imu = count(&bin_dir.join("skybus-imu"));
    assert!(imu > 100, "the flight binary should name its crate: {imu}");
    assert_eq!(cli, 0, "`skybus` carries {cli} mentions of skybus_flight");
}

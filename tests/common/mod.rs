//! Helpers shared by the integration tests: run the real `skybus` binary (which starts the real
//! service binaries as processes) on variants of the default deployment.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Mutex;

/// Multi-process runs in one test binary take turns: each uses both cores at SCHED_FIFO.
pub static RUNS: Mutex<()> = Mutex::new(());

pub fn skybus() -> Command {
    Command::new(env!("CARGO_BIN_EXE_skybus"))
}

/// A fresh scratch directory under the target dir.
pub fn scratch(name: &str) -> PathBuf {
    let d =
        PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The default deployment text, pointing at the embedded aircraft so it works from any dir.
pub fn default_toml() -> String {
    skybus::flight::DEFAULT_DEPLOYMENT.replace(
        "file = \"aircraft/heavy-transport.toml\"",
        "file = \"embedded:heavy-transport\"",
    )
}

/// Writes `text` as a deployment file in `dir`.
pub fn write_deployment(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

pub fn run_ok(cmd: &mut Command) -> Output {
    let out = cmd.output().expect("run skybus");
    assert!(
        out.status.success(),
        "skybus failed: {}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

pub fn report(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("report.json")).expect("report.json");
    serde_json::from_str(&text).unwrap()
}

pub fn task<'a>(r: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    r["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["name"] == name)
        .unwrap_or_else(|| panic!("task {name}"))
}

pub fn topic<'a>(r: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    r["topics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["name"] == name)
        .unwrap_or_else(|| panic!("topic {name}"))
}

pub fn service<'a>(r: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    r["services"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == name)
        .unwrap_or_else(|| panic!("service {name}"))
}

/// The uid of `nobody`, as which tests act as another, unprivileged user.
pub const NOBODY: u32 = 65534;

/// `program` run as `nobody` (no groups, no inherited capabilities), through setpriv.
pub fn as_nobody(program: &Path) -> Command {
    let mut c = Command::new("setpriv");
    c.args([
        &format!("--reuid={NOBODY}"),
        &format!("--regid={NOBODY}"),
        "--clear-groups",
        "--inh-caps=-all",
        "--",
    ])
    .arg(program);
    c
}

/// Rows of a recorded topic: (logical_ns, flags, payload cells as text).
pub fn record(dir: &Path, topic: &str) -> Vec<(u64, u32, Vec<String>)> {
    record_rows(dir, topic)
        .into_iter()
        .map(|c| {
            (
                c[0].parse().unwrap(),
                c[2].parse().unwrap(),
                c[5..].to_vec(),
            )
        })
        .collect()
}

/// A topic's recorded samples: (origin ns as written, logical ns, payload columns).
#[allow(dead_code)]
pub fn record_by_origin(dir: &Path, topic: &str) -> Vec<(String, u64, Vec<String>)> {
    record_rows(dir, topic)
        .into_iter()
        .map(|c| (c[3].clone(), c[0].parse().unwrap(), c[5..].to_vec()))
        .collect()
}

/// The CSV rows of a topic's recording, header skipped.
fn record_rows(dir: &Path, topic: &str) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(dir.join("record").join(format!("{topic}.csv"))).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

/// Waits (at most 30 s) until the run in `dir` has started incarnation `n` of `service`, then
/// sleeps `fly` and kills that incarnation with SIGKILL; returns its pid.
pub fn kill_after(dir: &Path, service: &str, n: u32, fly: std::time::Duration) -> i32 {
    let pid_file = dir.join("pids").join(format!("{service}.{n}"));
    let t0 = std::time::Instant::now();
    while !pid_file.exists() {
        assert!(
            t0.elapsed() < std::time::Duration::from_secs(30),
            "{service} never started"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(fly);
    let pid: i32 = std::fs::read_to_string(&pid_file)
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0);
    pid
}

/// Shared-memory files of any skybus domain owned by `pid` (the launcher).
pub fn leftovers_of(pid: u32) -> Vec<PathBuf> {
    let head = format!("skybus{pid}x");
    let mut found = Vec::new();
    fn walk(d: &Path, head: &str, out: &mut Vec<PathBuf>) {
        let Ok(rd) = std::fs::read_dir(d) else { return };
        for e in rd.flatten() {
            let n = e.file_name().to_string_lossy().to_string();
            if n.starts_with(head) {
                out.push(e.path());
            } else if e.path().is_dir() {
                walk(&e.path(), head, out);
            }
        }
    }
    walk(Path::new("/dev/shm"), &head, &mut found);
    walk(&skybus::bus::user_root(), &head, &mut found);
    found
}

/// Python packages the tests use as participants and readers nobody here wrote (`.ci/run`
/// installs the same ones).
pub const PYTHON_PACKAGES: [&str; 5] = [
    "iceoryx2==0.10.0",
    "mcap==1.6.0",
    "jsonschema==4.23.0",
    "jsbsim==1.3.3",
    "eclipse-zenoh==1.10.2",
];

/// The Python with [`PYTHON_PACKAGES`]: `SKYBUS_PYTHON`, else `.venv/bin/python` (which
/// `.ci/run` creates; made here if missing). The tests of one binary run in parallel and would
/// all pip-install into the same venv at once: the first one makes it, under a process-wide
/// once and a file lock (another `cargo test` may be making it too), and the others wait.
#[allow(dead_code)]
pub fn python() -> PathBuf {
    static PYTHON: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    PYTHON.get_or_init(set_up_python).clone()
}

fn set_up_python() -> PathBuf {
    if let Ok(p) = std::env::var("SKYBUS_PYTHON") {
        return PathBuf::from(p);
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let lock = std::fs::File::create(root.join(".venv.lock")).unwrap();
    lock.lock().unwrap(); // released when `lock` drops, after the venv is ready
    let venv = root.join(".venv");
    let py = venv.join("bin").join("python");
    let ready = |py: &Path| {
        Command::new(py)
            .args(["-c", "import iceoryx2, mcap, jsonschema, jsbsim, zenoh"])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !ready(&py) {
        let ok = (py.exists()
            || Command::new("python3")
                .args(["-m", "venv"])
                .arg(&venv)
                .status()
                .is_ok_and(|s| s.success()))
            && Command::new(&py)
                .args(["-m", "pip", "install", "--quiet"])
                .args(PYTHON_PACKAGES)
                .status()
                .is_ok_and(|s| s.success());
        assert!(
            ok,
            "cannot set up {} with pip install {}",
            venv.display(),
            PYTHON_PACKAGES.join(" ")
        );
    }
    py
}

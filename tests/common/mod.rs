//! Helpers shared by the integration tests: run the real `skybus` binary (which starts the real
//! service binaries as processes) on variants of the default deployment.
#![allow(dead_code)]

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::{RwLock, RwLockReadGuard, RwLockWriteGuard};
use std::time::Instant;

/// Every test of the system binary takes this: a real-time run exclusively (it uses both cores
/// at SCHED_FIFO, and a test beside it would be the weather it must not depend on), every other
/// test shared with the others like it.
static TURNS: RwLock<()> = RwLock::new(());

/// A turn on the machine. When it ends it appends one line to `turns.log` in the tests' scratch
/// directory (kind, test, seconds waited, seconds held), so a slow suite says which tests its
/// time went to: `sort -k4 -n target/tmp/turns.log` (or `$CARGO_TARGET_DIR/tmp/`).
pub struct Turn<G> {
    _guard: G,
    kind: &'static str,
    asked: Instant,
    got: Instant,
}

impl<G> Drop for Turn<G> {
    fn drop(&mut self) {
        let name = std::thread::current().name().unwrap_or("?").to_string();
        let line = format!(
            "{} {} {:.1} {:.1}\n",
            self.kind,
            name,
            (self.got - self.asked).as_secs_f64(),
            self.got.elapsed().as_secs_f64()
        );
        let log = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("turns.log");
        if let Ok(mut f) = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(log)
        {
            let _ = f.write_all(line.as_bytes());
        }
    }
}

/// The whole machine, for a test that flies in real time.
pub fn exclusive() -> Turn<RwLockWriteGuard<'static, ()>> {
    let asked = Instant::now();
    let guard = TURNS.write().unwrap_or_else(|e| e.into_inner());
    Turn {
        _guard: guard,
        kind: "exclusive",
        asked,
        got: Instant::now(),
    }
}

/// A turn beside other tests that do not fly in real time.
pub fn shared() -> Turn<RwLockReadGuard<'static, ()>> {
    let asked = Instant::now();
    let guard = TURNS.read().unwrap_or_else(|e| e.into_inner());
    Turn {
        _guard: guard,
        kind: "shared",
        asked,
        got: Instant::now(),
    }
}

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
    skybus_flight::DEFAULT_DEPLOYMENT.replace(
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
pub const PYTHON_PACKAGES: [&str; 6] = [
    "iceoryx2==0.10.0",
    "mcap==1.6.0",
    "jsonschema==4.23.0",
    "junitparser==3.2.0",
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
            .args([
                "-c",
                "import iceoryx2, mcap, jsonschema, junitparser, jsbsim, zenoh",
            ])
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

/// Makes this test process find the service binaries beside the built `skybus` (a test binary
/// runs from `target/<profile>/deps/`, where `config::catalog::default_bin_dir` would look).
pub fn use_built_binaries() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let dir = Path::new(env!("CARGO_BIN_EXE_skybus")).parent().unwrap();
        // SAFETY: set once, before any thread of this test process reads the environment for it.
        unsafe { std::env::set_var("SKYBUS_BIN_DIR", dir) };
    });
}

/// Loads deployment `path` (None: the default deployment, as `skybus` embeds it) in this
/// process, as `skybus` does: asking the binaries beside the built `skybus`.
pub fn load(path: Option<&Path>) -> skybus::config::LoadedDeployment {
    use_built_binaries();
    let opts = skybus::config::LoadOptions::default();
    match path {
        Some(p) => skybus::config::load_file(p, &opts),
        None => skybus::config::load_text(
            skybus_flight::DEFAULT_DEPLOYMENT,
            "<embedded>/config/default.toml",
            None,
            &opts,
        ),
    }
    .unwrap_or_else(|e| panic!("{e}"))
}

/// A binary of another workspace crate (`yaw-damper`, `relay`, `skybus-zenoh-gateway`), beside
/// the built `skybus`: `cargo test` builds it because its crate has tests of its own.
pub fn workspace_bin(name: &str) -> PathBuf {
    let bin = Path::new(env!("CARGO_BIN_EXE_skybus"))
        .parent()
        .unwrap()
        .join(name);
    assert!(
        bin.exists(),
        "{} is not built: run the workspace's tests (`cargo test --release` at the root) or `cargo build --release --workspace`",
        bin.display()
    );
    bin
}

/// Replays the recording of the run in `dir` (`skybus replay DIR/record.mcap`, the deployment
/// taken from the recording) and checks it: bit for bit, or, where the run missed a deadline,
/// identical up to its first miss (the only thing allowed to break determinism). Returns the
/// replay's report.
pub fn assert_replays(dir: &Path) -> serde_json::Value {
    let out = skybus()
        .args(["replay", "--json", "--out"])
        .arg(dir.join("replay"))
        .arg(dir.join("record.mcap"))
        .output()
        .unwrap();
    let r: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|_| panic!("replay failed: {}", String::from_utf8_lossy(&out.stderr)));
    // A lockstep run (lockstep.json, no report.json) misses nothing.
    let first_miss = if dir.join("report.json").exists() {
        report(dir)["tasks"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|t| t["first_miss_s"].as_f64())
            .fold(f64::INFINITY, f64::min)
    } else {
        f64::INFINITY
    };
    if let Some(d) = r["first_difference"].as_object() {
        let at = d["logical_s"].as_f64().unwrap();
        assert!(
            at >= first_miss,
            "the replay differs at {at} s, before the run's first miss ({first_miss} s): {r}"
        );
        eprintln!("note: replay identical up to the run's first miss at {first_miss} s (differs at {at} s)");
    } else {
        assert_eq!(r["identical"], true, "{r}");
    }
    let compared: u64 = r["compared"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c[1].as_u64().unwrap())
        .sum();
    assert!(compared > 0, "nothing compared: {r}");
    r
}

/// Logical time (ns) of the first miss, skip or late start in a run; `u64::MAX` if none.
pub fn first_miss_ns(d: &Path) -> u64 {
    report(d)["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|t| t["first_miss_s"].as_f64())
        .map(|s| (s * 1e9).round() as u64)
        .min()
        .unwrap_or(u64::MAX)
}

/// The default deployment flown `seconds` in lockstep, fault-free: its `lockstep.json`. A
/// real run without a miss flies exactly this stream (tests/determinism.rs), so it is a
/// fault-free flight without the host's weather; not real time, so flown beside other tests.
pub fn fault_free_lockstep(name: &str, seconds: &str) -> serde_json::Value {
    let _turn = shared();
    let dir = scratch(name);
    run_ok(
        skybus()
            .args([
                "run",
                "--lockstep",
                "--quiet",
                "--duration",
                seconds,
                "--out",
            ])
            .arg(&dir),
    );
    serde_json::from_str(&std::fs::read_to_string(dir.join("lockstep.json")).unwrap()).unwrap()
}

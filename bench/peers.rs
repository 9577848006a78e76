//! The same 1 kHz three-stage pipeline — source → filter → sink, 64-byte messages — on skybus,
//! on dora-rs and on Copper, on the same two cores, one after the other in one run.
//!
//! * **skybus**: three services (`examples/relay`: relay-source, relay, relay-sink), each its own
//!   process, released by the executor at absolute times on SCHED_FIFO, phase-aligned: the
//!   source at 0 with a 100 µs LET, the filter at 100 µs (core 1), the sink at 200 µs. A
//!   stage reads its input at its release, so its hop latency is the designed phase step. The
//!   filter and sink *await* their inputs (`await_inputs`): a stage whose producer is late waits
//!   for the token due, up to its own deadline less its budget, instead of reading the one
//!   before. They read queuing ports (`Reader::drain_at`), as dora's nodes take every message:
//!   a token whose producer finished past its LET is forwarded at the stage's next release,
//!   a period late and stamped with the logical time of the release that was due to forward
//!   it (never passed on as on time), instead of being superseded by the next one.
//! * **skybus-group**: the same three tasks as one service whose tasks are a task group on
//!   core 0 (`group = "pipe"`): one thread wakes once per period and steps source, filter and
//!   sink in order, the filter and sink right after their producers, each under its own LET.
//!   The deployment uses one core, so the launcher monitors one. Its hops are function calls
//!   in one thread and iceoryx2 topics inside one process — comparable with Copper's.
//! * **dora-rs** 1.1 (`bench/peers/dora`, Rust nodes on `dora-node-api`): three processes under
//!   `dora run`, the source on dora's 1 ms timer, filter and sink woken by each message.
//! * **Copper** 1.3 (`bench/peers/copper`): one process; its runtime calls the three tasks one
//!   after another each iteration, paced at 1 kHz by its `LoopRateLimiter`. Its "hops" are
//!   function calls in one thread, not transports between processes — shown, not compared.
//!
//! Every stage stamps and reads CLOCK_MONOTONIC. Figures: the source's period error |interval −
//! 1 ms| (release-rate jitter), each hop's latency (stamp at publication → the next stage's
//! read), end to end (source's stamp → sink's read), messages lost, and CPU per message (user +
//! system time of the whole framework — launcher, daemons, monitors included — over messages
//! the sink received). The peers run at SCHED_FIFO 50 through `chrt` where the machine allows
//! it, as skybus's tasks do, so that priority is not what differs.
//!
//! `cargo bench --bench peers [-- --quick] [-- --json]` (`--quick`: 5 s each instead of 30 s).
//! Needs the dora CLI (`pip install dora-rs-cli==1.1.0`; `.venv/bin/dora` is used if present);
//! without it the dora row says so.

#[path = "common.rs"]
mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let json = args.iter().any(|a| a == "--json");
    let secs: u64 = if args.iter().any(|a| a == "--quick") {
        5
    } else {
        30
    };
    let base = Path::new(ROOT).join("target/bench-peers");
    let _ = std::fs::remove_dir_all(&base);
    std::fs::create_dir_all(&base).unwrap();
    let mut rows = vec![];
    let mut notes = vec![];
    match run_skybus(&base.join("skybus"), secs, false) {
        Ok(r) => rows.push(r),
        Err(e) => notes.push(format!("skybus: {e}")),
    }
    match run_skybus(&base.join("skybus-group"), secs, true) {
        Ok(r) => rows.push(r),
        Err(e) => notes.push(format!("skybus-group: {e}")),
    }
    match run_dora(&base.join("dora"), secs) {
        Ok(r) => rows.push(r),
        Err(e) => notes.push(format!("dora-rs: {e}")),
    }
    match run_copper(&base.join("copper"), secs) {
        Ok(r) => rows.push(r),
        Err(e) => notes.push(format!("Copper: {e}")),
    }
    let mut ratios = serde_json::Map::new();
    for s in rows.iter().filter(|r| r.framework.starts_with("skybus")) {
        let sky = s.framework.replace('-', "_");
        for r in rows.iter().filter(|r| !r.framework.starts_with("skybus")) {
            let name = r.framework.to_lowercase().replace('-', "_");
            for (fig, a, b) in [
                ("period_error_p99", r.period_error.p99, s.period_error.p99),
                ("period_error_max", r.period_error.max, s.period_error.max),
                ("cpu_per_message", r.cpu_us_per_msg, s.cpu_us_per_msg),
                ("e2e_p99", r.e2e.p99, s.e2e.p99),
                ("e2e_max", r.e2e.max, s.e2e.max),
            ] {
                if b > 0.0 {
                    ratios.insert(format!("{name}_over_{sky}_{fig}"), (a / b).into());
                }
            }
        }
    }
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "seconds": secs, "results": rows, "ratios": ratios, "notes": notes,
            }))
            .unwrap()
        );
        return;
    }
    print_table(&rows, secs);
    for (k, v) in &ratios {
        println!("{k}: {:.2}", v.as_f64().unwrap());
    }
    for n in &notes {
        println!("note: {n}");
    }
}

/// The rows, for a terminal. `late` (skybus): the source's and filter's releases that missed
/// their LET, whose tokens go on a period late (see [`Row::late`]).
fn print_table(rows: &[Row], secs: u64) {
    println!("{secs} s per framework, 1 kHz, 64 B; µs (p50 / p99 / p99.9 / max)");
    println!(
        "{:<12} {:>7} {:>5} {:>5} {:>30} {:>30} {:>30} {:>30} {:>8}",
        "",
        "msgs",
        "lost",
        "late",
        "source period error",
        "hop 1 (src → filter)",
        "hop 2 (filter → sink)",
        "end to end",
        "CPU/msg"
    );
    for r in rows {
        println!(
            "{:<12} {:>7} {:>5} {:>5} {:>30} {:>30} {:>30} {:>30} {:>8.1}",
            r.framework,
            r.received,
            r.lost,
            r.late.map_or("—".to_string(), |n| n.to_string()),
            r.period_error.text(),
            r.hop1.text(),
            r.hop2.text(),
            r.e2e.text(),
            r.cpu_us_per_msg
        );
    }
}

#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
struct Pcts {
    p50: f64,
    p99: f64,
    p999: f64,
    max: f64,
    count: u64,
}

impl Pcts {
    fn of_ns(mut v: Vec<u64>) -> Self {
        if v.is_empty() {
            return Self::default();
        }
        v.sort_unstable();
        let p = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
        Self {
            p50: p(0.5),
            p99: p(0.99),
            p999: p(0.999),
            max: p(1.0),
            count: v.len() as u64,
        }
    }
    fn of_report(v: &serde_json::Value) -> Self {
        let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
        Self {
            p50: f("p50"),
            p99: f("p99"),
            p999: f("p999"),
            max: f("max"),
            count: v["count"].as_u64().unwrap_or(0),
        }
    }
    fn text(&self) -> String {
        format!(
            "{:.1} / {:.1} / {:.1} / {:.1}",
            self.p50, self.p99, self.p999, self.max
        )
    }
}

#[derive(Debug, Clone, serde::Serialize)]
struct Row {
    framework: String,
    /// What its hops are: between processes, or calls within one.
    hops: &'static str,
    received: u64,
    lost: u64,
    /// skybus: releases of the source and the filter that ended past their LET or were skipped
    /// (their deadline misses), counted apart from the tokens lost. A late release's token is
    /// not passed on as on time: the next stage, released before it was written, forwards it
    /// at its next release from its queuing port, a period late, with the next token. So
    /// `late` is what adds a period to a token's end to end; a token is lost only when it was
    /// never written (a skipped release) or overflowed a queue. (The peers have no LET:
    /// `None`.)
    late: Option<u64>,
    period_error: Pcts,
    hop1: Pcts,
    hop2: Pcts,
    e2e: Pcts,
    cpu_us_per_msg: f64,
    fifo: bool,
}

/// User + system CPU time of every waited-for descendant so far, µs.
fn children_cpu_us() -> f64 {
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut u) };
    let t = |tv: libc::timeval| tv.tv_sec as f64 * 1e6 + tv.tv_usec as f64;
    t(u.ru_utime) + t(u.ru_stime)
}

/// Runs `cmd`, at SCHED_FIFO 50 through `chrt` when `fifo`; its CPU time, µs.
fn timed(mut cmd: Command, what: &str) -> Result<(f64, std::process::Output), String> {
    let before = children_cpu_us();
    let out = cmd
        .output()
        .map_err(|e| format!("cannot start {what}: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "{what} failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .rev()
                .take(8)
                .collect::<Vec<_>>()
                .join(" | ")
        ));
    }
    Ok((children_cpu_us() - before, out))
}

/// Whether `chrt -f 50` works here (root or CAP_SYS_NICE).
fn fifo_allowed() -> bool {
    Command::new("chrt")
        .args(["-f", "50", "true"])
        .output()
        .is_ok_and(|o| o.status.success())
}

fn with_fifo(program: &Path, fifo: bool) -> Command {
    if fifo {
        let mut c = Command::new("chrt");
        c.args(["-f", "50"]).arg(program);
        c
    } else {
        Command::new(program)
    }
}

/// The pipeline's deployment: three services, or one whose tasks are a task group on core 0.
fn pipeline_toml(relay: &Path, secs: u64, grouped: bool) -> String {
    let mut s = format!(
        "name = \"peers-pipeline\"\ncores = {}\nduration_s = {secs}\nseed = 1\nbase_tick_us = 100\n\
         [exec]\nrealtime = \"auto\"\nstart_delay_ms = 200\n",
        if grouped { "[0]" } else { "[0, 1]" }
    );
    if grouped {
        s += &format!(
            "[[service]]\nname = \"pipeline\"\nbinary = \"{}\"\n",
            relay.display()
        );
    }
    for (i, (name, kind, core, offset, input, output)) in [
        ("source", "relay-source", 0, 0, None, Some("pipe.a")),
        ("filter", "relay", 1, 100, Some("pipe.a"), Some("pipe.b")),
        ("sink", "relay-sink", 0, 200, Some("pipe.b"), None),
    ]
    .into_iter()
    .enumerate()
    {
        if grouped {
            s += &format!(
                "[[service.task]]\nname = \"t{i}\"\nkind = \"{kind}\"\nperiod_us = 1000\n\
                 deadline_us = 100\noffset_us = {offset}\nwcet_us = 30\ncore = 0\ngroup = \"pipe\"\n"
            );
        } else {
            s += &format!(
                "[[service]]\nname = \"{name}\"\nbinary = \"{}\"\n[[service.task]]\nname = \"t{i}\"\n\
                 kind = \"{kind}\"\nperiod_us = 1000\ndeadline_us = 100\noffset_us = {offset}\nwcet_us = 30\ncore = {core}\n\
                 await_inputs = true\n",
                relay.display()
            );
        }
        if let Some(t) = input {
            s += &format!("inputs = {{ in = \"{t}\" }}\n");
        }
        if let Some(t) = output {
            s += &format!("outputs = {{ out = \"{t}\" }}\n");
        }
    }
    s += "[[chain]]\nname = \"pipeline\"\ntopics = [\"pipe.a\", \"pipe.b\"]\n[record]\ntopics = []\n";
    s
}

/// The skybus pipeline: three services (`grouped = false`) or one service whose three tasks are
/// a task group on core 0.
fn run_skybus(dir: &Path, secs: u64, grouped: bool) -> Result<Row, String> {
    std::fs::create_dir_all(dir).map_err(|e| e.to_string())?;
    let relay = common::workspace_binary("relay", "relay")?;
    let s = pipeline_toml(&relay, secs, grouped);
    let cfg = dir.join("pipeline.toml");
    std::fs::write(&cfg, s).map_err(|e| e.to_string())?;
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_skybus"));
    cmd.args(["run", "--quiet", "--out"])
        .arg(dir.join("out"))
        .arg(&cfg);
    let (cpu, _) = timed(cmd, "skybus run")?;
    let text = std::fs::read_to_string(dir.join("out/report.json")).map_err(|e| e.to_string())?;
    let r: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
    let task = |n: &str| {
        r["tasks"]
            .as_array()
            .and_then(|ts| ts.iter().find(|t| t["name"] == n))
            .cloned()
            .unwrap_or_default()
    };
    let (src, filter, sink) = (task("t0"), task("t1"), task("t2"));
    let received = sink["counters"]["received"].as_u64().unwrap_or(0);
    Ok(Row {
        framework: if grouped { "skybus-group" } else { "skybus" }.into(),
        hops: if grouped {
            "one thread, iceoryx2 topics in one process, each stage right after its producer"
        } else {
            "between processes (iceoryx2), read at the next stage's release"
        },
        received,
        lost: sink["counters"]["lost"].as_u64().unwrap_or(0),
        late: Some(
            [&src, &filter]
                .iter()
                .map(|t| t["misses"].as_u64().unwrap_or(0) + t["skipped"].as_u64().unwrap_or(0))
                .sum(),
        ),
        period_error: Pcts::of_report(&src["histograms"]["period_error"]),
        hop1: Pcts::of_report(&filter["histograms"]["hop"]),
        hop2: Pcts::of_report(&sink["histograms"]["hop"]),
        e2e: Pcts::of_report(&sink["histograms"]["e2e"]),
        cpu_us_per_msg: cpu / received.max(1) as f64,
        fifo: r["realtime"].as_bool().unwrap_or(false),
    })
}

/// The three nodes' sample files, written at their stop: (source, filter, sink).
fn samples(dir: &Path) -> Result<[serde_json::Value; 3], String> {
    let read = |n: &str| -> Result<serde_json::Value, String> {
        let p = dir.join(format!("{n}.json"));
        let t = std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?;
        serde_json::from_str(&t).map_err(|e| format!("{}: {e}", p.display()))
    };
    Ok([read("src")?, read("filter")?, read("sink")?])
}

fn series(v: &serde_json::Value, key: &str) -> Vec<u64> {
    v[key]
        .as_array()
        .map(|a| a.iter().filter_map(|x| x.as_u64()).collect())
        .unwrap_or_default()
}

fn peer_row(
    framework: &str,
    hops: &'static str,
    dir: &Path,
    cpu: f64,
    fifo: bool,
) -> Result<Row, String> {
    let [src, filter, sink] = samples(dir)?;
    let received = sink["received"].as_u64().unwrap_or(0);
    Ok(Row {
        framework: framework.into(),
        hops,
        received,
        lost: sink["lost"].as_u64().unwrap_or(0),
        late: None,
        period_error: Pcts::of_ns(
            series(&src, "interval_ns")
                .iter()
                .map(|i| i.abs_diff(1_000_000))
                .collect(),
        ),
        hop1: Pcts::of_ns(series(&filter, "hop_ns")),
        hop2: Pcts::of_ns(series(&sink, "hop_ns")),
        e2e: Pcts::of_ns(series(&sink, "e2e_ns")),
        cpu_us_per_msg: cpu / received.max(1) as f64,
        fifo,
    })
}

/// The dora CLI: `.venv/bin/dora`, else one on PATH, else installed into `.venv` with pip
/// (`dora-rs-cli==1.1.0`, the version the dora nodes of `bench/peers/dora` are built against).
fn dora_cli() -> Option<PathBuf> {
    let venv = Path::new(ROOT).join(".venv/bin/dora");
    if venv.exists() {
        return Some(venv);
    }
    let on_path = Command::new("dora")
        .arg("--version")
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|_| PathBuf::from("dora"));
    if on_path.is_some() {
        return on_path;
    }
    eprintln!("peers: no dora CLI; installing dora-rs-cli==1.1.0 into .venv with pip");
    let python = Path::new(ROOT).join(".venv/bin/python");
    if !python.exists() {
        let made = Command::new("python3")
            .args(["-m", "venv"])
            .arg(Path::new(ROOT).join(".venv"))
            .status();
        if !made.is_ok_and(|s| s.success()) {
            eprintln!("peers: python3 -m venv .venv failed");
            return None;
        }
    }
    let installed = Command::new(&python)
        .args(["-m", "pip", "install", "--quiet", "dora-rs-cli==1.1.0"])
        .status();
    if installed.is_ok_and(|s| s.success()) && venv.exists() {
        Some(venv)
    } else {
        eprintln!("peers: pip install dora-rs-cli==1.1.0 failed");
        None
    }
}

fn run_dora(dir: &Path, secs: u64) -> Result<Row, String> {
    let cli = dora_cli().ok_or("no dora CLI: pip install dora-rs-cli==1.1.0 (into .venv)")?;
    std::fs::create_dir_all(dir).map_err(|e| e.to_string())?;
    for n in ["dora-src", "dora-filter", "dora-sink"] {
        common::workspace_binary("dora-bench", n)?;
    }
    let bin = |n: &str| common::bin_dir().join(n).display().to_string();
    let out = dir.display();
    let yaml = format!(
        "nodes:\n\
         - id: src\n  path: {}\n  inputs:\n    tick: dora/timer/millis/1\n  outputs: [out]\n  env: {{ BENCH_OUT: {out} }}\n\
         - id: filter\n  path: {}\n  inputs:\n    in: {{ source: src/out, queue_size: 100 }}\n  outputs: [out]\n  env: {{ BENCH_OUT: {out} }}\n\
         - id: sink\n  path: {}\n  inputs:\n    in: {{ source: filter/out, queue_size: 100 }}\n  env: {{ BENCH_OUT: {out} }}\n",
        bin("dora-src"),
        bin("dora-filter"),
        bin("dora-sink")
    );
    let flow = dir.join("dataflow.yml");
    std::fs::write(&flow, yaml).map_err(|e| e.to_string())?;
    let fifo = fifo_allowed();
    let mut cmd = with_fifo(&cli, fifo);
    cmd.arg("run")
        .arg(&flow)
        .args(["--stop-after", &format!("{secs}s")])
        .current_dir(dir);
    let (cpu, _) = timed(cmd, "dora run")?;
    peer_row(
        "dora-rs",
        "between processes (dora daemon, zenoh below 4 KiB)",
        dir,
        cpu,
        fifo,
    )
}

fn run_copper(dir: &Path, secs: u64) -> Result<Row, String> {
    std::fs::create_dir_all(dir).map_err(|e| e.to_string())?;
    let copper = common::workspace_binary("cu-bench", "cu-bench")?;
    let fifo = fifo_allowed();
    let mut cmd = with_fifo(&copper, fifo);
    cmd.env("BENCH_OUT", dir)
        .env("BENCH_SECS", secs.to_string())
        .current_dir(dir);
    let (cpu, _) = timed(cmd, "cu-bench")?;
    peer_row(
        "Copper",
        "calls within one thread of one process",
        dir,
        cpu,
        fifo,
    )
}

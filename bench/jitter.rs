//! Wake-up jitter of skybus's executor against cyclictest, the Linux real-time baseline, in one
//! run on the same CPUs: both release a thread per CPU every millisecond at SCHED_FIFO 80,
//! pinned, sleeping to an absolute time (`clock_nanosleep(TIMER_ABSTIME)`), and record how late
//! it woke. skybus's figure is its executor's own per-release jitter histogram (`start −
//! release`, the same numbers every report carries), from a trivial task; cyclictest's is its
//! µs histogram. Four configurations alternate in rounds so the host's weather falls on all of
//! them alike: skybus as a deployment runs it (`keep_awake`: a SCHED_IDLE spinner per CPU so
//! the vCPU never halts) and without it, and cyclictest as it runs by default (it holds
//! `/dev/cpu_dma_latency` at 0, keeping the CPUs out of deep idle) and with `--laptop` (without
//! that), and skybus with `keep_awake` and a 50 µs `spin_margin_us` (it wakes that much early
//! and spins to the release). Every configuration runs twice per round: on both CPUs of an idle
//! machine, and on CPU 0 alone while `stress-ng --cpu 1 --taskset 1` loads the other CPU at
//! normal priority. The ratios (skybus / cyclictest at p50, p99, p99.9 and max: plain against
//! `--laptop`, keep_awake and keep_awake + spin margin against cyclictest's default) come from
//! the same run. Both lock their memory.
//!
//! `cargo bench --bench jitter [-- --quick] [-- --json]` (cyclictest: `apt install rt-tests`;
//! the loaded rows need stress-ng: `apt install stress-ng`, else they are left out and the
//! output says so).

#[path = "common.rs"]
#[allow(dead_code)]
mod common;

use skybus::exec::{Executor, Release, Task, TaskFactory, TaskRun, Timeline};
use skybus::metrics::LatencyHistogram;
use skybus::time::monotonic_ns;
use std::process::Command;

struct Nothing;

impl Task for Nothing {
    fn step(&mut self, _: &Release) {}
}

fn all_cores() -> Vec<usize> {
    let n = std::thread::available_parallelism().map_or(1, |n| n.get());
    (0..n.min(2)).collect()
}

/// One round of the skybus executor: a do-nothing task per CPU of `cores` at 1 kHz for `secs`.
fn skybus_round(
    cores: &[usize],
    secs: f64,
    keep_awake: bool,
    spin_margin_ns: u64,
    into: &mut LatencyHistogram,
) -> Result<(), String> {
    let _awake = keep_awake.then(|| skybus::exec::rt::KeepAwake::start(cores));
    let tasks: Vec<(TaskRun, TaskFactory)> = cores
        .iter()
        .map(|&c| {
            let run = TaskRun {
                name: format!("jitter-{c}"),
                core: c,
                priority: 80,
                try_realtime: true,
                spin_margin_ns,
                ..TaskRun::unprivileged("jitter", 1_000_000)
            };
            let f: TaskFactory = Box::new(|| Ok(Box::new(Nothing) as Box<dyn Task>));
            (run, f)
        })
        .collect();
    // One thread per task: no task groups here.
    let exec = Executor::spawn(tasks.into_iter().map(|t| vec![t]).collect())?;
    exec.start(Timeline {
        epoch_ns: monotonic_ns() + 100_000_000,
        end_ns: (secs * 1e9) as u64,
    });
    for o in exec.join() {
        let o = o?;
        if !o.metrics.rt.fifo {
            return Err("SCHED_FIFO was refused: run as root (or with CAP_SYS_NICE)".into());
        }
        into.merge(&o.metrics.jitter);
    }
    Ok(())
}

/// One round of cyclictest with the same threads, period, priority and CPUs.
fn cyclictest_round(
    cores: &[usize],
    secs: f64,
    laptop: bool,
    into: &mut LatencyHistogram,
) -> Result<(), String> {
    let cpus = cores
        .iter()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(",");
    let out = Command::new("cyclictest")
        .args([
            &format!("-t{}", cores.len()),
            &format!("-a{cpus}"),
            "-p80",
            "-i1000",
            &format!("-D{}", secs.ceil() as u64),
            "-q",
            "-m",
            "-h10000",
        ])
        .args(laptop.then_some("--laptop"))
        .output()
        .map_err(|e| format!("cyclictest: {e} (apt install rt-tests)"))?;
    if !out.status.success() {
        return Err(format!(
            "cyclictest failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let mut overflows = 0u64;
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("# Histogram Overflows:") {
            overflows = rest
                .split_whitespace()
                .filter_map(|v| v.parse::<u64>().ok())
                .sum();
        }
        if line.starts_with('#') {
            continue;
        }
        let mut cells = line
            .split_whitespace()
            .filter_map(|v| v.parse::<u64>().ok());
        let Some(us) = cells.next() else { continue };
        let count: u64 = cells.sum();
        for _ in 0..count {
            into.record(us * 1000 + 500); // the middle of the µs bin
        }
    }
    for _ in 0..overflows {
        into.record(10_000_000); // beyond the 10 ms histogram: at least that
    }
    Ok(())
}

/// `stress-ng --cpu 1` pinned to CPU 1 for as long as it lives (None: not installed).
struct Load(std::process::Child);

impl Load {
    fn start() -> Option<Self> {
        Command::new("stress-ng")
            .args([
                "--cpu",
                "1",
                "--taskset",
                "1",
                "--timeout",
                "3600s",
                "--quiet",
            ])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .ok()
            .map(Load)
    }
}

impl Drop for Load {
    fn drop(&mut self) {
        // stress-ng's workers follow their parent's SIGTERM.
        unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
        let _ = self.0.wait();
    }
}

/// The configurations, in the order they alternate: (tool, mode).
const CONFIGS: [(&str, &str); 5] = [
    ("skybus", "keep_awake"),
    ("cyclictest", "cpu_dma_latency 0"),
    ("skybus", "plain"),
    ("cyclictest", "--laptop"),
    ("skybus", "keep_awake + spin_margin 50 µs"),
];
/// Each skybus mode and the cyclictest mode it is compared with (indices into CONFIGS).
const PAIRS: [(usize, usize); 3] = [(0, 1), (2, 3), (4, 1)];

fn round(cores: &[usize], secs: f64, h: &mut [LatencyHistogram]) -> Result<(), String> {
    skybus_round(cores, secs, true, 0, &mut h[0])?;
    cyclictest_round(cores, secs, false, &mut h[1])?;
    skybus_round(cores, secs, false, 0, &mut h[2])?;
    cyclictest_round(cores, secs, true, &mut h[3])?;
    skybus_round(cores, secs, true, 50_000, &mut h[4])
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let json = args.iter().any(|a| a == "--json");
    let (rounds, secs) = if quick { (1, 2.0) } else { (3, 10.0) };
    common::ensure_installed("cyclictest", "rt-tests", "jitter");
    let _ = skybus::exec::rt::lock_all();
    let loads: Vec<(&str, Vec<usize>)> = if all_cores().len() > 1 {
        vec![("idle", all_cores()), ("other CPU loaded", vec![0])]
    } else {
        vec![("idle", all_cores())]
    };
    let (h, measured, notes) = measure(&loads, rounds, secs);
    let (results, ratios) = summary(&loads, &h, &measured);
    let host = skybus::exec::host::HostFacts::probe();
    if json {
        println!(
            "{}",
            serde_json::json!({
                "bench": "jitter", "rounds": rounds, "seconds_per_round": secs, "host": host,
                "results": results, "ratios": ratios, "notes": notes,
            })
        );
        return;
    }
    print_table(&results, &ratios, rounds, secs);
    for n in &notes {
        println!("note: {n}");
    }
}

/// One histogram per load and configuration, the configurations alternating within each round;
/// which loads could be measured, and why not.
#[allow(clippy::type_complexity)]
fn measure(
    loads: &[(&str, Vec<usize>)],
    rounds: usize,
    secs: f64,
) -> (Vec<Vec<LatencyHistogram>>, Vec<bool>, Vec<String>) {
    let mut h: Vec<Vec<LatencyHistogram>> = loads
        .iter()
        .map(|_| {
            (0..CONFIGS.len())
                .map(|_| LatencyHistogram::new())
                .collect()
        })
        .collect();
    let mut notes = vec![];
    let mut measured = vec![true; loads.len()];
    for _ in 0..rounds {
        for (i, (load, cores)) in loads.iter().enumerate() {
            let _hog = if *load == "idle" {
                None
            } else {
                match Load::start() {
                    Some(l) => Some(l),
                    None => {
                        if measured[i] {
                            notes.push(
                                "no stress-ng (apt install stress-ng): no loaded rows".to_string(),
                            );
                        }
                        measured[i] = false;
                        continue;
                    }
                }
            };
            if let Err(e) = round(cores, secs, &mut h[i]) {
                eprintln!("jitter: {e}");
                std::process::exit(2);
            }
        }
    }
    (h, measured, notes)
}

/// Each measured row's percentiles, and skybus over cyclictest for every pair of `PAIRS`.
fn summary(
    loads: &[(&str, Vec<usize>)],
    h: &[Vec<LatencyHistogram>],
    measured: &[bool],
) -> (
    Vec<serde_json::Value>,
    serde_json::Map<String, serde_json::Value>,
) {
    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { f64::NAN };
    let mut results = vec![];
    let mut ratios = serde_json::Map::new();
    for (i, (load, cores)) in loads.iter().enumerate().filter(|(i, _)| measured[*i]) {
        let p: Vec<_> = h[i].iter().map(|x| x.summary_us()).collect();
        for ((tool, mode), x) in CONFIGS.iter().zip(&p) {
            results.push(serde_json::json!({
                "tool": tool, "mode": mode, "load": load, "cpus": cores,
                "p50_us": x.p50, "p99_us": x.p99, "p999_us": x.p999, "p9999_us": x.p9999,
                "max_us": x.max, "samples": x.count,
            }));
        }
        for (a, b) in PAIRS {
            ratios.insert(
                format!(
                    "skybus {} / cyclictest {}, {load}",
                    CONFIGS[a].1, CONFIGS[b].1
                ),
                serde_json::json!({
                    "p50": ratio(p[a].p50, p[b].p50),
                    "p99": ratio(p[a].p99, p[b].p99),
                    "p999": ratio(p[a].p999, p[b].p999),
                    "max": ratio(p[a].max, p[b].max),
                }),
            );
        }
    }
    (results, ratios)
}

/// The rows and ratios, for a terminal.
fn print_table(
    results: &[serde_json::Value],
    ratios: &serde_json::Map<String, serde_json::Value>,
    rounds: usize,
    secs: f64,
) {
    println!(
        "wake-up latency, 1 kHz, SCHED_FIFO 80, {rounds} round(s) of {secs} s per configuration, alternating"
    );
    println!(
        "{:<12} {:<32} {:<17} {:>8} {:>8} {:>9} {:>9} {:>8}",
        "tool", "mode", "load", "p50 µs", "p99 µs", "p99.9 µs", "max µs", "samples"
    );
    for r in results {
        println!(
            "{:<12} {:<32} {:<17} {:>8.1} {:>8.1} {:>9.1} {:>9.1} {:>8}",
            r["tool"].as_str().unwrap(),
            r["mode"].as_str().unwrap(),
            r["load"].as_str().unwrap(),
            r["p50_us"].as_f64().unwrap(),
            r["p99_us"].as_f64().unwrap(),
            r["p999_us"].as_f64().unwrap(),
            r["max_us"].as_f64().unwrap(),
            r["samples"]
        );
    }
    for (k, v) in ratios {
        println!(
            "{k:<70} {:>6.2} {:>6.2} {:>6.2} {:>6.2}",
            v["p50"].as_f64().unwrap(),
            v["p99"].as_f64().unwrap(),
            v["p999"].as_f64().unwrap(),
            v["max"].as_f64().unwrap()
        );
    }
}

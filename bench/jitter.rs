//! Wake-up jitter of skybus's executor against cyclictest, the Linux real-time baseline, in one
//! run on the same CPUs: both release a thread per CPU every millisecond at SCHED_FIFO 80,
//! pinned, sleeping to an absolute time (`clock_nanosleep(TIMER_ABSTIME)`), and record how late
//! it woke. skybus's figure is its executor's own per-release jitter histogram (`start −
//! release`, the same numbers every report carries), from a trivial task; cyclictest's is its
//! µs histogram. Four configurations alternate in rounds so the host's weather falls on all of
//! them alike: skybus as a deployment runs it (`keep_awake`: a SCHED_IDLE spinner per CPU so
//! the vCPU never halts) and without it, and cyclictest as it runs by default (it holds
//! `/dev/cpu_dma_latency` at 0, keeping the CPUs out of deep idle) and with `--laptop` (without
//! that). The ratios (skybus / cyclictest, each pair with and without its stay-awake measure) at
//! p50, p99, p99.9 and max come from the same run. Both lock their memory.
//!
//! `cargo bench --bench jitter [-- --quick] [-- --json]` (cyclictest: `apt install rt-tests`).

use skybus::exec::{Executor, Release, Task, TaskFactory, TaskRun, Timeline};
use skybus::metrics::LatencyHistogram;
use skybus::time::monotonic_ns;
use std::process::Command;

struct Nothing;

impl Task for Nothing {
    fn step(&mut self, _: &Release) {}
}

fn cores() -> Vec<usize> {
    let n = std::thread::available_parallelism().map_or(1, |n| n.get());
    (0..n.min(2)).collect()
}

/// One round of the skybus executor: a do-nothing task per CPU at 1 kHz for `secs`.
fn skybus_round(secs: f64, keep_awake: bool, into: &mut LatencyHistogram) -> Result<(), String> {
    let _awake = keep_awake.then(|| skybus::exec::rt::KeepAwake::start(&cores()));
    let tasks: Vec<(TaskRun, TaskFactory)> = cores()
        .into_iter()
        .map(|c| {
            let run = TaskRun {
                name: format!("jitter-{c}"),
                core: c,
                priority: 80,
                try_realtime: true,
                ..TaskRun::unprivileged("jitter", 1_000_000)
            };
            let f: TaskFactory = Box::new(|| Ok(Box::new(Nothing) as Box<dyn Task>));
            (run, f)
        })
        .collect();
    let exec = Executor::spawn(tasks)?;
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
fn cyclictest_round(secs: f64, laptop: bool, into: &mut LatencyHistogram) -> Result<(), String> {
    let cpus = cores()
        .iter()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(",");
    let out = Command::new("cyclictest")
        .args([
            &format!("-t{}", cores().len()),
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

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let json = args.iter().any(|a| a == "--json");
    let (rounds, secs) = if quick { (1, 4.0) } else { (3, 10.0) };
    let _ = skybus::exec::rt::lock_all();
    let names = [
        "skybus (keep_awake)",
        "skybus",
        "cyclictest",
        "cyclictest --laptop",
    ];
    let mut h: Vec<LatencyHistogram> = (0..4).map(|_| LatencyHistogram::new()).collect();
    for _ in 0..rounds {
        let r = skybus_round(secs, true, &mut h[0])
            .and_then(|()| cyclictest_round(secs, false, &mut h[2]))
            .and_then(|()| skybus_round(secs, false, &mut h[1]))
            .and_then(|()| cyclictest_round(secs, true, &mut h[3]));
        if let Err(e) = r {
            eprintln!("jitter: {e}");
            std::process::exit(2);
        }
    }
    let p: Vec<_> = h.iter().map(|x| x.summary_us()).collect();
    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { f64::NAN };
    let ratios = |a: usize, b: usize| {
        serde_json::json!({
            "p50": ratio(p[a].p50, p[b].p50),
            "p99": ratio(p[a].p99, p[b].p99),
            "p999": ratio(p[a].p999, p[b].p999),
            "max": ratio(p[a].max, p[b].max),
        })
    };
    let host = skybus::exec::host::HostFacts::probe();
    if json {
        println!(
            "{}",
            serde_json::json!({
                "bench": "jitter",
                "rounds": rounds,
                "seconds_per_round": secs,
                "cpus": cores(),
                "host": host,
                "latency_us": names.iter().zip(&p).map(|(n, x)| (n.to_string(), *x)).collect::<std::collections::BTreeMap<_, _>>(),
                "ratio_awake": ratios(0, 2),
                "ratio_plain": ratios(1, 3),
            })
        );
        return;
    }
    println!(
        "wake-up latency, 1 kHz, SCHED_FIFO 80, CPUs {:?}, {rounds} round(s) of {secs} s each, alternating",
        cores()
    );
    println!(
        "{:<22} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "", "p50 µs", "p99 µs", "p99.9 µs", "max µs", "samples"
    );
    for (name, x) in names.iter().zip(&p) {
        println!(
            "{name:<22} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9}",
            x.p50, x.p99, x.p999, x.max, x.count
        );
    }
    for (label, a, b) in [("ratio, staying awake", 0, 2), ("ratio, plain", 1, 3)] {
        println!(
            "{label:<22} {:>9.2} {:>9.2} {:>9.2} {:>9.2}",
            ratio(p[a].p50, p[b].p50),
            ratio(p[a].p99, p[b].p99),
            ratio(p[a].p999, p[b].p999),
            ratio(p[a].max, p[b].max)
        );
    }
}

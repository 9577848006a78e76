//! The default deployment end to end under load: `skybus run` (the real launcher, services,
//! shared memory and SCHED_FIFO threads) while `stress-ng` hogs both cores at normal priority
//! with CPU and memory workers, as a busy avionics box or a shared CI host would. Reports each
//! task's response-time percentiles and its own and platform misses (a miss is the platform's
//! only when the release would have met its deadline without the time the monitor saw its core
//! stalled), and every chain's measured end-to-end latency beside the interval `check` computes
//! from the timeline. Goals: zero own misses for the gyro filter, the roll autopilot and the deck
//! predictor; every chain's measured maximum inside its bound.
//!
//! `cargo bench --bench e2e [-- --quick] [-- --json] [-- --duration SECS] [-- --no-load]`
//! (10 min by default, `--quick` 20 s; stress-ng: `apt install stress-ng`).

#[path = "common.rs"]
#[allow(dead_code)]
mod common;

use std::process::{Command, Stdio};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let json = args.iter().any(|a| a == "--json");
    let quick = args.iter().any(|a| a == "--quick");
    let no_load = args.iter().any(|a| a == "--no-load");
    let duration: f64 = args
        .iter()
        .position(|a| a == "--duration")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(if quick { 20.0 } else { 600.0 });
    match bench(duration, !no_load) {
        Ok(out) => {
            if json {
                println!("{}", serde_json::to_string_pretty(&out).unwrap());
            } else {
                print_table(&out);
            }
        }
        Err(e) => {
            eprintln!("e2e: {e}");
            std::process::exit(1);
        }
    }
}

/// Kills the load when the bench ends, however it ends.
struct Load(Option<std::process::Child>);

impl Drop for Load {
    fn drop(&mut self) {
        if let Some(c) = &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn bench(duration: f64, load: bool) -> Result<serde_json::Value, String> {
    let load_cmd = ["--cpu", "2", "--vm", "1", "--vm-bytes", "512M"];
    let _load = if load {
        common::ensure_installed("stress-ng", "stress-ng", "e2e");
        let child = Command::new("stress-ng")
            .args(load_cmd)
            .args(["--timeout", &format!("{}s", duration as u64 + 60), "--quiet"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| {
                format!("cannot start stress-ng ({e}): install it (`apt install stress-ng`), or pass --no-load")
            })?;
        // Let the hogs spin up before the epoch.
        std::thread::sleep(std::time::Duration::from_secs(2));
        Load(Some(child))
    } else {
        Load(None)
    };
    let out_dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("bench-e2e");
    let _ = std::fs::remove_dir_all(&out_dir);
    let status = Command::new(env!("CARGO_BIN_EXE_skybus"))
        .args([
            "run",
            "--quiet",
            "--duration",
            &duration.to_string(),
            "--out",
        ])
        .arg(&out_dir)
        .stdout(Stdio::null())
        .status()
        .map_err(|e| format!("cannot start skybus: {e}"))?;
    if !status.success() {
        return Err(format!("skybus run failed: {status}"));
    }
    let text = std::fs::read_to_string(out_dir.join("report.json")).map_err(|e| e.to_string())?;
    let r: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;

    let (tasks, chains) = rows_of(&r)?;
    let hard = ["filter", "autopilot", "deck"];
    let own_free = tasks
        .iter()
        .filter(|t| hard.iter().any(|h| t["task"] == *h))
        .all(|t| t["own_misses"] == 0);
    let within = chains.iter().all(|c| c["within_bound"] == true);
    Ok(serde_json::json!({
        "duration_s": duration,
        "load": if load { format!("stress-ng {}", load_cmd.join(" ")) } else { "none".into() },
        "host": r["platform"]["host"],
        "platform": {
            "stall_count": r["platform"]["stall_count"],
            "max_stall_us": r["platform"]["max_stall_us"],
            "unrecorded_stalls": r["platform"]["unrecorded_stalls"],
            "steal_ms": r["platform"]["steal_ms"],
        },
        "realtime": r["realtime"],
        "tasks": tasks,
        "chains": chains,
        "goals": {
            "zero_own_misses_filter_autopilot_deck": own_free,
            "chains_within_bound": within,
        },
    }))
}

/// The run's task and chain rows, as the bench reports them.
#[allow(clippy::type_complexity)]
fn rows_of(
    r: &serde_json::Value,
) -> Result<(Vec<serde_json::Value>, Vec<serde_json::Value>), String> {
    let tasks: Vec<serde_json::Value> = r["tasks"]
        .as_array()
        .ok_or("report without tasks")?
        .iter()
        .map(|t| {
            serde_json::json!({
                "task": t["name"], "service": t["service"], "class": t["class"],
                "period_us": t["period_us"], "deadline_us": t["deadline_us"], "wcrt_us": t["wcrt_us"],
                "releases": t["releases"], "misses": t["misses"], "skipped": t["skipped"],
                "platform_misses": t["misses_in_stalls"], "own_misses": t["own_misses"],
                "unclassified_misses": t["misses_unclassified"],
                "p50_us": t["response_us"]["p50"], "p99_us": t["response_us"]["p99"],
                "p999_us": t["response_us"]["p999"], "p9999_us": t["response_us"]["p9999"],
                "max_us": t["response_us"]["max"],
            })
        })
        .collect();
    let chains: Vec<serde_json::Value> = r["chains"]
        .as_array()
        .ok_or("report without chains")?
        .iter()
        .map(|c| {
            let bound = c["analytical"]["bound_max_us"].as_f64();
            let max = c["e2e_us"]["max"].as_f64();
            serde_json::json!({
                "chain": c["name"],
                "p50_us": c["e2e_us"]["p50"], "p99_us": c["e2e_us"]["p99"],
                "p999_us": c["e2e_us"]["p999"], "max_us": max,
                "bound_min_us": c["analytical"]["bound_min_us"], "bound_max_us": bound,
                "within_bound": matches!((max, bound), (Some(m), Some(b)) if m <= b),
            })
        })
        .collect();
    Ok((tasks, chains))
}

fn f(v: &serde_json::Value) -> String {
    v.as_f64().map_or("—".into(), |x| format!("{x:.1}"))
}

fn print_table(o: &serde_json::Value) {
    let h = &o["host"];
    println!(
        "default deployment, {} s, load: {}; kernel {} (preemption {}{}), realtime {}; {} stalls, longest {} µs",
        o["duration_s"],
        o["load"].as_str().unwrap_or(""),
        h["kernel"].as_str().unwrap_or("?"),
        h["preemption"].as_str().unwrap_or("?"),
        if h["preempt_dynamic"] == true { ", PREEMPT_DYNAMIC" } else { "" },
        o["realtime"],
        o["platform"]["stall_count"],
        f(&o["platform"]["max_stall_us"]),
    );
    println!(
        "{:<12} {:>9} {:>9} {:>8} {:>8} {:>9} {:>9} {:>9} {:>9}  misses own/platform (skipped)",
        "task", "deadline", "wcrt", "p50", "p99", "p99.9", "p99.99", "max", "releases"
    );
    for t in o["tasks"].as_array().unwrap() {
        println!(
            "{:<12} {:>9} {:>9} {:>8} {:>8} {:>9} {:>9} {:>9} {:>9}  {}/{} ({})",
            t["task"].as_str().unwrap_or(""),
            f(&t["deadline_us"]),
            f(&t["wcrt_us"]),
            f(&t["p50_us"]),
            f(&t["p99_us"]),
            f(&t["p999_us"]),
            f(&t["p9999_us"]),
            f(&t["max_us"]),
            t["releases"],
            t["own_misses"],
            t["platform_misses"],
            t["skipped"],
        );
    }
    for c in o["chains"].as_array().unwrap() {
        println!(
            "chain {}: p50 {} µs, p99 {} µs, p99.9 {} µs, max {} µs; bound {}–{} µs: {}",
            c["chain"].as_str().unwrap_or(""),
            f(&c["p50_us"]),
            f(&c["p99_us"]),
            f(&c["p999_us"]),
            f(&c["max_us"]),
            f(&c["bound_min_us"]),
            f(&c["bound_max_us"]),
            if c["within_bound"] == true {
                "within"
            } else {
                "OUTSIDE"
            },
        );
    }
    println!(
        "goals: zero own misses (filter, autopilot, deck) {}; every chain within its bound {}",
        o["goals"]["zero_own_misses_filter_autopilot_deck"], o["goals"]["chains_within_bound"]
    );
}

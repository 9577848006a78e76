//! Lockstep speed: simulated seconds per wall-clock second of `skybus run --lockstep` on the
//! embedded default deployment (every task of the eleven services in one thread on the real
//! bus, every `[record]` topic written to CSV and MCAP by the recorder's writer thread, the
//! identifier's batch analysis included), for a short and a long run, each repeated. The
//! wall-clock time is the whole command's: process start, domain, ports, the run, the plots,
//! the report, the clean-up. Reports the speed's percentiles over the repetitions and, for
//! scale, the same runs with recording only the surface command (what the recording costs).
//!
//! `cargo bench --bench lockstep [-- --quick] [-- --json]` (`--quick`: 3 repetitions of 20 s).

use std::process::Command;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let json = args.iter().any(|a| a == "--json");
    let quick = args.iter().any(|a| a == "--quick");
    let (durations, reps): (&[f64], usize) = if quick {
        (&[20.0], 3)
    } else {
        (&[20.0, 120.0], 10)
    };
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("bench-lockstep");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let full = skybus_flight::DEFAULT_DEPLOYMENT.replace(
        "file = \"aircraft/heavy-transport.toml\"",
        "file = \"embedded:heavy-transport\"",
    );
    let start = full
        .find("topics = [\"aircraft.state\"")
        .expect("the default [record] line");
    let end = start + full[start..].find('\n').unwrap();
    let lean = format!(
        "{}topics = [\"surface.cmd\"]{}",
        &full[..start],
        &full[end..]
    );
    let mut results = vec![];
    for (record, text) in [("all topics", &full), ("surface.cmd only", &lean)] {
        let cfg = dir.join(format!("{}.toml", record.replace(' ', "-")));
        std::fs::write(&cfg, text).unwrap();
        for &d in durations {
            let mut speeds = vec![];
            for _ in 0..reps {
                let t = Instant::now();
                let out = Command::new(env!("CARGO_BIN_EXE_skybus"))
                    .args(["run", "--lockstep", "--quiet", "--duration", &d.to_string()])
                    .arg("--out")
                    .arg(dir.join("run"))
                    .arg(&cfg)
                    .output()
                    .expect("run skybus");
                let wall = t.elapsed().as_secs_f64();
                if !out.status.success() {
                    eprintln!("lockstep: {}", String::from_utf8_lossy(&out.stderr));
                    std::process::exit(1);
                }
                speeds.push(d / wall);
            }
            speeds.sort_by(f64::total_cmp);
            let pct = |p: f64| speeds[((speeds.len() - 1) as f64 * p).round() as usize];
            results.push(serde_json::json!({
                "record": record, "simulated_s": d, "runs": reps,
                "speed_min": speeds[0], "speed_p50": pct(0.5), "speed_max": speeds[speeds.len() - 1],
                "wall_s_p50": d / pct(0.5),
            }));
        }
    }
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({ "results": results })).unwrap()
        );
    } else {
        println!(
            "{:<18} {:>11} {:>5} {:>10} {:>10} {:>10} {:>10}",
            "recording", "simulated s", "runs", "wall p50 s", "× min", "× p50", "× max"
        );
        for r in &results {
            println!(
                "{:<18} {:>11.0} {:>5} {:>10.3} {:>10.1} {:>10.1} {:>10.1}",
                r["record"].as_str().unwrap(),
                r["simulated_s"].as_f64().unwrap(),
                r["runs"],
                r["wall_s_p50"].as_f64().unwrap(),
                r["speed_min"].as_f64().unwrap(),
                r["speed_p50"].as_f64().unwrap(),
                r["speed_max"].as_f64().unwrap()
            );
        }
    }
}

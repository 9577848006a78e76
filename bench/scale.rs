//! How skybus grows with the number of services: 2, 8, 32 and 64 processes of a synthetic
//! pass-through kind (`examples/relay`, written on the public component API like any user's
//! service: a source and a chain of relays, 64-byte tokens, 100 Hz, alternating over two cores),
//! each run for real by `skybus run`. For each size: the launcher's start-up time to the epoch
//! (spawning, READY, connecting; the deployment's `start_delay_ms` included), each service's
//! resident memory (VmRSS, sampled mid-run), the shared memory per service (`/dev/shm` files of
//! the run's domain: bytes allocated, and apparent size), and the per-release cost of a relay
//! (execution time p50/p99: one read and one publish) as topics and peers grow. Writes
//! `target/bench-scale/scale.svg`.
//!
//! `cargo bench --bench scale [-- --quick] [-- --json]` (`--quick`: 2 and 8 services, 3 s each).

#[path = "common.rs"]
mod common;

use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let json = args.iter().any(|a| a == "--json");
    let quick = args.iter().any(|a| a == "--quick");
    let (sizes, secs): (&[usize], f64) = if quick {
        (&[2, 8], 3.0)
    } else {
        (&[2, 8, 32, 64], 10.0)
    };
    let out = match bench(sizes, secs) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("scale: {e}");
            std::process::exit(1);
        }
    };
    let svg = Path::new(env!("CARGO_TARGET_TMPDIR")).join("../bench-scale/scale.svg");
    if let Err(e) = plot(&svg, &out) {
        eprintln!("scale: no plot: {e}");
    }
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({ "results": out })).unwrap()
        );
    } else {
        println!(
            "{:>8} {:>11} {:>13} {:>13} {:>15} {:>10} {:>10} {:>10}",
            "services",
            "startup ms",
            "RSS KiB/svc",
            "shm KiB/svc",
            "shm appar./svc",
            "exec p50",
            "exec p99",
            "own miss"
        );
        for r in &out {
            println!(
                "{:>8} {:>11.1} {:>13.0} {:>13.0} {:>15.0} {:>10.2} {:>10.2} {:>10}",
                r.services,
                r.startup_ms,
                r.rss_kib_per_service,
                r.shm_kib_per_service,
                r.shm_apparent_kib_per_service,
                r.exec_p50_us,
                r.exec_p99_us,
                r.own_misses
            );
        }
        println!("plot: {}", svg.display());
    }
}

#[derive(serde::Serialize)]
struct Row {
    services: usize,
    startup_ms: f64,
    rss_kib_per_service: f64,
    shm_kib_per_service: f64,
    shm_apparent_kib_per_service: f64,
    /// A relay's execution time per release, µs (the source excluded).
    exec_p50_us: f64,
    exec_p99_us: f64,
    own_misses: u64,
    /// The last relay saw tokens that had taken every hop.
    tokens_reached_the_end: bool,
}

fn build_relay() -> Result<PathBuf, String> {
    common::workspace_binary("relay", "relay")
}

/// A deployment of `n` services: a source and `n − 1` relays in a chain.
fn deployment(n: usize, secs: f64, relay: &Path) -> String {
    let mut s = format!(
        "name = \"scale-{n}\"\ncores = [0, 1]\nduration_s = {secs}\nseed = 1\nbase_tick_us = 100\n\
         [exec]\nrealtime = \"auto\"\nkeep_awake = false\nstart_delay_ms = 200\n"
    );
    for i in 0..n {
        let (kind, inputs) = if i == 0 {
            ("relay-source", String::new())
        } else {
            ("relay", format!("inputs = {{ in = \"t{}\" }}\n", i - 1))
        };
        s += &format!(
            "[[service]]\nname = \"s{i}\"\nbinary = \"{}\"\n[[service.task]]\nname = \"r{i}\"\nkind = \"{kind}\"\n\
             period_us = 10000\nwcet_us = 40\ncore = {}\n{inputs}outputs = {{ out = \"t{i}\" }}\n",
            relay.display(),
            i % 2
        );
    }
    s
}

/// VmRSS of `pid`, KiB.
fn rss_kib(pid: u32) -> Option<f64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = text.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// (allocated, apparent) bytes of the run's files in /dev/shm (and its subdirectories).
fn shm_bytes(head: &str) -> (u64, u64) {
    fn walk(d: &Path, head: &str, acc: &mut (u64, u64), inside: bool) {
        let Ok(rd) = std::fs::read_dir(d) else { return };
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            let mine = inside || name.starts_with(head);
            let Ok(m) = e.metadata() else { continue };
            if m.is_dir() {
                walk(&e.path(), head, acc, mine);
            } else if mine {
                use std::os::unix::fs::MetadataExt;
                acc.0 += m.blocks() * 512;
                acc.1 += m.len();
            }
        }
    }
    let mut acc = (0, 0);
    walk(Path::new("/dev/shm"), head, &mut acc, false);
    acc
}

fn bench(sizes: &[usize], secs: f64) -> Result<Vec<Row>, String> {
    let relay = build_relay()?;
    let base = Path::new(env!("CARGO_TARGET_TMPDIR")).join("../bench-scale");
    let mut rows = Vec::new();
    for &n in sizes {
        let dir = base.join(format!("n{n}"));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
        let cfg = dir.join("scale.toml");
        std::fs::write(&cfg, deployment(n, secs, &relay)).map_err(|e| e.to_string())?;
        let out = dir.join("out");
        let t0 = skybus::time::monotonic_ns();
        let child = Command::new(env!("CARGO_BIN_EXE_skybus"))
            .args(["run", "--quiet", "--out"])
            .arg(&out)
            .arg(&cfg)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot start skybus: {e}"))?;
        let head = format!("skybus{}x", child.id());
        // Mid-run: every service's resident memory and the run's shared memory.
        std::thread::sleep(std::time::Duration::from_secs_f64(1.0 + secs / 2.0));
        let pids: Vec<u32> = (0..n)
            .filter_map(|i| std::fs::read_to_string(out.join("pids").join(format!("s{i}.0"))).ok())
            .filter_map(|s| s.trim().parse().ok())
            .collect();
        let rss: Vec<f64> = pids.iter().filter_map(|&p| rss_kib(p)).collect();
        let (shm, apparent) = shm_bytes(&head);
        let result = child.wait_with_output().map_err(|e| e.to_string())?;
        if !result.status.success() {
            return Err(format!(
                "{n} services: {}",
                String::from_utf8_lossy(&result.stderr)
            ));
        }
        if rss.len() != n {
            return Err(format!(
                "{n} services: found {} running service processes",
                rss.len()
            ));
        }
        let text = std::fs::read_to_string(out.join("report.json")).map_err(|e| e.to_string())?;
        let r: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
        let epoch = r["platform"]["epoch_ns"]
            .as_u64()
            .ok_or("report without an epoch")?;
        let tasks = r["tasks"].as_array().ok_or("report without tasks")?;
        let relays: Vec<_> = tasks.iter().filter(|t| t["name"] != "r0").collect();
        let pct = |p: &str| {
            let v: Vec<f64> = relays
                .iter()
                .filter_map(|t| t["exec_us"][p].as_f64())
                .collect();
            v.iter().sum::<f64>() / v.len().max(1) as f64
        };
        let last = topic_published(&r, &format!("t{}", n - 1));
        rows.push(Row {
            services: n,
            startup_ms: epoch.saturating_sub(t0) as f64 * 1e-6,
            rss_kib_per_service: rss.iter().sum::<f64>() / n as f64,
            shm_kib_per_service: shm as f64 / 1024.0 / n as f64,
            shm_apparent_kib_per_service: apparent as f64 / 1024.0 / n as f64,
            exec_p50_us: pct("p50"),
            exec_p99_us: pct("p99"),
            own_misses: tasks.iter().filter_map(|t| t["own_misses"].as_u64()).sum(),
            tokens_reached_the_end: last > 0,
        });
    }
    Ok(rows)
}

fn topic_published(r: &serde_json::Value, name: &str) -> u64 {
    r["topics"]
        .as_array()
        .and_then(|ts| ts.iter().find(|t| t["name"] == name))
        .and_then(|t| t["published"].as_u64())
        .unwrap_or(0)
}

fn plot(path: &Path, rows: &[Row]) -> Result<(), Box<dyn std::error::Error>> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d)?;
    }
    let root = SVGBackend::new(path, (900, 420)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(450);
    let n_max = rows.iter().map(|r| r.services).max().unwrap_or(2) as f64;
    let mem_max = rows
        .iter()
        .map(|r| r.rss_kib_per_service.max(r.shm_apparent_kib_per_service))
        .fold(1.0, f64::max)
        * 1.1;
    let mut c = ChartBuilder::on(&left)
        .caption("memory per service (KiB)", ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(0f64..n_max * 1.05, 0f64..mem_max)?;
    c.configure_mesh().x_desc("services").draw()?;
    for (label, color, f) in [
        (
            "resident (VmRSS)",
            BLUE,
            (|r: &Row| r.rss_kib_per_service) as fn(&Row) -> f64,
        ),
        ("shared, allocated", RED, |r: &Row| r.shm_kib_per_service),
        ("shared, apparent", GREEN, |r: &Row| {
            r.shm_apparent_kib_per_service
        }),
    ] {
        c.draw_series(LineSeries::new(
            rows.iter().map(|r| (r.services as f64, f(r))),
            color,
        ))?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], color));
    }
    c.configure_series_labels().border_style(BLACK).draw()?;
    let t_max = rows.iter().map(|r| r.startup_ms).fold(1.0, f64::max) * 1.1;
    let mut c = ChartBuilder::on(&right)
        .caption("launcher start-up to the epoch (ms)", ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(0f64..n_max * 1.05, 0f64..t_max)?;
    c.configure_mesh().x_desc("services").draw()?;
    c.draw_series(LineSeries::new(
        rows.iter().map(|r| (r.services as f64, r.startup_ms)),
        BLUE,
    ))?;
    root.present()?;
    Ok(())
}

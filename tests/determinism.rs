//! The same deployment run twice as processes with the same seed, and once in lockstep on a
//! virtual clock, produces bit-identical streams: logical-time (LET) semantics, not luck of
//! timing. A deadline miss is the only thing allowed to break this, so each comparison stops at
//! the first miss, skip or late start any run counted.
//!
//! The verdict must not depend on the host's weather. The deployment whose coverage is required
//! (`config/determinism.toml`) has LETs of 50 and 100 ms, so a platform stall of tens of
//! milliseconds changes when tasks run but not what they read; only a stall longer than a LET
//! can cut the comparison short, and a pair is retried when that happens. The default
//! deployment's 1 kHz loop is compared too, up to its first miss, however early that comes.

use crate::common::*;
use std::path::Path;

const TOPICS: [&str; 4] = ["surface.cmd", "gyro.filtered", "aircraft.state", "imu.gyro"];

/// Compares every topic's rows valid before `cutoff_ns` across the runs; returns the fewest rows
/// compared on any topic.
fn compare(runs: &[&Path], lockstep: &Path, cutoff_ns: u64) -> usize {
    let mut fewest = usize::MAX;
    for topic in TOPICS {
        let rows = |d: &Path| -> Vec<_> {
            record(d, topic)
                .into_iter()
                .filter(|r| r.0 < cutoff_ns)
                .collect()
        };
        let want = rows(lockstep);
        for d in runs {
            let got = rows(d);
            assert_eq!(
                got.len(),
                want.len(),
                "{topic}: {} has {} samples before {cutoff_ns} ns, lockstep {}",
                d.display(),
                got.len(),
                want.len()
            );
            for (x, y) in got.iter().zip(&want) {
                assert_eq!(
                    x,
                    y,
                    "{topic}: {} and lockstep differ at logical {} ns",
                    d.display(),
                    x.0
                );
            }
        }
        fewest = fewest.min(want.len());
    }
    fewest
}

#[test]
fn long_let_runs_fly_the_lockstep_streams_bit_for_bit_through_platform_stalls() {
    let cfg = concat!(env!("CARGO_MANIFEST_DIR"), "/config/determinism.toml");
    let lockstep = scratch("det-long-lockstep");
    {
        // Not real time: flown beside other tests.
        let _turn = shared();
        run_ok(
            skybus()
                .args(["run", "--lockstep", "--out"])
                .arg(&lockstep)
                .arg(cfg),
        );
    }
    let _turn = exclusive();
    let a = scratch("det-long-a");
    let b = scratch("det-long-b");
    // Only a stall longer than 50 ms can cause a miss here; retry a pair that met one early.
    let mut cutoff = 0;
    let mut stalls = Vec::new();
    for attempt in 1..=3 {
        for d in [&a, &b] {
            run_ok(skybus().args(["run", "--quiet", "--out"]).arg(d).arg(cfg));
            stalls.push(report(d)["platform"]["max_stall_us"].clone());
        }
        cutoff = first_miss_ns(&a).min(first_miss_ns(&b));
        if cutoff >= 4_000_000_000 {
            break;
        }
        eprintln!("note: attempt {attempt}: a miss at {cutoff} ns (a stall over 50 ms); again");
    }
    assert!(
        cutoff >= 4_000_000_000,
        "three pairs never had 4 s without a miss: {}",
        report(&a)["platform"]
    );
    let n = compare(&[&a, &b], &lockstep, cutoff);
    assert!(n >= 60, "only {n} samples compared");
    eprintln!(
        "note: {n}+ samples per topic identical; longest platform stalls per run (µs): {stalls:?}"
    );
}

#[test]
fn the_1khz_default_loop_matches_lockstep_up_to_its_first_miss() {
    let lockstep = scratch("det-fast-lockstep");
    {
        let _turn = shared();
        run_ok(
            skybus()
                .args(["run", "--lockstep", "--duration", "4", "--out"])
                .arg(&lockstep),
        );
    }
    let _turn = exclusive();
    let a = scratch("det-fast-a");
    let b = scratch("det-fast-b");
    for d in [&a, &b] {
        run_ok(
            skybus()
                .args(["run", "--quiet", "--duration", "4", "--out"])
                .arg(d),
        );
    }
    let cutoff = first_miss_ns(&a).min(first_miss_ns(&b));
    // However early the first miss came (a 1 ms LET does not outlast a stall), every sample valid
    // before it must agree.
    let n = compare(&[&a, &b], &lockstep, cutoff);
    eprintln!("note: compared {n}+ samples per topic, up to {cutoff} ns");
}

/// `config/determinism.toml` with plant, IMU and gyro filter as one service whose tasks are a
/// task group on CPU 1, phase-aligned (offsets 0, 15 and 30 ms, LETs 15, 15 and 20 ms), so that
/// the IMU and the filter are each stepped right after their producer, before their own release.
fn grouped_determinism() -> String {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/determinism.toml"
    ))
    .unwrap();
    let (a, b) = (
        text.find("[[service]]\nname = \"aircraft\"").unwrap(),
        text.find("[[service]]\nname = \"roll-autopilot\"").unwrap(),
    );
    let task = |name: &str, kind: &str, offset: u32, let_ms: u32, wiring: &str| {
        format!(
            "[[service.task]]\nname = \"{name}\"\nkind = \"{kind}\"\nperiod_us = 50000\n\
             offset_us = {}\ndeadline_us = {}\nwcet_us = 200\ncore = 1\ngroup = \"loop\"\n{wiring}\n",
            offset * 1000,
            let_ms * 1000
        )
    };
    let grouped = String::from("[[service]]\nname = \"fast-loop\"\nrestart = \"on-failure\"\n")
        + &task(
            "plant",
            "aircraft",
            0,
            15,
            "inputs = { surfaces = \"surface.cmd\" }\noutputs = { state = \"aircraft.state\" }",
        )
        + &task(
            "gyro",
            "imu",
            15,
            15,
            "inputs = { truth = \"aircraft.state\" }\noutputs = { gyro = \"imu.gyro\" }",
        )
        + &task(
            "filter",
            "gyro-filter",
            30,
            20,
            "inputs = { raw = \"imu.gyro\" }\noutputs = { filtered = \"gyro.filtered\" }",
        );
    // Written elsewhere: its aircraft file is found beside the original.
    format!("{}{grouped}\n{}", &text[..a], &text[b..]).replace(
        "file = \"aircraft/",
        concat!("file = \"", env!("CARGO_MANIFEST_DIR"), "/config/aircraft/"),
    )
}

/// A task group keeps LET: its members, stepped on one thread each before their own release,
/// fly the lockstep streams bit for bit up to a run's first miss (only a stall longer than a
/// 15 ms LET makes one, and a run that met one early is flown again).
#[test]
fn a_task_group_flies_the_lockstep_streams_bit_for_bit() {
    let dir = scratch("det-group");
    let cfg = write_deployment(&dir, "grouped.toml", &grouped_determinism());
    let lockstep = dir.join("lockstep");
    {
        let _turn = shared();
        run_ok(
            skybus()
                .args(["run", "--lockstep", "--duration", "5", "--out"])
                .arg(&lockstep)
                .arg(&cfg),
        );
    }
    let _turn = exclusive();
    let real = dir.join("real");
    let mut cutoff = 0;
    for attempt in 1..=3 {
        run_ok(
            skybus()
                .args(["run", "--quiet", "--duration", "5", "--out"])
                .arg(&real)
                .arg(&cfg),
        );
        cutoff = first_miss_ns(&real);
        if cutoff >= 3_000_000_000 {
            break;
        }
        eprintln!("note: attempt {attempt}: a miss at {cutoff} ns (a stall over 15 ms); again");
    }
    assert!(
        cutoff >= 3_000_000_000,
        "three runs never had 3 s without a miss"
    );
    let r = report(&real);
    let tasks = r["tasks"].as_array().unwrap();
    let threads: Vec<_> = tasks
        .iter()
        .filter(|t| t["group"] == "fast-loop/loop")
        .map(|t| t["threads"][0].clone())
        .collect();
    assert_eq!(threads.len(), 3, "{r}");
    assert!(threads.iter().all(|t| *t == threads[0]), "{threads:?}");
    // The IMU and the filter ended before their own releases (a response of 0) in most rounds:
    // they were stepped right after their producers, 15 and 30 ms early.
    for name in ["gyro", "filter"] {
        let t = tasks.iter().find(|t| t["name"] == name).unwrap();
        assert!(t["response_us"]["p50"].as_f64().unwrap() < 1.0, "{t}");
    }
    let n = compare(&[&real], &lockstep, cutoff);
    assert!(n >= 40, "only {n} samples compared");
}

#[test]
fn a_different_seed_changes_the_sensor_stream() {
    let _turn = shared();
    // The comparisons above would pass trivially if the noise ignored the seed; check it does not.
    use skybus_flight::sim::gyro::{GyroNoise, GyroNoiseParams};
    let p = GyroNoiseParams {
        white_sigma: 0.008,
        flicker_sigma: 0.001,
        bias: 0.0,
        sample_rate_hz: 1000.0,
    };
    let mut x = GyroNoise::new(p, 42).unwrap();
    let mut y = GyroNoise::new(p, 43).unwrap();
    assert!((0..10).any(|_| x.sample() != y.sample()));
}

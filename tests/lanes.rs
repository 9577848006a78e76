//! Dual-lane command/monitor (config/dual-lane.toml, config/triple-lane.toml): killing either
//! lane at any time leaves the flown stream bit-identical to the fault-free (lockstep) flight,
//! the restarted lane takes its sibling's state and rejoins; with three lanes a corrupted lane is
//! isolated within one release and the flight is unaffected; with two the same fault disengages
//! the pair within one release (fail-passive).

use crate::common::*;
use std::path::{Path, PathBuf};

fn config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config")
        .join(name)
}

/// What the plant flew: every aircraft state (logical time, flags, payload), bit for bit.
fn flown(dir: &Path) -> Vec<(u64, u32, Vec<String>)> {
    record(dir, "aircraft.state")
}

fn lockstep(name: &str) -> Vec<(u64, u32, Vec<String>)> {
    let dir = scratch(&format!("lanes-lockstep-{name}"));
    run_ok(
        skybus()
            .args(["run", "--lockstep", "--out"])
            .arg(&dir)
            .arg(config(name)),
    );
    flown(&dir)
}

/// Runs `name` with one injected fault; the run must complete, lose no accepted sample from
/// its recording, and leave nothing in shared memory.
fn run_with(name: &str, tag: &str, fault: &str, sets: &[String]) -> (PathBuf, serde_json::Value) {
    let dir = scratch(&format!("lanes-{tag}"));
    let mut cmd = skybus();
    cmd.args(["run", "--quiet", "--out"])
        .arg(&dir)
        .arg(config(name))
        .args(["--inject", fault]);
    for s in sets {
        cmd.arg("--set").arg(s);
    }
    let out = cmd
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = out.id();
    let out = out.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{fault}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r = report(&dir);
    for rec in r["recording"]["topics"].as_array().unwrap() {
        assert_eq!(rec["lost"], 0, "{fault}: {rec}");
    }
    assert!(
        leftovers_of(pid).is_empty(),
        "{fault}: left {:?}",
        leftovers_of(pid)
    );
    (dir, r)
}

/// Logical time (ns) of the first miss or skip of any task but those of `killed` (a restarted
/// lane starts late by design, and the plant flies its sibling meanwhile); `u64::MAX` if none.
fn first_miss_but_of(r: &serde_json::Value, killed: &str) -> u64 {
    r["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["service"] != killed)
        .filter(|t| t["misses"].as_u64().unwrap() + t["skipped"].as_u64().unwrap() > 0)
        .filter_map(|t| t["first_miss_s"].as_f64())
        .map(|s| (s * 1e9).round() as u64)
        .min()
        .unwrap_or(u64::MAX)
}

fn lanes(r: &serde_json::Value) -> serde_json::Value {
    task(r, "plant")["counters"].clone()
}

/// The two streams agree on every sample valid before `cutoff_ns` (a run's first deadline miss:
/// the one thing allowed to change what was flown).
fn assert_same(
    reference: &[(u64, u32, Vec<String>)],
    got: &[(u64, u32, Vec<String>)],
    cutoff_ns: u64,
    what: &str,
) {
    let upto = |s: &[(u64, u32, Vec<String>)]| -> Vec<(u64, u32, Vec<String>)> {
        s.iter().filter(|x| x.0 < cutoff_ns).cloned().collect()
    };
    let (reference, got) = (upto(reference), upto(got));
    assert_eq!(reference.len(), got.len(), "{what}: sample count");
    if let Some(i) = (0..got.len()).find(|&i| reference[i] != got[i]) {
        panic!(
            "{what}: the flown stream differs from the fault-free one at logical {} s",
            got[i].0 as f64 * 1e-9
        );
    }
}

#[test]
fn killing_either_lane_leaves_the_flown_stream_bit_identical() {
    // The reference is not real time: it is flown beside other tests, the kills alone.
    let reference = {
        let _turn = shared();
        lockstep("dual-lane.toml")
    };
    let _turn = exclusive();
    for (lane, at) in [("a", "3"), ("b", "2.45")] {
        let service = format!("roll-autopilot-{lane}");
        let kill_s: f64 = at.parse().unwrap();
        // A deadline miss is the one thing allowed to change what was flown, so the stream is
        // compared up to the run's first miss. A platform stall longer than a 50 ms LET before
        // the kill leaves nothing to prove; such a run is flown again (at most three times).
        let mut attempt = 0;
        let (dir, r, cutoff) = loop {
            attempt += 1;
            // Restarted at once, a lane is back before its 100 ms release goes stale (the stream
            // stays the same, nothing to isolate); kept down 300 ms, it is isolated and rejoins.
            let (dir, r) = run_with(
                "dual-lane.toml",
                &format!("kill-{lane}-{attempt}"),
                &format!("kill:{service}@{at}"),
                &[format!("service.{service}.backoff_ms=300")],
            );
            let cutoff = first_miss_but_of(&r, &service);
            if cutoff == u64::MAX || cutoff as f64 * 1e-9 > kill_s + 1.0 || attempt == 3 {
                break (dir, r, cutoff);
            }
            eprintln!(
                "note: first miss at {:.3} s, before the kill's effect could be compared; flying again",
                cutoff as f64 * 1e-9
            );
        };
        assert!(
            cutoff == u64::MAX || cutoff as f64 * 1e-9 > kill_s + 1.0,
            "three runs in a row missed a deadline before {} s: the host is too loaded to test lanes",
            kill_s + 1.0
        );
        if cutoff != u64::MAX {
            eprintln!(
                "note: first deadline miss at {:.3} s; the stream is compared up to it",
                cutoff as f64 * 1e-9
            );
        }
        assert_same(
            &reference,
            &flown(&dir),
            cutoff,
            &format!("lane {lane} killed at {at} s"),
        );
        let svc = crate::common::service(&r, &service);
        assert_eq!(svc["restarts"], 1, "{svc}");
        // The restarted lane took its sibling's state at the release before its first, was
        // compared again, agreed and rejoined.
        let t = task(&r, &format!("autopilot-{lane}"));
        let resumed = t["resumed_from_s"][0].as_f64().unwrap();
        assert!(resumed > at.parse::<f64>().unwrap() - 0.1, "{t}");
        let c = lanes(&r);
        assert_eq!(c["lanes.disagreements"], 0, "{c}");
        assert_eq!(c["lanes.isolations"], 1, "{c}");
        assert_eq!(c["lanes.disengaged"], 0, "{c}");
        assert_eq!(
            c["lanes.rejoins"], 1,
            "lane {lane} did not rejoin after its restart: {c}\n{t}"
        );
        // It took its sibling's state until its own was found equal, then stayed in step.
        let resync = &t["lane_resyncs"][0];
        assert!(resync["restores"].as_u64().unwrap() >= 1, "{t}");
        let in_step = resync["in_step_from_s"]
            .as_f64()
            .unwrap_or_else(|| panic!("never in step: {t}"));
        assert!(in_step > at.parse::<f64>().unwrap() && in_step < 8.0, "{t}");
    }
}

#[test]
fn three_lanes_isolate_a_corrupted_lane_and_two_disengage() {
    let (three, two) = {
        let _turn = shared();
        (lockstep("triple-lane.toml"), lockstep("dual-lane.toml"))
    };
    let _turn = exclusive();
    // Three lanes: the corrupted one is isolated at the first release that sees its value.
    let (dir, r) = run_with(
        "triple-lane.toml",
        "corrupt-3",
        "corrupt:surface.cmd.c@2",
        &[],
    );
    let c = lanes(&r);
    assert_eq!(c["lanes.isolations"], 1, "{c}");
    assert_eq!(c["lanes.disengaged"], 0, "{c}");
    assert_eq!(c["lanes.first_disagreement_ns"], 2_000_000_000u64, "{c}");
    assert_eq!(c["lanes.flown_c"], 0, "{c}");
    assert_same(
        &three,
        &flown(&dir),
        first_miss_ns(&dir),
        "three lanes, lane c corrupted at 2 s",
    );
    let note = task(&r, "plant")["notes"][0].as_str().unwrap().to_string();
    assert!(
        note.contains("surface.cmd.c") && note.contains("aileron_rad") && note.contains("isolated"),
        "{note}"
    );

    // Two lanes: the same fault disengages the pair at the same release; the surfaces hold.
    let (dir, r) = run_with(
        "dual-lane.toml",
        "corrupt-2",
        "corrupt:surface.cmd.b@2",
        &[],
    );
    let c = lanes(&r);
    assert_eq!(c["lanes.disengaged"], 1, "{c}");
    assert_eq!(c["lanes.disengaged_at_ns"], 2_000_000_000u64, "{c}");
    let note = task(&r, "plant")["notes"][0].as_str().unwrap().to_string();
    assert!(
        note.contains("surface.cmd.b") && note.contains("disengaged at 2.000000 s"),
        "{note}"
    );
    let got = flown(&dir);
    let before: Vec<_> = got
        .iter()
        .filter(|s| s.0 <= 2_000_000_000)
        .cloned()
        .collect();
    assert_same(
        &two.iter()
            .filter(|s| s.0 <= 2_000_000_000)
            .cloned()
            .collect::<Vec<_>>(),
        &before,
        first_miss_ns(&dir),
        "two lanes, before the fault",
    );
    assert!(
        task(&r, "plant")["stale_releases"].as_u64().unwrap() > 100,
        "the plant held"
    );
}

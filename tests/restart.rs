//! A service killed with SIGKILL mid-run is restarted; its consumer detects the stale input
//! within two of its periods, holds its last safe output, and the run completes cleanly.

use crate::common::*;
use std::time::Duration;

#[test]
fn killed_filter_is_restarted_and_autopilot_holds() {
    let _turn = exclusive();
    let dir = scratch("restart");
    let mut child = skybus()
        .args(["run", "--quiet", "--duration", "8", "--out"])
        .arg(&dir)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let launcher = child.id();
    // Wait for the filter's first incarnation, let it fly 3 s, then kill it hard.
    kill_after(&dir, "gyro-filter", 0, Duration::from_secs(3));
    let status = child.wait().unwrap();
    assert!(status.success(), "the run must complete despite the crash");

    let r = report(&dir);
    let svc = service(&r, "gyro-filter");
    assert_eq!(svc["restarts"], 1, "{svc}");
    assert_eq!(svc["exits"][0], "signal 9", "{svc}");
    assert_eq!(svc["exits"][1], "exit 0", "{svc}");
    assert!(dir.join("pids").join("gyro-filter.1").exists());

    // The consumer saw the stale input within two of its periods and counted it.
    let ap = task(&r, "autopilot");
    let stale = ap["stale_releases"].as_u64().unwrap();
    assert!(stale >= 1, "{ap}");
    let detect = ap["max_stale_detect_us"].as_f64().unwrap();
    // Detection happens at the autopilot's first release after the input's age passes one
    // producer period. If the autopilot itself skipped releases (its core was taken, e.g. by the
    // kernel tearing down the killed SCHED_FIFO process on the same core), those releases did not
    // happen and the bound grows by them.
    let period = ap["period_us"].as_f64().unwrap();
    let skipped = ap["skipped"].as_f64().unwrap();
    assert!(
        detect <= (2.0 + skipped) * period,
        "stale detected at age {detect} µs: {ap}"
    );
    if skipped > 0.0 {
        eprintln!("note: the autopilot skipped {skipped} releases around the kill: {ap}");
    }
    assert!(r["flight"]["held_commands"].as_u64().unwrap() >= 1);

    // While holding it repeated its last good aileron command, then it resumed. (A platform stall
    // elsewhere in the run can make other, shorter hold episodes; each follows the same rule.)
    let cmds = record(&dir, "surface.cmd");
    let first_hold = cmds
        .iter()
        .position(|c| c.1 & 2 != 0)
        .expect("a held command");
    assert!(first_hold > 0);
    let held = cmds.iter().filter(|c| c.1 & 2 != 0).count() as u64;
    // An outage longer than `disengage_after_ms` (a slow restart on a stalled host) would make
    // the rest of it DISENGAGED, flown wings level rather than held.
    let disengaged = cmds.iter().filter(|c| c.1 & 8 != 0).count() as u64;
    assert_eq!(
        held + disengaged,
        stale,
        "every stale release published one held or disengaged command"
    );
    if disengaged > 0 {
        eprintln!("note: the filter's outage outlasted the hold: {disengaged} disengaged commands");
    }
    let mut last_good: Option<&Vec<String>> = None;
    for c in cmds.iter().filter(|c| c.1 & 8 == 0) {
        if c.1 & 2 == 0 {
            last_good = Some(&c.2);
        } else {
            assert_eq!(
                Some(&c.2),
                last_good,
                "a held command repeats the last good one (at {} ns)",
                c.0
            );
        }
    }
    let holds: Vec<_> = cmds
        .iter()
        .skip(first_hold)
        .take_while(|c| c.1 & 2 != 0)
        .collect();
    let after = cmds
        .iter()
        .skip(first_hold + holds.len())
        .filter(|c| c.1 == 1)
        .count();
    assert!(
        after > 100,
        "the autopilot resumed flying after the restart ({after} commands)"
    );
    // The restarted filter publishes again.
    let filtered = record(&dir, "gyro.filtered");
    assert!(filtered.iter().any(|f| f.0 > 5_000_000_000 && f.1 == 1));

    // The run removed its shared memory.
    assert!(
        leftovers_of(launcher).is_empty(),
        "left behind: {:?}",
        leftovers_of(launcher)
    );
}

/// Logical time now of the run in `dir` (s), from its launcher's status page; None before the
/// epoch.
fn logical_now(dir: &std::path::Path) -> Option<f64> {
    use std::sync::atomic::Ordering::Relaxed;
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("plan.json")).ok()?).ok()?;
    let prefix = plan["domain_prefix"].as_str()?;
    let page = skybus::status::Mapped::<skybus::status::LauncherPage>::open(
        &skybus::status::launcher_path(prefix),
    )
    .ok()?;
    let epoch = page.get().epoch_ns.load(Relaxed);
    let now = skybus::exec::clock::monotonic_ns();
    (epoch > 0 && now > epoch).then(|| (now - epoch) as f64 * 1e-9)
}

fn capture(r: &serde_json::Value) -> (f64, Option<f64>) {
    let c = &r["flight"]["captures"][0];
    (
        c["final_error_deg"].as_f64().unwrap(),
        c["settling_s"].as_f64(),
    )
}

#[test]
fn a_killed_autopilot_resumes_from_its_checkpoint_and_its_counters_survive() {
    // The same flight without the fault, flown in lockstep. A platform stall that costs
    // another task more than a few releases changes what the killed run flew, so such a run is
    // flown again (at most three times): the comparison is of the restart, not of the weather.
    // A few missed 1 kHz releases (a 1 ms LET outlasts few stalls here; nearly every run has
    // one) hold a sample for a millisecond: far inside the 0.1° and 0.5 s compared.
    let calm = fault_free_lockstep("resume-calm", "10");
    let _turn = exclusive();
    let (calm_error, calm_settling) = capture(&calm);
    let mut attempt = 0;
    let (dir, child) = loop {
        attempt += 1;
        let (dir, child) = fly_and_kill_the_autopilot(&format!("resume-killed-{attempt}"));
        let stalled = report(&dir)["tasks"]
            .as_array()
            .unwrap()
            .iter()
            .any(|t| t["service"] != "roll-autopilot" && t["misses"].as_u64().unwrap() > 10);
        if attempt == 3 || !stalled {
            break (dir, child);
        }
        eprintln!("note: a platform miss in attempt {attempt}; flying it again");
    };

    let r = report(&dir);
    let svc = service(&r, "roll-autopilot");
    assert_eq!(svc["restarts"], 1, "{svc}");
    let ap = task(&r, "autopilot");
    // The restart resumed from the checkpoint of the release before the kill.
    let resumed = ap["resumed_from_s"].as_array().unwrap();
    assert_eq!(resumed.len(), 1, "{ap}");
    let at = resumed[0].as_f64().unwrap();
    assert!(
        (3.9..4.3).contains(&at),
        "resumed from a checkpoint at {at} s: {ap}"
    );
    // The capture ends as the fault-free one does.
    let (error, settling) = capture(&r);
    assert!(
        (error - calm_error).abs() < 0.1,
        "final error {error:.3}° after the restart, {calm_error:.3}° without it"
    );
    let (Some(s), Some(cs)) = (settling, calm_settling) else {
        panic!("settling {settling:?} with the kill, {calm_settling:?} without");
    };
    assert!(
        (s - cs).abs() <= 0.5,
        "settled in {s} s after the restart, {cs} s without"
    );
    // The killed incarnation's releases are in the report, read from its status page: both
    // incarnations together flew the timeline but for the releases the restart cost.
    assert_eq!(ap["incarnations_from_status_page"], 1, "{ap}");
    let releases = ap["releases"].as_u64().unwrap() + ap["skipped"].as_u64().unwrap();
    assert!(
        (950..=1000).contains(&releases),
        "{releases} of 1000 releases accounted for: {ap}"
    );
    assert!(leftovers_of(child.id()).is_empty());
}

/// Flies the default deployment for 10 s and SIGKILLs the autopilot 4 s in (2 s into the 30°
/// capture, mid-manoeuvre); returns the run directory and the finished launcher.
fn fly_and_kill_the_autopilot(name: &str) -> (std::path::PathBuf, std::process::Child) {
    let dir = scratch(name);
    let mut child = skybus()
        .args(["run", "--quiet", "--duration", "10", "--out"])
        .arg(&dir)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while logical_now(&dir).is_none_or(|t| t < 4.0) {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the run never reached 4 s"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let pid: i32 = std::fs::read_to_string(dir.join("pids/roll-autopilot.0"))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0);
    assert!(child.wait().unwrap().success());
    (dir, child)
}

/// The gyro filter and the deck predictor checkpoint too: a killed filter's successor goes on
/// with a warm window (no second warm-up passing raw samples through), and a killed deck
/// predictor's successor predicts at its first release from the update its predecessor had.
#[test]
fn a_killed_filter_and_deck_predictor_resume_warm() {
    let _turn = exclusive();
    let dir = scratch("resume-warm");
    let status = skybus()
        .args(["run", "--quiet", "--duration", "8", "--out"])
        .arg(&dir)
        .args([
            "--inject",
            "kill:deck-predictor@3",
            "--inject",
            "kill:gyro-filter@5",
        ])
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    let r = report(&dir);
    for (svc, task_name, at) in [
        ("deck-predictor", "deck", 3.0),
        ("gyro-filter", "filter", 5.0),
    ] {
        assert_eq!(service(&r, svc)["restarts"], 1, "{svc}");
        let t = task(&r, task_name);
        let resumed = t["resumed_from_s"].as_array().unwrap();
        assert_eq!(resumed.len(), 1, "{t}");
        let from = resumed[0].as_f64().unwrap();
        assert!(
            from > at - 0.5 && from <= at + 0.05,
            "resumed from {from} s: {t}"
        );
        assert!(t["notes"].as_array().map_or(true, |n| n.is_empty()), "{t}");
    }

    // The deck: the first prediction after the gap comes from an update older than the kill.
    // Predictions are 20 ms apart on the logical timeline; the restart (at once) costs one or
    // more of them.
    let preds = record(&dir, "deck.prediction");
    let gap = preds
        .windows(2)
        .position(|w| w[0].0 >= 2_900_000_000 && w[1].0 - w[0].0 > 20_000_000)
        .expect("the restart left a gap in the predictions");
    let first = &preds[gap + 1];
    let (t1, age) = (first.0 as f64 * 1e-9, first.2[8].parse::<f64>().unwrap());
    assert!(
        t1 - age < 3.0,
        "first prediction after the restart (logical {t1} s) is from an update of {} s, after the kill",
        t1 - age
    );

    // The filter: a cold fixed-compensation filter passes its first 65 samples through; the
    // resumed one compensates at once, so some of them differ from their raw samples.
    let raw: std::collections::HashMap<String, Vec<String>> = record_by_origin(&dir, "imu.gyro")
        .into_iter()
        .map(|(o, _, v)| (o, v))
        .collect();
    let mut after: Vec<_> = record_by_origin(&dir, "gyro.filtered")
        .into_iter()
        .filter(|(_, t, _)| *t > 5_000_000_000)
        .collect();
    after.sort_by_key(|a| a.1);
    assert!(after.len() > 100, "the filter published after its restart");
    let differ = after[..65]
        .iter()
        .filter(|(o, _, v)| raw.get(o).is_some_and(|r| r[..2] != v[..2]))
        .count();
    assert!(
        differ > 0,
        "all of the first 65 outputs after the restart are raw samples: a cold start"
    );
}

/// The identification pipeline survives its plant's crash: the restarted longitudinal plant flies
/// the (seeded) flight test again from its start, the identifier sees the break in its record,
/// starts the record over, and still identifies — the very estimate the batch analysis computes
/// from that flight test, since no sample of the second flight was lost or doubled.
#[test]
fn a_killed_longitudinal_plant_flies_its_test_again_and_the_identifier_starts_over() {
    let _turn = exclusive();
    let dir = scratch("restart-longitudinal");
    let status = skybus()
        .args(["run", "--quiet", "--out"])
        .arg(&dir)
        .args(["--inject", "kill:longitudinal-plant@3"])
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    drop(_turn); // the rest reads files and computes
    let _turn = shared();
    let r = report(&dir);
    assert_eq!(service(&r, "longitudinal-plant")["restarts"], 1);
    let ident = task(&r, "identifier");
    let c = &ident["counters"];
    assert_eq!(c["record_restarts"], 1, "{ident}");
    assert_eq!(c["record_samples"], 4801, "{ident}");
    assert_eq!(c["identification_failed"], 0, "{ident}");
    assert!(
        c["frames"].as_u64().unwrap() > 151,
        "frames of both flights: {ident}"
    );
    let batch = run_ok(skybus().args(["analyze", "identification", "--seed", "42", "--json"]));
    let batch: serde_json::Value = serde_json::from_slice(&batch.stdout).unwrap();
    let id = &r["flight"]["identification"];
    for (i, k) in ["u24", "u31", "u33", "u34"].iter().enumerate() {
        assert_eq!(
            id["estimated"][i].as_f64(),
            batch["estimated"][k].as_f64(),
            "{k}"
        );
    }
}

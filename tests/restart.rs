//! A service killed with SIGKILL mid-run is restarted; its consumer detects the stale input
//! within two of its periods, holds its last safe output, and the run completes cleanly.

mod common;
use common::*;
use std::time::Duration;

#[test]
fn killed_filter_is_restarted_and_autopilot_holds() {
    let _turn = RUNS.lock().unwrap_or_else(|e| e.into_inner());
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
    let svc = r["services"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "gyro-filter")
        .unwrap();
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
    assert_eq!(
        held, stale,
        "every stale release published one held command"
    );
    let mut last_good: Option<&Vec<String>> = None;
    for c in &cmds {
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

//! Health monitoring and fault injection (`run --inject FAULT@SECONDS`): a stopped autopilot is
//! found hung by its heartbeat and restarted, resuming from its checkpoint; a killed filter is
//! restarted; an overrun is a counted miss; a foreign writer of garbage is refused by the
//! single-writer rule; a slow reader costs the writer and the other readers nothing. The flight
//! goes on, every accepted sample is recorded, and nothing is left in shared memory. With
//! `on_unhealthy = "fail"` the hung service is not restarted and its consumer holds.

use crate::common::*;

fn events<'a>(r: &'a serde_json::Value, service: &str, what: &str) -> Vec<&'a serde_json::Value> {
    r["health"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["service"] == service && e["event"] == what)
        .collect()
}

#[test]
fn the_flight_goes_on_through_injected_faults() {
    let _turn = exclusive();
    let dir = scratch("inject");
    let mut child = skybus()
        .args(["run", "--quiet", "--duration", "10", "--out"])
        .arg(&dir)
        .args([
            "--inject",
            "slow-reader:aircraft.state@1",
            "--inject",
            "garbage:surface.cmd@2",
            "--inject",
            "stop:roll-autopilot:2@3",
            "--inject",
            "kill:gyro-filter@5",
            "--inject",
            "overrun:filter:20000@6",
        ])
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    assert!(child.wait().unwrap().success());
    let r = report(&dir);
    let all = &r["health"];

    // The stopped autopilot: found hung by its heartbeat (500 ms without a release), killed,
    // restarted, resumed from the checkpoint of its last release before the stop.
    let stop = events(&r, "roll-autopilot", "injected");
    assert_eq!(stop.len(), 1, "{all}");
    let hung = events(&r, "roll-autopilot", "hung");
    assert_eq!(hung.len(), 1, "{all}");
    assert_eq!(hung[0]["task"], "autopilot");
    let found = hung[0]["logical_s"].as_f64().unwrap() - stop[0]["logical_s"].as_f64().unwrap();
    // 500 ms after its last release, which came at most one period (10 ms) before the stop.
    assert!(
        (0.48..1.5).contains(&found),
        "hung found {found} s after the stop: {all}"
    );
    assert_eq!(events(&r, "roll-autopilot", "restarted").len(), 1, "{all}");
    let ap = task(&r, "autopilot");
    let resumed = ap["resumed_from_s"][0].as_f64().unwrap();
    assert!(
        (2.9..=3.05).contains(&resumed),
        "resumed from {resumed} s: {ap}"
    );
    assert_eq!(ap["incarnations_from_status_page"], 1, "{ap}");

    // The killed filter was restarted.
    assert_eq!(
        events(&r, "gyro-filter", "exited")[0]["detail"],
        "signal 9",
        "{all}"
    );
    assert!(!events(&r, "gyro-filter", "restarted").is_empty(), "{all}");
    // The overrun (20 ms of spinning in a 1 ms release) is either found by its thread's CPU
    // time before it ends (the health monitor's second look, 5 ms after the first past its
    // deadline, may come before or after the 20 ms: a budget overrun, restarted) or ends as a
    // miss of the filter. Longer, it would starve the autopilot beyond what its queue of 32
    // holds of the 1 kHz plant state (a 23 ms starvation lost one sample); the partitioning
    // test flies a runaway.
    let overrun = events(&r, "gyro-filter", "budget_overrun");
    if let Some(found) = overrun.first() {
        assert_eq!(found["task"], "filter", "{all}");
        let at = found["logical_s"].as_f64().unwrap();
        assert!((6.0..6.1).contains(&at), "found at {at} s: {all}");
        assert_eq!(events(&r, "gyro-filter", "restarted").len(), 2, "{all}");
    } else {
        assert!(task(&r, "filter")["misses"].as_u64().unwrap() >= 1, "{all}");
    }

    // The foreign writer was refused; the slow reader lost only its own samples.
    let injected = events(&r, "(injected)", "injected");
    let detail = |what: &str| {
        injected
            .iter()
            .find(|e| e["detail"].as_str().unwrap().starts_with(what))
            .unwrap_or_else(|| panic!("no event for {what}: {all}"))["detail"]
            .as_str()
            .unwrap()
            .to_string()
    };
    assert!(detail("garbage:surface.cmd").contains("refused"), "{all}");
    assert!(
        detail("slow-reader:aircraft.state").contains("lost"),
        "{all}"
    );
    for t in ["aircraft.state", "surface.cmd"] {
        let tr = topic(&r, t);
        assert_eq!(tr["dropped"], 0, "a reader of {t} lost samples: {tr}");
        assert_eq!(tr["rejected"], 0, "{tr}");
    }
    // Every accepted sample was recorded.
    for rec in r["recording"]["topics"].as_array().unwrap() {
        assert_eq!(rec["lost"], 0, "{rec}");
        let t = topic(&r, rec["topic"].as_str().unwrap());
        assert_eq!(
            rec["messages"], t["published"],
            "recorded vs published: {rec} {t}"
        );
    }
    // The flight went on: the 30° capture settles.
    let c = &r["flight"]["captures"][0];
    assert!(c["settling_s"].as_f64().is_some(), "{c}");
    assert!(c["final_error_deg"].as_f64().unwrap().abs() < 1.0, "{c}");
    assert!(
        leftovers_of(child.id()).is_empty(),
        "{:?}",
        leftovers_of(child.id())
    );
}

#[test]
fn a_service_declared_failed_stays_down_and_its_consumer_holds() {
    let _turn = exclusive();
    let (_, pid, r) = run_failing(
        "inject-fail",
        "roll-autopilot",
        "stop:roll-autopilot:30@2",
        "6",
    );
    assert_eq!(
        events(&r, "roll-autopilot", "hung").len(),
        1,
        "{}",
        r["health"]
    );
    assert_eq!(
        events(&r, "roll-autopilot", "failed").len(),
        1,
        "{}",
        r["health"]
    );
    assert!(events(&r, "roll-autopilot", "restarted").is_empty());
    let svc = service(&r, "roll-autopilot");
    assert_eq!(svc["restarts"], 0, "{svc}");
    // The plant saw its command go stale and held it for the rest of the flight (~3.5 s of
    // 1 kHz releases).
    let plant = task(&r, "plant");
    assert!(plant["stale_releases"].as_u64().unwrap() > 2500, "{plant}");
    assert!(leftovers_of(pid).is_empty());
}

#[test]
fn a_fault_that_names_nothing_is_refused_before_anything_starts() {
    let _turn = shared();
    let dir = scratch("inject-bad");
    for (bad, says) in [
        ("kill:no-such-service@1", "no service `no-such-service`"),
        ("overrun:no-task:100@1", "no task `no-task`"),
        ("garbage:no.topic@1", "no topic `no.topic`"),
        ("kill:imu@999", "after the run's end"),
        ("explode:imu@1", "expected FAULT@SECONDS"),
    ] {
        let out = skybus()
            .args(["run", "--quiet", "--duration", "2", "--out"])
            .arg(&dir)
            .args(["--inject", bad])
            .output()
            .unwrap();
        assert!(!out.status.success(), "{bad} was accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says), "{bad}: {err}");
        assert!(!dir.join("report.json").exists());
    }
}

#[test]
fn an_overrunning_task_is_found_and_restarted() {
    let _turn = exclusive();
    // One miss in a row is an overrun here, so the injected 5 ms spin in the 1 ms filter is one.
    let text = default_toml().replacen(
        "name = \"gyro-filter\"\n",
        "name = \"gyro-filter\"\nmax_consecutive_misses = 1\n",
        1,
    );
    assert!(text.contains("max_consecutive_misses"));
    // (A platform stall may make an earlier miss an overrun too; the injected one must be seen.)
    // Either as the miss, or, when the health monitor looks while the spin still computes past
    // the deadline (it looks within about a millisecond of a late release), as a budget
    // overrun: what it is, found before the step ends.
    let found = |r: &serde_json::Value| {
        ["deadline_miss", "budget_overrun"].iter().any(|kind| {
            events(r, "gyro-filter", kind).iter().any(|e| {
                let t = e["logical_s"].as_f64().unwrap();
                e["task"] == "filter" && (2.0..2.2).contains(&t)
            })
        })
    };
    let mut attempt = 0;
    let r = loop {
        attempt += 1;
        let dir = scratch(&format!("inject-overrun-{attempt}"));
        let cfg = write_deployment(&dir, "overrun.toml", &text);
        run_ok(
            skybus()
                .args(["run", "--quiet", "--duration", "4", "--out"])
                .arg(&dir)
                .arg(&cfg)
                .args(["--inject", "overrun:filter:5000@2"]),
        );
        let r = report(&dir);
        // The spin runs by the clock: a host that takes the filter's vCPU meanwhile gives it
        // no CPU time to be found by, and its miss is the platform's (seen once in CI: a
        // 7.7 ms stall of CPU 0 at 2.001 s). Rightly blamed on nobody; flown again.
        let stalled = task(&r, "filter")["misses_in_stalls"].as_u64().unwrap_or(0) > 0;
        if found(&r) || !stalled || attempt == 3 {
            break r;
        }
        eprintln!("note: attempt {attempt}: the overrun fell in a platform stall; flying again");
    };
    assert!(found(&r), "{}", r["health"]);
    assert!(
        !events(&r, "gyro-filter", "restarted").is_empty(),
        "{}",
        r["health"]
    );
    // The restarted filter flew the rest of the timeline.
    let filter = task(&r, "filter");
    let flown = filter["releases"].as_u64().unwrap() + filter["skipped"].as_u64().unwrap();
    assert!(flown > 3500, "{filter}");
}

/// The autopilot's degraded mode: its rate input gone for good (the gyro filter hung and
/// declared failed), it holds for `disengage_after_ms`, then disengages — every command flagged
/// DISENGAGED — and rolls the wings level on its dead-reckoned state (the measured attitude
/// still closing the loop), although the scenario still asks for 30°.
#[test]
fn an_autopilot_without_its_rates_disengages_and_rolls_wings_level() {
    let _turn = exclusive();
    let (dir, pid, r) = run_failing("degraded", "gyro-filter", "stop:gyro-filter:30@3", "9");
    assert_eq!(
        events(&r, "gyro-filter", "failed").len(),
        1,
        "{}",
        r["health"]
    );
    let ap = task(&r, "autopilot");
    let counters = &ap["counters"];
    assert_eq!(counters["disengagements"], 1, "{ap}");
    assert_eq!(counters["reengagements"], 0, "{ap}");
    let notes = ap["notes"].as_array().unwrap();
    assert_eq!(notes.len(), 1, "{ap}");
    let note = notes[0].as_str().unwrap();
    let at: f64 = note
        .strip_prefix("disengaged at logical ")
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{note}"));
    // At most a few filter periods after the stop, plus the 250 ms hold.
    assert!((3.25..4.0).contains(&at), "{note}");

    // The commands: good until the stop, a hold while the outage may be a restart, then
    // DISENGAGED (flown, not stale) to the end; never a good one again.
    let cmds = record(&dir, "surface.cmd");
    let at_ns = (at * 1e9) as u64;
    let first = cmds
        .iter()
        .position(|c| c.1 & 8 != 0)
        .expect("a DISENGAGED command");
    assert!(cmds[..first].iter().all(|c| c.1 & 8 == 0));
    assert!(
        cmds[first..].iter().all(|c| c.1 == 1 | 8),
        "from {first} on: every command disengaged"
    );
    assert!(cmds[first].0 >= at_ns, "{} vs {at_ns}", cmds[first].0);
    let disengaged = (cmds.len() - first) as u64;
    assert_eq!(
        r["flight"]["disengaged_commands"], disengaged,
        "{}",
        r["flight"]
    );
    assert_eq!(counters["disengaged_releases"], disengaged, "{ap}");
    // Held commands only in the 250 ms before it disengaged (and any earlier stall).
    let holds_before: Vec<_> = cmds[..first].iter().filter(|c| c.1 & 2 != 0).collect();
    assert!(!holds_before.is_empty());
    assert!(holds_before.last().unwrap().0 < at_ns + 20_000_000);

    // The aircraft: mid-capture towards 30° at the stop, wings level at the end.
    let state = record(&dir, "aircraft.state");
    let bank = |c: &(u64, u32, Vec<String>)| c.2[0].parse::<f64>().unwrap().to_degrees();
    let at_disengage = state.iter().find(|s| s.0 >= at_ns).map(bank).unwrap();
    let last = state.last().map(bank).unwrap();
    let peak = state
        .iter()
        .filter(|s| s.0 >= at_ns)
        .map(bank)
        .fold(0.0, f64::max);
    assert!(
        at_disengage > 1.0,
        "bank {at_disengage}° when disengaging: still capturing"
    );
    assert!(
        last.abs() < 2.0,
        "bank at the end {last}°: wings level (peak after {peak}°)"
    );
    assert!(peak < 15.0, "it rolled back, not on to 30°: peak {peak}°");
    assert!(leftovers_of(pid).is_empty());
}

/// Runs the default deployment for `secs` with `service` set to `on_unhealthy = "fail"` and one
/// injected fault; returns the run's directory, the launcher's pid and the report.
fn run_failing(
    tag: &str,
    service: &str,
    fault: &str,
    secs: &str,
) -> (std::path::PathBuf, u32, serde_json::Value) {
    let dir = scratch(tag);
    let head = format!("name = \"{service}\"\n");
    let text = default_toml().replacen(&head, &format!("{head}on_unhealthy = \"fail\"\n"), 1);
    assert!(text.contains("on_unhealthy"));
    let cfg = write_deployment(&dir, &format!("{tag}.toml"), &text);
    let mut child = skybus()
        .args(["run", "--quiet", "--duration", secs, "--out"])
        .arg(&dir)
        .arg(&cfg)
        .args(["--inject", fault])
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    assert!(child.wait().unwrap().success());
    let r = report(&dir);
    (dir, child.id(), r)
}

//! Health monitoring and fault injection (`run --inject FAULT@SECONDS`): a stopped autopilot is
//! found hung by its heartbeat and restarted, resuming from its checkpoint; a killed filter is
//! restarted; an overrun is a counted miss; a foreign writer of garbage is refused by the
//! single-writer rule; a slow reader costs the writer and the other readers nothing. The flight
//! goes on, every accepted sample is recorded, and nothing is left in shared memory. With
//! `on_unhealthy = "fail"` the hung service is not restarted and its consumer holds.

mod common;
use common::*;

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
    let _turn = RUNS.lock().unwrap_or_else(|e| e.into_inner());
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
    // The overrun is a miss of the filter (20 ms of spinning in a 1 ms release).
    assert!(task(&r, "filter")["misses"].as_u64().unwrap() >= 1);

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
    let _turn = RUNS.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("inject-fail");
    let text = default_toml().replacen(
        "name = \"roll-autopilot\"\n",
        "name = \"roll-autopilot\"\non_unhealthy = \"fail\"\n",
        1,
    );
    assert!(text.contains("on_unhealthy"));
    let cfg = write_deployment(&dir, "fail.toml", &text);
    let mut child = skybus()
        .args(["run", "--quiet", "--duration", "6", "--out"])
        .arg(&dir)
        .arg(&cfg)
        .args(["--inject", "stop:roll-autopilot:30@2"])
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    assert!(child.wait().unwrap().success());
    let r = report(&dir);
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
    assert!(leftovers_of(child.id()).is_empty());
}

#[test]
fn a_fault_that_names_nothing_is_refused_before_anything_starts() {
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
    let _turn = RUNS.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("inject-overrun");
    // One miss in a row is an overrun here, so the injected 5 ms spin in the 1 ms filter is one.
    let text = default_toml().replacen(
        "name = \"gyro-filter\"\n",
        "name = \"gyro-filter\"\nmax_consecutive_misses = 1\n",
        1,
    );
    assert!(text.contains("max_consecutive_misses"));
    let cfg = write_deployment(&dir, "overrun.toml", &text);
    run_ok(
        skybus()
            .args(["run", "--quiet", "--duration", "4", "--out"])
            .arg(&dir)
            .arg(&cfg)
            .args(["--inject", "overrun:filter:5000@2"]),
    );
    let r = report(&dir);
    // (A platform stall may make an earlier miss an overrun too; the injected one must be seen.)
    let found = events(&r, "gyro-filter", "overrunning").iter().any(|e| {
        let t = e["logical_s"].as_f64().unwrap();
        e["task"] == "filter" && (2.0..2.2).contains(&t)
    });
    assert!(found, "{}", r["health"]);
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

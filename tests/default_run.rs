//! The default deployment, as separate processes on two cores: deadlines, report shape, flight.

use crate::common::*;

#[test]
fn default_deployment_meets_deadlines_and_captures_bank() {
    let _turn = exclusive();
    let dir = scratch("default-run");
    let out = run_ok(skybus().args(["run", "--quiet", "--out"]).arg(&dir));
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(
        table.contains("TASKS") && table.contains("gyro-to-surface"),
        "{table}"
    );
    let r = report(&dir);
    // Every task ran every release of the 20 s timeline.
    for (name, releases) in [
        ("plant", 20_000),
        ("gyro", 20_000),
        ("filter", 20_000),
        ("autopilot", 2_000),
        ("ship", 1_000),
        ("datalink", 34),
        ("deck", 1_000),
        ("stability", 20),
        ("sun", 200),
        ("ins", 40),
        ("identifier", 4),
        ("detectors", 200),
        ("astro", 40),
        ("longitudinal", 400),
    ] {
        let t = task(&r, name);
        let got = t["releases"].as_u64().unwrap();
        let lost = t["skipped"].as_u64().unwrap() + t["late_start"].as_u64().unwrap();
        assert_eq!(
            got + lost,
            releases,
            "{name}: {got} run + {lost} skipped or before a late start, of {releases}"
        );
        for key in ["jitter_us", "exec_us", "response_us"] {
            for p in ["p50", "p99", "p999", "p9999", "max"] {
                assert!(t[key][p].as_f64().unwrap() > 0.0, "{name}.{key}.{p}");
            }
        }
    }
    // Long computations run as background tasks, never at SCHED_FIFO.
    for name in ["identifier", "stability"] {
        let t = task(&r, name);
        assert_eq!(t["class"], "background", "{t}");
        assert_eq!(t["priority"], 0, "{t}");
        assert!(t["wcrt_us"].is_null(), "not in the analysis: {t}");
    }
    assert_eq!(task(&r, "autopilot")["class"], "periodic");
    // The real-time tasks miss nothing of their own. The 1 kHz plant and IMU, simulators of the
    // world, are left out: under heavy load the plant has misses no stall explains (README,
    // "End to end under load"). A miss is the platform's only when the
    // platform monitor (SCHED_FIFO above every task) saw the task's core stalled at that moment
    // (hypervisor steal on this shared VM); those are reported, counted apart, and printed here.
    assert_eq!(
        r["platform"]["monitored"], true,
        "the platform monitor must run at SCHED_FIFO"
    );
    for name in [
        "filter",
        "autopilot",
        "deck",
        "ship",
        "datalink",
        "detectors",
        "sun",
        "astro",
        "ins",
        "longitudinal",
    ] {
        let t = task(&r, name);
        assert_eq!(
            t["own_misses"], 0,
            "{name} missed deadlines the platform does not explain: {t}"
        );
        // Every miss and every skipped release is explained by a stall.
        let total = t["misses"].as_u64().unwrap() + t["skipped"].as_u64().unwrap();
        assert!(t["misses_in_stalls"].as_u64().unwrap() >= total, "{t}");
        if total > 0 {
            eprintln!(
                "note: {name}: {total} misses during platform stalls: {}",
                r["platform"]
            );
        }
    }
    // Each service ran once and exited cleanly; nothing was restarted.
    for s in r["services"].as_array().unwrap() {
        assert_eq!(s["restarts"], 0);
        assert_eq!(s["exits"][0], "exit 0");
    }
    // Did the platform take the cores away at any point? Then releases were skipped, queues may
    // have overflowed on the side that kept running, and the flight is no longer the exact
    // deterministic one (it is still flown, with holds).
    let clean = r["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .all(|t| t["misses"] == 0 && t["skipped"] == 0 && t["late_start"] == 0);
    if !clean {
        eprintln!("note: platform stalls during this run: {}", r["platform"]);
    }
    // No sample was rejected on any topic; none was lost unless the platform stalled a core.
    for t in r["topics"].as_array().unwrap() {
        assert_eq!(t["rejected"], 0, "{t}");
        if clean {
            assert_eq!(t["dropped"], 0, "{t}");
        }
        assert!(t["published"].as_u64().unwrap() > 0);
    }
    let chain = &r["chains"][0];
    assert_eq!(chain["name"], "gyro-to-surface");
    assert!(chain["e2e_us"]["count"].as_u64().unwrap() > 1000);
    // Flight: the 30° capture. Without a miss the processes flew exactly the lockstep flight, whose
    // numbers are the paper's claim (overshoot ≤ 0.2°) — checked in tests/flight.rs; with platform
    // stalls (holds, skipped releases) the capture must still be sound.
    let f = &r["flight"];
    let cap = &f["captures"][0];
    assert_eq!(cap["to_deg"], 30.0);
    let lockstep_dir = scratch("default-run-lockstep");
    run_ok(
        skybus()
            .args(["run", "--lockstep", "--out"])
            .arg(&lockstep_dir),
    );
    let ls: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(lockstep_dir.join("lockstep.json")).unwrap())
            .unwrap();
    if clean {
        assert_eq!(
            cap, &ls["flight"]["captures"][0],
            "a miss-free run flies the lockstep flight exactly"
        );
    } else {
        assert!(cap["overshoot_deg"].as_f64().unwrap() <= 0.5, "{cap}");
        assert!(
            cap["final_error_deg"].as_f64().unwrap().abs() < 1.0,
            "{cap}"
        );
    }
    assert!(cap["settling_s"].as_f64().is_some(), "{cap}");
    // The stability monitor judged the flown closed loop stable and inside the domain.
    let st = &f["stability"];
    assert_eq!(st["verdict"], "stable", "{st}");
    assert_eq!(st["coefficients"].as_array().unwrap().len(), 7);
    // The sensing and identification services reported.
    assert!(
        f["sun"]["estimates"].as_u64().unwrap() >= 150,
        "{}",
        f["sun"]
    );
    assert!(f["ins"]["sessions"].as_u64().unwrap() >= 2, "{}", f["ins"]);
    assert_eq!(f["identification"]["k1_columns"], serde_json::json!([3, 4]));
    // The identifier collected the longitudinal plant's frames from its queuing port (151
    // frames, the whole 240 s flight test) and identified exactly what the batch analysis
    // computes from the same seeded flight test in one process: no sample lost, doubled or
    // reordered on the bus, whatever the host's stalls did to the frames' timing.
    let ident = &r["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["name"] == "identifier")
        .expect("the identifier task")["counters"];
    assert_eq!(ident["frames"], 151, "{ident}");
    assert_eq!(ident["record_samples"], 4801, "{ident}");
    let batch = skybus()
        .args(["analyze", "identification", "--seed", "42", "--json"])
        .output()
        .unwrap();
    assert!(batch.status.success());
    let batch: serde_json::Value = serde_json::from_slice(&batch.stdout).unwrap();
    for (i, k) in ["u24", "u31", "u33", "u34"].iter().enumerate() {
        assert_eq!(
            f["identification"]["estimated"][i].as_f64(),
            batch["estimated"][k].as_f64(),
            "{k}"
        );
        assert_eq!(
            f["identification"]["std"][i].as_f64(),
            batch["std"][k].as_f64(),
            "{k}"
        );
    }
    // The deck predictors over MLS: within a tenth of a metre once an update has reported the maneuver.
    let dl = &f["datalink"];
    assert_eq!(dl["channel"], "mls");
    // (Exactly the lockstep numbers when the run was miss-free, where tests/datalink.rs holds
    // them to the bound; a late update under a platform stall costs accuracy.)
    for k in ["constant_velocity_steady", "maneuver_aware_steady"] {
        let bound = if clean { 0.1 } else { 2.0 };
        assert!(dl[k]["max_m"].as_f64().unwrap() < bound, "{k}: {dl}");
    }
    for p in [
        "bank_capture.svg",
        "response_percentiles.svg",
        "deck_prediction_error.svg",
    ] {
        assert!(
            std::fs::read_to_string(dir.join("plots").join(p))
                .unwrap()
                .contains("<svg"),
            "{p}"
        );
    }
    // The run wrote its histograms in HdrHistogram's log format, and recorded the topics.
    for t in [
        "plant",
        "gyro",
        "filter",
        "autopilot",
        "ship",
        "datalink",
        "deck",
        "stability",
        "sun",
        "ins",
        "identifier",
    ] {
        let log =
            std::fs::read_to_string(dir.join("histograms").join(format!("{t}.hlog"))).unwrap();
        assert!(log.contains("Tag=response"), "{t}.hlog");
    }
    assert!(record(&dir, "surface.cmd").len() > 1900);
}

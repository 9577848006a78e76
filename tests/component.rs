//! The open component model, tested with services written outside skybus: the crates under
//! `examples/`, workspace members on the core crate alone, as a user's would be.
//!
//! - `examples/yaw-damper` defines its own message type and task kind; its binary describes
//!   itself, `check` wires it like a built-in, `run` flies it, restarts it after a kill and
//!   reports it.
//! - `examples/bad-yaw-reader` declares the same type name with another layout: `check` refuses
//!   the wiring across the two crates, naming both sides.

use crate::common::*;
use std::path::{Path, PathBuf};
use std::time::Duration;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The example deployment with its binary path pointing at the test-built binary.
fn example_deployment(dir: &Path, damper: &Path, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(Path::new(ROOT).join("examples/yaw-damper/yaw-damper.toml"))
        .unwrap()
        .replace(
            "binary = \"../../target/release/yaw-damper\"",
            &format!("binary = \"{}\"", damper.display()),
        );
    write_deployment(dir, "yaw.toml", &(text + extra))
}

#[test]
fn a_user_service_is_checked_run_restarted_and_reported_like_a_built_in() {
    let _turn = exclusive();
    let damper = workspace_bin("yaw-damper");
    let dir = scratch("component-run");
    let cfg = example_deployment(&dir, &damper, "");
    // check: the user's task is in the schedule with a rate-monotonic priority and its RTA.
    let out = run_ok(skybus().args(["check", "--json"]).arg(&cfg));
    let check: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let text = check.to_string();
    assert!(text.contains("\"damper\""), "{text}");
    // run, with the user's service killed at about 2 s.
    let mut child = skybus()
        .args(["run", "--quiet", "--duration", "5", "--out"])
        .arg(&dir)
        .arg(&cfg)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    kill_after(&dir, "yaw-damper", 0, Duration::from_secs(2));
    assert!(
        child.wait().unwrap().success(),
        "the run completes despite the kill"
    );

    let r = report(&dir);
    let svc = service(&r, "yaw-damper");
    assert_eq!(svc["restarts"], 1, "{svc}");
    assert_eq!(svc["exits"][0], "signal 9", "{svc}");
    assert_eq!(svc["exits"][1], "exit 0", "{svc}");
    // Its task is in the deadline table with histograms, like any other.
    let t = task(&r, "damper");
    assert_eq!(t["service"], "yaw-damper");
    assert!(t["priority"].as_i64().unwrap() > 0, "{t}");
    assert!(t["wcrt_us"].as_f64().unwrap() > 0.0, "{t}");
    assert!(t["releases"].as_u64().unwrap() > 100, "{t}");
    assert!(t["response_us"]["p99"].as_f64().unwrap() > 0.0, "{t}");
    // Its own topic has statistics; nothing it wrote was refused or rejected.
    let y = topic(&r, "yaw.damper");
    assert!(y["published"].as_u64().unwrap() > 100, "{y}");
    assert_eq!(y["refused"], 0, "{y}");
    // The built-in flight was not disturbed.
    for name in ["filter", "autopilot"] {
        assert_eq!(task(&r, name)["own_misses"], 0, "{name}");
    }
    // A foreign process could have joined: connect.json describes the user's topic.
    let connect: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("connect.json")).unwrap()).unwrap();
    assert_eq!(
        connect["topics"]["yaw.damper"]["type_name"],
        "example.YawDamperCommand.v1"
    );
    assert_eq!(
        connect["topics"]["yaw.damper"]["writer"],
        "yaw-damper/damper"
    );
    // The recorder wrote the user's type from its layout: CSV columns by field name, and an MCAP
    // channel that independent readers (the `mcap` and `jsonschema` packages) decode to the same
    // values, as many as the report says were recorded.
    let csv = std::fs::read_to_string(dir.join("record/yaw.damper.csv")).unwrap();
    assert!(
        csv.starts_with(
            "logical_ns,seq,flags,origin_ns,publish_ns,rudder_rad,washed_yaw_rate_rad_s\n"
        ),
        "{}",
        csv.lines().next().unwrap_or("")
    );
    let rows = csv.lines().count() as u64 - 1;
    assert!(rows > 100, "{rows} rows of yaw.damper");
    let out = std::process::Command::new(python())
        .arg(Path::new(ROOT).join("tests/python/read_mcap.py"))
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "read_mcap.py failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let m: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let y = &m["topics"]["yaw.damper"];
    assert_eq!(y["type_name"], "example.YawDamperCommand.v1", "{m}");
    assert_eq!(y["messages"], rows, "{m}");
    assert_eq!(y["csv_rows"], rows, "{m}");
    assert_eq!(y["schema_title"], "example.YawDamperCommand.v1", "{m}");
    let recorded = r["recording"]["topics"].as_array().unwrap();
    assert_eq!(recorded.len(), 3, "{}", r["recording"]);
    assert_eq!(r["recording"]["complete"], true);
    for t in ["aircraft.state", "surface.cmd", "yaw.damper"] {
        let e = recorded.iter().find(|e| e["topic"] == t).unwrap();
        assert_eq!(m["topics"][t]["messages"], e["messages"], "{t}: {m}");
        assert_eq!(m["topics"][t]["type_name"], e["type_name"], "{t}: {m}");
        assert_eq!(e["lost"], 0, "{t}");
        assert_eq!(m["topics"][t]["mismatches"], 0, "{t}: {m}");
        assert_eq!(m["topics"][t]["invalid"], 0, "{t}: {m}");
        assert!(
            m["topics"][t]["messages"].as_u64().unwrap() > 100,
            "{t}: {m}"
        );
    }
}

#[test]
fn a_layout_mismatch_across_two_crates_is_refused_naming_both_sides() {
    let _turn = shared();
    let damper = workspace_bin("yaw-damper");
    let bad = workspace_bin("bad-yaw-reader");
    let dir = scratch("component-mismatch");
    let cfg = example_deployment(
        &dir,
        &damper,
        &format!(
            r#"
[[service]]
name = "stale-reader"
binary = "{}"
[[service.task]]
name = "stale"
kind = "stale-yaw-reader"
period_us = 10000
wcet_us = 100
core = 0
inputs = {{ command = "yaw.damper" }}
"#,
            bad.display()
        ),
    );
    let out = skybus().arg("check").arg(&cfg).output().unwrap();
    assert!(!out.status.success(), "a layout mismatch must be refused");
    let err = String::from_utf8_lossy(&out.stderr);
    for needle in [
        "yaw.damper",
        "example.YawDamperCommand.v1",
        "yaw-damper/damper",
        "stale-reader/stale",
        "bad-yaw-reader",
        "layout",
    ] {
        assert!(err.contains(needle), "missing `{needle}` in: {err}");
    }
    // A binary that is not a skybus service is refused with the reason, not run.
    let not_a_service = write_deployment(
        &dir,
        "not-a-service.toml",
        &std::fs::read_to_string(&cfg).unwrap().replace(
            &format!("binary = \"{}\"", bad.display()),
            "binary = \"/bin/false\"",
        ),
    );
    let out = skybus().arg("check").arg(&not_a_service).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--describe") && err.contains("/bin/false"),
        "{err}"
    );
}

#[test]
fn lockstep_steps_a_user_binary_in_its_own_process_on_the_launchers_clock() {
    let _turn = exclusive();
    let damper = workspace_bin("yaw-damper");
    let dir = scratch("component-lockstep");
    let with = example_deployment(&dir, &damper, "");
    // The same flight loop without the damper, which nothing reads: one host process.
    let text = std::fs::read_to_string(&with).unwrap();
    let (a, b) = (
        text.find("[[service]]\nname = \"yaw-damper\"").unwrap(),
        text.find("[[chain]]").unwrap(),
    );
    let without = write_deployment(
        &dir,
        "without.toml",
        &format!("{}{}", &text[..a], &text[b..]).replace(", \"yaw.damper\"]", "]"),
    );
    let procs = dir.join("processes");
    let inproc = dir.join("in-process");
    let out = run_ok(
        skybus()
            .args(["run", "--lockstep", "--json", "--duration", "4", "--out"])
            .arg(&procs)
            .arg(&with),
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // Two host processes: a flight binary hosting the four flight services, the damper's own.
    assert_eq!(r["hosts"], 2, "{r}");
    // 4 s: plant, imu, filter at 1 kHz, autopilot and damper at 100 Hz.
    assert_eq!(r["releases"], 3 * 4000 + 2 * 400);
    // Stepped apart as LET allows, not instant by instant: the damper reads the plant's
    // state 1 ms after its release, and nothing of the flight reads the damper, so the
    // flight host runs ahead by what the damper's queue holds (18 ms), the damper follows.
    let rounds = r["rounds"].as_u64().unwrap();
    assert!(
        rounds > 0 && rounds < 4000 / 4,
        "{rounds} rounds for 4000 instants"
    );
    run_ok(
        skybus()
            .args(["run", "--lockstep", "--duration", "4", "--out"])
            .arg(&inproc)
            .arg(&without),
    );
    // The user's topic was recorded in lockstep too, at every one of its releases.
    assert_eq!(record(&procs, "yaw.damper").len(), 400);
    // And the recording replays bit for bit, the damper stepped in its own process again.
    let replay = assert_replays(&procs);
    assert_eq!(replay["identical"], true, "{replay}");
    assert!(
        replay["compared"]
            .as_array()
            .unwrap()
            .iter()
            .any(|c| c[0] == "yaw.damper"),
        "{replay}"
    );
    // Bit for bit the same flight (seq and the header's wall-clock stamps aside).
    for topic in ["aircraft.state", "surface.cmd"] {
        let (x, y) = (record(&procs, topic), record(&inproc, topic));
        assert!(x.len() >= 390, "{topic}: {}", x.len());
        assert_eq!(
            x, y,
            "{topic}: process lockstep differs from in-process lockstep"
        );
    }
}

/// Task `t{i}` of a relay kind: its `timing` keys (one per line) and its ports.
fn relay_task(
    i: usize,
    kind: &str,
    timing: &str,
    (input, output): (Option<&str>, Option<&str>),
) -> String {
    let mut s = format!("[[service.task]]\nname = \"t{i}\"\nkind = \"{kind}\"\n{timing}\n");
    if let Some(t) = input {
        s += &format!("inputs = {{ in = \"{t}\" }}\n");
    }
    if let Some(t) = output {
        s += &format!("outputs = {{ out = \"{t}\" }}\n");
    }
    s
}

/// Three relay services of the user's crate and nothing of the flight bundle.
fn relay_pipeline(relay: &Path, extra: &str) -> String {
    let mut s = String::from(
        "name = \"pipeline\"\ncores = [0, 1]\nduration_s = 3\nseed = 1\nbase_tick_us = 100\n\
         [exec]\nrealtime = \"auto\"\n",
    );
    s += extra;
    for (i, (name, kind, core, offset, input, output)) in [
        ("source", "relay-source", 0, 0, None, Some("pipe.a")),
        ("filter", "relay", 1, 2000, Some("pipe.a"), Some("pipe.b")),
        ("sink", "relay-sink", 0, 4000, Some("pipe.b"), None),
    ]
    .into_iter()
    .enumerate()
    {
        s += &format!(
            "[[service]]\nname = \"{name}\"\nbinary = \"{}\"\n",
            relay.display()
        );
        s += &relay_task(
            i,
            kind,
            &format!("period_us = 10000\ndeadline_us = 2000\noffset_us = {offset}\nwcet_us = 100\ncore = {core}"),
            (input, output),
        );
    }
    s + "[[chain]]\nname = \"pipeline\"\ntopics = [\"pipe.a\", \"pipe.b\"]\n[record]\ntopics = [\"pipe.b\"]\n"
}

#[test]
fn a_deployment_of_user_binaries_only_gets_the_generic_report() {
    let _turn = exclusive();
    let relay = workspace_bin("relay");
    let dir = scratch("component-generic");
    let cfg = write_deployment(&dir, "pipeline.toml", &relay_pipeline(&relay, ""));
    let out = run_ok(
        skybus()
            .args(["run", "--quiet", "--json", "--out"])
            .arg(&dir)
            .arg(&cfg),
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // Every generic section, scored by nobody's flight.
    for key in [
        "tasks",
        "chains",
        "topics",
        "services",
        "health",
        "platform",
        "recording",
    ] {
        assert!(r.get(key).is_some(), "no `{key}` in {r}");
    }
    assert!(
        r.get("flight").is_none(),
        "a flight section in a flight-free run: {}",
        r["flight"]
    );
    assert_eq!(r["tasks"].as_array().unwrap().len(), 3);
    let sink = task(&r, "t2");
    assert!(
        sink["counters"]["received"].as_u64().unwrap() > 100,
        "{sink}"
    );
    let pipe = topic(&r, "pipe.b");
    assert!(pipe["published"].as_u64().unwrap() > 100, "{pipe}");
    assert!(dir.join("record/pipe.b.csv").exists());
    // A flight bundle's table belongs to the flight bundle: without a flight service it is
    // nobody's, and refused by name; so is a misspelt one.
    let with_imu = write_deployment(
        &dir,
        "imu.toml",
        &relay_pipeline(&relay, "[imu]\nbias_deg_s = 0.1\n"),
    );
    let out = skybus().arg("check").arg(&with_imu).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("key `imu`") && err.contains("no bundle of its services owns it"),
        "{err}"
    );
    let typo = write_deployment(
        &dir,
        "typo.toml",
        &relay_pipeline(&relay, "[imuu]\nbias_deg_s = 0.1\n"),
    );
    let out = skybus().arg("check").arg(&typo).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("typo.toml") && err.contains("key `imuu`"),
        "{err}"
    );
}

/// A bundle of the examples plugs in as the flight bundle does, through its binary: the yaw
/// damper owns `[yaw_damper]` (its `--describe` says so, its `--check-sections` checks it, the
/// task reads it) and writes the report's `yaw_damper` section from the recording
/// (`--evaluate`), in a real run and in lockstep alike. `skybus` links none of it.
#[test]
fn a_bundle_of_the_examples_owns_its_section_and_writes_its_report_section() {
    let _turn = exclusive();
    let damper = workspace_bin("yaw-damper");
    let dir = scratch("component-bundle");
    let cfg = example_deployment(&dir, &damper, "");
    let text = std::fs::read_to_string(&cfg).unwrap();
    assert!(
        text.contains("[yaw_damper]\nrudder_limit_rad = 0.4"),
        "the example sets its section"
    );
    // Its section, checked by its own binary: a misspelt key, a value out of range and a
    // misspelt section are refused, each naming the file and the key.
    for (from, to, needle) in [
        (
            "rudder_limit_rad = 0.4",
            "rudder_limt_rad = 0.4",
            "rudder_limt_rad",
        ),
        (
            "rudder_limit_rad = 0.4",
            "rudder_limit_rad = 0.9",
            "outside (0, 0.7]",
        ),
        ("[yaw_damper]", "[yaw_dampr]", "key `yaw_dampr`"),
    ] {
        let bad = write_deployment(&dir, "bad.toml", &text.replace(from, to));
        let out = skybus().arg("check").arg(&bad).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{to}: {err}");
        assert!(
            err.contains("bad.toml") && err.contains(needle),
            "{to}: {err}"
        );
        if to.starts_with("[yaw_dampr]") {
            assert!(
                err.contains("yaw_damper") && err.contains("roll_autopilot"),
                "the fix lists the bundles' sections: {err}"
            );
        }
    }
    // Lockstep: both bundles score the recording; the damper flew the section's limit.
    let out = run_ok(
        skybus()
            .args(["run", "--lockstep", "--json", "--duration", "3", "--out"])
            .arg(dir.join("lockstep"))
            .arg(&cfg),
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let y = &r["yaw_damper"];
    assert_eq!(y["commands"], 300, "{r}");
    assert_eq!(y["rudder_limit_rad"], 0.4, "{y}");
    assert!(y["max_rudder_rad"].as_f64().unwrap() <= 0.4, "{y}");
    assert!(
        r["flight"].is_object(),
        "the flight bundle scored its part: {r}"
    );
    // A real run: the same section in report.json and in report.txt.
    run_ok(
        skybus()
            .args(["run", "--quiet", "--duration", "3", "--out"])
            .arg(dir.join("run"))
            .arg(&cfg),
    );
    let r = report(&dir.join("run"));
    assert!(
        r["yaw_damper"]["commands"].as_u64().unwrap() > 250,
        "{}",
        r["yaw_damper"]
    );
    // The real run's recording replays (bit for bit up to its first miss, if it had one).
    assert_replays(&dir.join("run"));
    let txt = std::fs::read_to_string(dir.join("run/report.txt")).unwrap();
    assert!(
        txt.contains("yaw damper:") && txt.contains("of 0.40"),
        "{txt}"
    );
}

/// A user service that refuses its params stops the start: its own error, then one line of the
/// launcher's naming the services stopped because of it, and nothing from those.
#[test]
fn a_failed_start_prints_the_one_real_error_and_which_services_it_stopped() {
    let _turn = exclusive();
    let damper = workspace_bin("yaw-damper");
    let dir = scratch("component-failed-start");
    let cfg = example_deployment(&dir, &damper, "");
    let text = std::fs::read_to_string(&cfg).unwrap().replace(
        "params = { gain = 0.8, washout_s = 2.0 }",
        "params = { gain = 0.8 }",
    );
    let cfg = write_deployment(&dir, "bad-params.toml", &text);
    let out = skybus()
        .args(["run", "--quiet", "--duration", "2", "--out"])
        .arg(&dir)
        .arg(&cfg)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 2, "the real error and one line: {err}");
    assert!(
        lines[0].contains("yaw-damper") && lines[0].contains("missing field `washout_s`"),
        "{err}"
    );
    assert!(
        lines[1].contains("did not become ready")
            && lines[1].contains("stopped 4 other service(s)")
            && lines[1].contains("roll-autopilot"),
        "{err}"
    );
}

/// The relay pipeline as one service whose three tasks are a task group: one thread steps
/// source, filter and sink each millisecond, the filter and sink right after their producers
/// (each still under its own LET), so only a round skipped whole can lose a token.
#[test]
fn a_task_group_runs_a_pipeline_on_one_thread() {
    let _turn = exclusive();
    let relay = workspace_bin("relay");
    let dir = scratch("component-group");
    let mut s = String::from(
        "name = \"grouped\"\ncores = [0, 1]\nduration_s = 3\nseed = 1\nbase_tick_us = 100\n\
         [exec]\nrealtime = \"auto\"\n",
    );
    s += &format!(
        "[[service]]\nname = \"pipeline\"\nbinary = \"{}\"\n",
        relay.display()
    );
    // Listed out of order: the group runs them by release.
    for (i, (kind, offset, input, output)) in [
        ("relay-sink", 200, Some("pipe.b"), None),
        ("relay-source", 0, None, Some("pipe.a")),
        ("relay", 100, Some("pipe.a"), Some("pipe.b")),
    ]
    .into_iter()
    .enumerate()
    {
        s += &relay_task(
            i,
            kind,
            &format!("period_us = 1000\ndeadline_us = 100\noffset_us = {offset}\nwcet_us = 30\ncore = 0\ngroup = \"pipe\""),
            (input, output),
        );
    }
    s += "[[chain]]\nname = \"pipeline\"\ntopics = [\"pipe.a\", \"pipe.b\"]\n[record]\ntopics = []\n";
    let cfg = write_deployment(&dir, "grouped.toml", &s);
    let check = run_ok(skybus().args(["check", "--json"]).arg(&cfg));
    let c: serde_json::Value = serde_json::from_slice(&check.stdout).unwrap();
    let text = c.to_string();
    assert!(
        text.contains("\"wcet_before_ns\":60000"),
        "the sink waits for two budgets: {text}"
    );
    let out = run_ok(
        skybus()
            .args(["run", "--quiet", "--json", "--out"])
            .arg(&dir)
            .arg(&cfg),
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let (sink, source, filter) = (task(&r, "t0"), task(&r, "t1"), task(&r, "t2"));
    let thread = |t: &serde_json::Value| t["threads"][0].as_u64().unwrap();
    assert!(thread(&sink) != 0);
    assert_eq!(thread(&sink), thread(&source), "{sink}\n{source}");
    assert_eq!(thread(&sink), thread(&filter));
    for t in [&sink, &source, &filter] {
        assert_eq!(t["group"], "pipeline/pipe", "{t}");
        assert_eq!(t["priority"], sink["priority"]);
    }
    let received = sink["counters"]["received"].as_u64().unwrap();
    let lost = sink["counters"]["lost"].as_u64().unwrap();
    assert!(received > 2_500, "{sink}");
    // Only a round skipped whole (the host stalled the thread past a period) loses a token.
    assert!(
        lost <= source["skipped"].as_u64().unwrap(),
        "{sink}\n{source}"
    );
    // The sink reads the source's token the microseconds after it was made, not one phase
    // step (200 µs) later: a median of 100 µs would take a stall in every other round.
    let e2e = sink["histograms"]["e2e"]["p50"].as_f64().unwrap();
    assert!(e2e < 100.0, "{e2e} µs: {sink}");
    // The chain's interval knows the sink may read as soon as its group's round starts.
    let chain = &r["chains"][0];
    assert_eq!(chain["analytical"]["age_min_us"], 200.0, "{chain}");
    assert_eq!(chain["analytical"]["bound_min_us"], 0.0, "{chain}");
    assert!(chain["e2e_us"]["p50"].as_f64().unwrap() < 100.0, "{chain}");
}

/// An awaited input (`await_inputs`): a filter whose producer was held (SIGSTOP) until 10 ms
/// past its LET still forwards the token the timeline says at that release, by waiting for it
/// within its own deadline; without it, the filter's release finds nothing new, and its queuing
/// port forwards the late token at its next release, a period late and stamped with the
/// logical time of the release that was due to forward it (never as on time): the sink gets
/// every token either way, only later. 100 ms periods and about 20 ms of slack either side: a
/// platform stall of 10 ms (or the launcher's 5 ms tick, which sends the signals) changes
/// neither outcome.
#[test]
fn an_awaited_input_waits_for_a_late_producers_token() {
    let _turn = exclusive();
    let relay = workspace_bin("relay");
    let dir = scratch("component-await");
    let deployment = |awaited: bool| {
        let mut s = String::from(
            "name = \"awaited\"\ncores = [0, 1]\nduration_s = 3\nseed = 1\nbase_tick_us = 100\n\
             [exec]\nrealtime = \"auto\"\n",
        );
        for (i, (name, kind, core, offset, input, output)) in [
            ("source", "relay-source", 0, 0, None, Some("pipe.a")),
            ("filter", "relay", 1, 20_000, Some("pipe.a"), Some("pipe.b")),
            ("sink", "relay-sink", 0, 60_000, Some("pipe.b"), None),
        ]
        .into_iter()
        .enumerate()
        {
            let let_us = if i == 0 { 20_000 } else { 40_000 };
            s += &format!(
                "[[service]]\nname = \"{name}\"\nbinary = \"{}\"\n",
                relay.display()
            );
            s += &relay_task(
                i,
                kind,
                &format!(
                    "period_us = 100000\ndeadline_us = {let_us}\noffset_us = {offset}\nwcet_us = 1000\n\
                     core = {core}\nawait_inputs = {awaited}"
                ),
                (input, output),
            );
        }
        s + "[record]\ntopics = []\n"
    };
    let fly = |awaited: bool| {
        let cfg = write_deployment(&dir, &format!("await-{awaited}.toml"), &deployment(awaited));
        let out = run_ok(
            skybus()
                .args([
                    "run",
                    "--quiet",
                    "--json",
                    "--inject",
                    "stop:source:0.08@0.95",
                    "--out",
                ])
                .arg(dir.join(format!("out-{awaited}")))
                .arg(&cfg),
        );
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let with = fly(true);
    assert!(
        task(&with, "t0")["misses"].as_u64().unwrap() >= 1,
        "the stop made no miss"
    );
    let p = topic(&with, "pipe.a");
    assert!(p["awaited"].as_u64().unwrap() >= 1, "{p}");
    assert_eq!(p["await_missed"], 0, "{p}");
    assert_eq!(
        task(&with, "t2")["counters"]["lost"],
        0,
        "{}",
        task(&with, "t2")
    );
    assert_eq!(task(&with, "t1")["own_misses"], 0, "{}", task(&with, "t1"));
    let e2e_max_ms =
        |r: &serde_json::Value| task(r, "t2")["histograms"]["e2e"]["max"].as_f64().unwrap() / 1e3;
    assert!(e2e_max_ms(&with) < 100.0, "{}", task(&with, "t2"));
    let without = fly(false);
    assert_eq!(topic(&without, "pipe.a")["awaited"], 0);
    let sink = task(&without, "t2");
    assert_eq!(sink["counters"]["lost"], 0, "{sink}");
    assert!(
        e2e_max_ms(&without) >= 100.0,
        "no token was a period late: {sink}"
    );
    let filter_out = topic(&without, "pipe.b");
    assert_eq!(filter_out["rejected"], 0, "{filter_out}");
}

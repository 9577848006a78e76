//! The open component model, tested with services written outside skybus: the crates under
//! `examples/`, built here by cargo against the skybus library by path, as a user would.
//!
//! - `examples/yaw-damper` defines its own message type and task kind; its binary describes
//!   itself, `check` wires it like a built-in, `run` flies it, restarts it after a kill and
//!   reports it.
//! - `examples/bad-yaw-reader` declares the same type name with another layout: `check` refuses
//!   the wiring across the two crates, naming both sides.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Duration;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Builds an example crate (once per test binary) and returns its binary. A target directory of
/// its own: the outer `cargo test` holds the lock on `target/` while tests run.
fn example(name: &str) -> PathBuf {
    static BUILT: OnceLock<std::sync::Mutex<()>> = OnceLock::new();
    let _one = BUILT
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    let target = Path::new(ROOT).join("target").join("examples");
    let bin = target.join("release").join(name);
    let out = std::process::Command::new(env!("CARGO"))
        .args(["build", "--release", "--quiet", "--manifest-path"])
        .arg(
            Path::new(ROOT)
                .join("examples")
                .join(name)
                .join("Cargo.toml"),
        )
        .env("CARGO_TARGET_DIR", &target)
        .output()
        .expect("run cargo");
    assert!(
        out.status.success(),
        "building examples/{name} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(bin.exists(), "{} was not built", bin.display());
    bin
}

/// The example deployment with its binary path pointing at the test-built binary.
fn example_deployment(dir: &Path, damper: &Path, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(Path::new(ROOT).join("examples/yaw-damper/yaw-damper.toml"))
        .unwrap()
        .replace(
            "binary = \"target/release/yaw-damper\"",
            &format!("binary = \"{}\"", damper.display()),
        );
    write_deployment(dir, "yaw.toml", &(text + extra))
}

#[test]
fn a_binary_from_another_crate_describes_itself() {
    let bin = example("yaw-damper");
    let out = std::process::Command::new(&bin)
        .arg("--describe")
        .output()
        .unwrap();
    assert!(out.status.success());
    let m: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let kinds = m["kinds"].as_array().unwrap();
    assert_eq!(kinds.len(), 1);
    assert_eq!(kinds[0]["name"], "yaw-damper");
    let ports = kinds[0]["ports"].as_array().unwrap();
    let state = ports.iter().find(|p| p["name"] == "state").unwrap();
    assert_eq!(state["dir"], "in");
    assert_eq!(state["type_name"], "skybus.AircraftState.v1");
    let cmd = ports.iter().find(|p| p["name"] == "command").unwrap();
    assert_eq!(cmd["dir"], "out");
    assert_eq!(cmd["type_name"], "example.YawDamperCommand.v1");
    // Header (40 bytes) then two f64: what a C or Python reader would lay out by hand.
    assert_eq!(
        (cmd["size"].as_u64(), cmd["align"].as_u64()),
        (Some(56), Some(8))
    );
    let fields: Vec<(String, u64, String)> = cmd["fields"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            (
                f["name"].as_str().unwrap().to_string(),
                f["offset"].as_u64().unwrap(),
                f["type"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    assert_eq!(fields[0], ("header.seq".into(), 0, "u64".into()));
    assert_eq!(fields[4], ("header.flags".into(), 32, "u32".into()));
    assert_eq!(fields[6], ("rudder_rad".into(), 40, "f64".into()));
    assert_eq!(
        fields[7],
        ("washed_yaw_rate_rad_s".into(), 48, "f64".into())
    );
}

#[test]
fn a_user_service_is_checked_run_restarted_and_reported_like_a_built_in() {
    let _turn = RUNS.lock().unwrap_or_else(|e| e.into_inner());
    let damper = example("yaw-damper");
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
    let damper = example("yaw-damper");
    let bad = example("bad-yaw-reader");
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
    let _turn = RUNS.lock().unwrap_or_else(|e| e.into_inner());
    let damper = example("yaw-damper");
    let dir = scratch("component-lockstep");
    let with = example_deployment(&dir, &damper, "");
    // The same flight loop without the damper, which nothing reads: in one process.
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
    assert_eq!(r["mode"], "lockstep-processes");
    // 4 s: plant, imu, filter at 1 kHz, autopilot and damper at 100 Hz.
    assert_eq!(r["releases"], 3 * 4000 + 2 * 400);
    run_ok(
        skybus()
            .args(["run", "--lockstep", "--duration", "4", "--out"])
            .arg(&inproc)
            .arg(&without),
    );
    // The user's topic was recorded in lockstep too, at every one of its releases.
    assert_eq!(record(&procs, "yaw.damper").len(), 400);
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
            "[[service]]\nname = \"{name}\"\nbinary = \"{}\"\n[[service.task]]\nname = \"t{i}\"\n\
             kind = \"{kind}\"\nperiod_us = 10000\ndeadline_us = 2000\noffset_us = {offset}\nwcet_us = 100\ncore = {core}\n",
            relay.display()
        );
        if let Some(t) = input {
            s += &format!("inputs = {{ in = \"{t}\" }}\n");
        }
        if let Some(t) = output {
            s += &format!("outputs = {{ out = \"{t}\" }}\n");
        }
    }
    s + "[[chain]]\nname = \"pipeline\"\ntopics = [\"pipe.a\", \"pipe.b\"]\n[record]\ntopics = [\"pipe.b\"]\n"
}

#[test]
fn a_deployment_of_user_binaries_only_gets_the_generic_report() {
    let _turn = RUNS.lock().unwrap_or_else(|e| e.into_inner());
    let relay = example("relay");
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
    let pipe = r["topics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["name"] == "pipe.b")
        .unwrap();
    assert!(pipe["published"].as_u64().unwrap() > 100, "{pipe}");
    assert!(dir.join("record/pipe.b.csv").exists());
    // A flight bundle's table is still known (and checked) by name; a misspelt one is refused.
    let with_imu = write_deployment(
        &dir,
        "imu.toml",
        &relay_pipeline(&relay, "[imu]\nbias_deg_s = 0.1\n"),
    );
    run_ok(skybus().arg("check").arg(&with_imu));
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
    let bad = write_deployment(
        &dir,
        "bad.toml",
        &relay_pipeline(&relay, "[imu]\nbias_deg_s = \"x\"\n"),
    );
    let out = skybus().arg("check").arg(&bad).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bad.toml") && err.contains("key `imu`"),
        "{err}"
    );
}

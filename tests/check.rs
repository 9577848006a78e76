//! `skybus check`: accepts the default deployment with response times checked by hand, refuses
//! an unschedulable one naming the task and the numbers, and rejects malformed files clearly.

use crate::common::*;

#[test]
fn check_accepts_default_with_hand_computed_response_times() {
    let _turn = shared();
    let out = run_ok(skybus().args(["check", "--json"]));
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let verdict = |name: &str| {
        s["cores"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|c| c["tasks"].as_array().unwrap().iter())
            .find(|t| t["name"] == name)
            .cloned()
            .unwrap()
    };
    // Core 0: filter (C=50, T=1000) above autopilot (C=200, T=10000):
    //   R_filter = 50; R_autopilot = 200 + ceil(250/1000)·50 = 250 µs.
    // Core 1: gyro (C=50, T=1000) above plant (C=100, T=1000) by name tie-break:
    //   R_gyro = 50; R_plant = 100 + ceil(150/1000)·50 = 150 µs.
    for (name, wcrt_us, prio) in [
        ("filter", 50, 80),
        ("autopilot", 250, 79),
        ("gyro", 50, 80),
        ("plant", 150, 79),
    ] {
        let v = verdict(name);
        assert_eq!(v["wcrt_ns"], wcrt_us * 1000, "{name}: {v}");
        assert_eq!(v["priority"], prio, "{name}");
        assert_eq!(v["schedulable"], true);
    }
    let text = String::from_utf8(run_ok(skybus().arg("check")).stdout).unwrap();
    assert!(
        text.contains("SCHEDULABLE") && text.contains("autopilot"),
        "{text}"
    );
    // The identifier's batch and the stability re-analysis are background tasks: outside the
    // analysis (their 1.5 s and 2 ms budgets delay no real-time task), listed as such.
    let analysed: Vec<_> = s["cores"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|c| c["tasks"].as_array().unwrap().iter())
        .map(|t| t["name"].as_str().unwrap().to_string())
        .collect();
    for bg in ["identifier", "stability"] {
        assert!(!analysed.contains(&bg.to_string()), "{bg} is in the RTA");
        assert!(text.contains(&format!("background: {bg} ")), "{text}");
    }
    // The astro sensor (C=200, T=500000) is above the INS corrector (same period, name order):
    //   R_astro = 200 + 50·⌈R/1000⌉ + 200·⌈R/10000⌉ + 300·⌈R/20000⌉ = 750 µs;
    // and the INS corrector is the lowest real-time task on core 0:
    //   R = 500 + 50·⌈R/1000⌉ + 200·⌈R/10000⌉ + 300·⌈R/20000⌉ + 200·⌈R/500000⌉
    //     = 1250 → 1300 → 1300 µs.
    assert_eq!(verdict("astro")["wcrt_ns"], 750_000);
    assert_eq!(verdict("ins")["wcrt_ns"], 1_300_000);
    // Core 1, deadline-monotonic: gyro (50/1000), plant (100/1000), detectors (C=200, D=10000),
    // ship (C=200, D=20000) above the longitudinal plant (C=100, D=50000):
    //   R = 100 + 50·⌈R/1000⌉ + 100·⌈R/1000⌉ + 200·⌈R/100000⌉ + 200·⌈R/20000⌉ = 650 µs.
    assert_eq!(verdict("longitudinal")["wcrt_ns"], 650_000);
    assert_eq!(verdict("longitudinal")["priority"], 76);
}

#[test]
fn check_and_run_refuse_an_unschedulable_deployment() {
    let _turn = shared();
    let dir = scratch("unsched");
    // Core 0: filter C=600/T=1000, autopilot C=5000/T=10000. By hand:
    //   R = 5000 → 5000 + 5·600 = 8000 → 5000 + 8·600 = 9800 → 5000 + 10·600 = 11000 > 10000.
    let text = default_toml()
        .replace("wcet_us = 50\ncore = 0", "wcet_us = 600\ncore = 0")
        .replace("wcet_us = 200\ncore = 0", "wcet_us = 5000\ncore = 0");
    let cfg = write_deployment(&dir, "unsched.toml", &text);
    let check = skybus().arg("check").arg(&cfg).output().unwrap();
    let run = skybus()
        .args(["run", "--quiet", "--out"])
        .arg(&dir)
        .arg(&cfg)
        .output()
        .unwrap();
    for (what, out) in [("check", check), ("run", run)] {
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{what}: {err}");
        assert!(
            err.contains("`autopilot`")
                && err.contains("at least 11000.0 µs")
                && err.contains("deadline 10000 µs"),
            "{what}: {err}"
        );
        assert!(err.contains("unsched.toml"), "{what} names the file: {err}");
    }
    assert!(
        !dir.join("report.json").exists(),
        "a refused run starts nothing"
    );
}

#[test]
fn malformed_deployments_name_file_key_and_fix() {
    let _turn = shared();
    let dir = scratch("malformed");
    let base = default_toml();
    let cases: Vec<(&str, String, &[&str])> = vec![
        (
            "unknown-key",
            base.replace("seed = 42", "seed = 42\nsed = 1"),
            &["key `sed`", "is not a key of a deployment"],
        ),
        (
            "wrong-type",
            base.replace("duration_s = 20.0", "duration_s = \"long\""),
            &["duration_s"],
        ),
        (
            "period-zero",
            base.replacen("period_us = 1000", "period_us = 0", 1),
            &["period_us", "period 0"],
        ),
        (
            "deadline",
            base.replacen(
                "period_us = 1000",
                "period_us = 1000\ndeadline_us = 2000",
                1,
            ),
            &["deadline_us", "> period", "fix:"],
        ),
        (
            "core",
            base.replacen("core = 1", "core = 7", 1),
            &["core", "not in cores", "fix:"],
        ),
        (
            "bad-cpu",
            base.replace("cores = [0, 1]", "cores = [0, 64]"),
            &["cores[1]", "does not exist"],
        ),
        (
            "two-writers",
            base.replace(
                "outputs = { gyro = \"imu.gyro\" }",
                "outputs = { gyro = \"gyro.filtered\" }",
            ),
            &["single-writer", "gyro.filtered"],
        ),
        (
            "no-writer",
            base.replace(
                "inputs = { raw = \"imu.gyro\" }",
                "inputs = { raw = \"imu.raw\" }",
            ),
            &["nobody writes topic `imu.raw`", "inputs.raw"],
        ),
        (
            "unwired",
            base.replace("inputs = { raw = \"imu.gyro\" }\n", ""),
            &["inputs.raw", "not wired"],
        ),
        (
            "wrong-type-topic",
            base.replace(
                "inputs = { raw = \"imu.gyro\" }",
                "inputs = { raw = \"aircraft.state\" }",
            ),
            &[
                "carries `skybus.AircraftState.v1`",
                "reads `skybus.GyroSample.v1`",
            ],
        ),
    ];
    for (name, text, needles) in cases {
        let cfg = write_deployment(&dir, &format!("{name}.toml"), &text);
        let out = skybus().arg("check").arg(&cfg).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(
            err.contains(&format!("{name}.toml")),
            "{name}: error names the file: {err}"
        );
        for n in needles {
            assert!(err.contains(n), "{name}: expected `{n}` in: {err}");
        }
    }
}

#[test]
fn a_bad_aircraft_file_is_refused_naming_the_key() {
    let _turn = shared();
    let dir = scratch("bad-aircraft");
    let aircraft = skybus_flight::DEFAULT_AIRCRAFT.replacen("mx_omega_x = -", "mx_omega_x = ", 1);
    std::fs::write(dir.join("plane.toml"), aircraft).unwrap();
    let text = default_toml().replace(
        "file = \"embedded:heavy-transport\"",
        "file = \"plane.toml\"",
    );
    let cfg = write_deployment(&dir, "d.toml", &text);
    let out = skybus().arg("check").arg(&cfg).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("plane.toml") && err.contains("mx_omega_x"),
        "{err}"
    );
}

#[test]
fn a_bank_command_the_aircraft_cannot_fly_is_refused_by_the_design_check() {
    let _turn = shared();
    let dir = scratch("bad-bank");
    // A rudder too small for the 30° turn's trim.
    let aircraft = skybus_flight::DEFAULT_AIRCRAFT.replacen(
        "rudder_max_deg = 25.0",
        "rudder_max_deg = 0.2",
        1,
    );
    std::fs::write(dir.join("plane.toml"), aircraft).unwrap();
    let text = default_toml().replace(
        "file = \"embedded:heavy-transport\"",
        "file = \"plane.toml\"",
    );
    let cfg = write_deployment(&dir, "small-rudder.toml", &text);
    let check = skybus().arg("check").arg(&cfg).output().unwrap();
    let run = skybus()
        .args(["run", "--quiet", "--out"])
        .arg(dir.join("out"))
        .arg(&cfg)
        .output()
        .unwrap();
    for (cmd, out) in [("check", check), ("run", run)] {
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{cmd}: {err}");
        assert!(
            err.contains("small-rudder.toml")
                && err.contains("scenario.bank_step[1].bank_deg")
                && err.contains("of rudder"),
            "{cmd}: {err}"
        );
    }
    assert!(
        !dir.join("out").join("report.json").exists(),
        "nothing flew"
    );
    // The fix names the largest bank that passes, as a `--set`; and it does pass.
    let out = skybus().arg("check").arg(&cfg).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let set = err
        .split("--set ")
        .nth(1)
        .and_then(|r| r.split(')').next())
        .unwrap_or_else(|| panic!("no --set in the fix: {err}"));
    assert!(set.starts_with("scenario.bank_step.1.bank_deg="), "{set}");
    let largest: f64 = set.split('=').nth(1).unwrap().parse().unwrap();
    assert!(largest > 0.0 && largest < 30.0, "{largest}");
    assert!(err.contains(&format!("|bank| ≤ {largest:.1}°")), "{err}");
    let out = skybus()
        .arg("check")
        .arg(&cfg)
        .args(["--set", set])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "the suggested value passes: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    // A little more than it does not.
    let more = format!("scenario.bank_step.1.bank_deg={}", largest + 0.2);
    let out = skybus()
        .arg("check")
        .arg(&cfg)
        .args(["--set", &more])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{more}");
    // A slew faster than half the roll rate full aileron gives.
    let text = default_toml().replace(
        "bank_command_rate_deg_s = 15.0",
        "bank_command_rate_deg_s = 45.0",
    );
    let cfg = write_deployment(&dir, "fast-slew.toml", &text);
    let out = skybus().arg("check").arg(&cfg).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("roll_autopilot.bank_command_rate_deg_s"),
        "{err}"
    );
    let set = err
        .split("--set ")
        .nth(1)
        .and_then(|r| r.split(')').next())
        .unwrap_or_else(|| panic!("no --set in the fix: {err}"));
    let out = skybus()
        .arg("check")
        .arg(&cfg)
        .args(["--set", set])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{set} passes: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    // An override that names no value of the file is refused by name.
    let out = skybus()
        .arg("check")
        .arg(&cfg)
        .args(["--set", "roll_autopilot.no_such.key=1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("(--set)") && err.contains("roll_autopilot.no_such.key"),
        "{err}"
    );
    // A degraded mode that would never (or at once, by a negative time) disengage.
    for bad in ["-1.0", "nan", "1e9"] {
        let text = default_toml().replace(
            "disengage_after_ms = 250.0",
            &format!("disengage_after_ms = {bad}"),
        );
        let cfg = write_deployment(&dir, "disengage.toml", &text);
        let out = skybus().arg("check").arg(&cfg).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.code(),
            Some(2),
            "a malformed deployment: {bad}: {err}"
        );
        assert!(
            err.contains("roll_autopilot.disengage_after_ms") && err.contains("disengage.toml"),
            "{bad}: {err}"
        );
    }
}

/// `check --propose-offsets` phase-aligns the gyro-to-surface chain of the default deployment:
/// the proposal, written into the deployment file, passes `check` and shows the age it promised.
#[test]
fn proposed_offsets_shorten_the_chain_and_check_accepts_them() {
    let _turn = shared();
    let dir = scratch("propose");
    // `check --propose-offsets --json [extra…]`, which must succeed.
    let propose = |extra: &[&std::ffi::OsStr]| -> serde_json::Value {
        let out = skybus()
            .args(["check", "--propose-offsets", "--json"])
            .args(extra)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let p = propose(&[]);
    let chain = p["chains"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["chain"] == "gyro-to-surface")
        .unwrap_or_else(|| panic!("{p}"))
        .clone();
    let before = chain["before"]["age_max_us"].as_f64().unwrap();
    let after = chain["after"]["age_max_us"].as_f64().unwrap();
    assert_eq!(before, 12_000.0, "{chain}");
    // imu, filter, autopilot: each LET its WCRT + 100 µs, to the 100 µs tick; well under 2 ms.
    assert!(after < 2_000.0 && after > 300.0, "{chain}");
    let changes = p["changes"].as_array().unwrap();
    assert!(!changes.is_empty(), "{p}");

    // Apply it to the default deployment's text and check that.
    let mut doc: toml::Table = toml::from_str(&default_toml()).unwrap();
    for c in changes {
        let services = doc["service"].as_array_mut().unwrap();
        let svc = services
            .iter_mut()
            .find(|s| s["name"].as_str() == c["service"].as_str())
            .unwrap();
        let task = svc["task"]
            .as_array_mut()
            .unwrap()
            .iter_mut()
            .find(|t| t["name"].as_str() == c["task"].as_str())
            .unwrap()
            .as_table_mut()
            .unwrap();
        task.insert(
            "offset_us".into(),
            toml::Value::Integer(c["offset_us"].as_i64().unwrap()),
        );
        task.insert(
            "deadline_us".into(),
            toml::Value::Integer(c["deadline_us"].as_i64().unwrap()),
        );
    }
    let cfg = write_deployment(&dir, "aligned.toml", &toml::to_string(&doc).unwrap());
    let out = skybus().arg("check").arg(&cfg).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = text
        .lines()
        .find(|l| l.starts_with("chain gyro-to-surface:"))
        .unwrap_or_else(|| panic!("{text}"));
    assert!(
        line.contains(&format!("–{after:.1} µs by the timeline")),
        "{line} vs {after}"
    );
    // Proposing again on the aligned deployment changes nothing.
    let again = propose(&[cfg.as_os_str()]);
    assert_eq!(again["changes"].as_array().unwrap().len(), 0, "{again}");
    // Offsets only: the LETs stay, so the chain stays 12 ms (its stages are aligned already).
    let kept = propose(&["--keep-lets".as_ref()]);
    let c = kept["chains"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["chain"] == "gyro-to-surface")
        .unwrap();
    assert_eq!(c["after"]["age_max_us"].as_f64(), Some(12_000.0), "{kept}");
}

/// Every built-in service binary answers `--describe` with its manifest, as a user's binary
/// does: every kind of the flight bundle (each binary hosts any of them in a stepped run), the
/// ports the library declares, each with a layout whose fields lie inside the message in
/// increasing order (what a foreign reader lays out by hand), and the bundle with its sections.
#[test]
fn every_built_in_service_binary_describes_its_kind() {
    let _turn = shared();
    use skybus_flight::kinds::PortDir;
    use skybus_flight::TaskKind;
    let dir = std::path::Path::new(env!("CARGO_BIN_EXE_skybus"))
        .parent()
        .unwrap()
        .to_path_buf();
    for binary in TaskKind::ALL {
        let name = format!("skybus-{}", binary.name());
        let out = std::process::Command::new(dir.join(&name))
            .arg("--describe")
            .output()
            .unwrap();
        assert!(out.status.success(), "{name} --describe");
        let m: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
        assert_eq!(m["bundle"]["name"], "flight", "{name}");
        let sections: Vec<&str> = m["bundle"]["sections"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["name"].as_str().unwrap())
            .collect();
        assert!(
            sections.contains(&"aircraft") && sections.contains(&"roll_autopilot"),
            "{sections:?}"
        );
        let kinds = m["kinds"].as_array().unwrap();
        assert_eq!(kinds.len(), TaskKind::ALL.len(), "{m}");
        for kind in TaskKind::ALL {
            let k = kinds
                .iter()
                .find(|k| k["name"] == kind.name())
                .unwrap_or_else(|| panic!("{name}: no kind {}", kind.name()));
            let ports = k["ports"].as_array().unwrap();
            assert_eq!(ports.len(), kind.ports().len(), "{}: {m}", kind.name());
            for (p, spec) in ports.iter().zip(kind.ports()) {
                let layout = spec.msg.layout();
                assert_eq!(p["name"], spec.name);
                let dir = if spec.dir == PortDir::In { "in" } else { "out" };
                assert_eq!(p["dir"], dir, "{}.{}", kind.name(), spec.name);
                assert_eq!(p["type_name"], layout.type_name.as_str());
                let size = p["size"].as_u64().unwrap();
                assert_eq!(size, layout.size as u64);
                let mut end = 0;
                for f in p["fields"].as_array().unwrap() {
                    let offset = f["offset"].as_u64().unwrap();
                    assert!(offset >= end, "{}.{}: {f} overlaps", kind.name(), spec.name);
                    let t = f["type"].as_str().unwrap();
                    let (scalar, n) = match t.split_once('[') {
                        Some((s, n)) => (s, n.trim_end_matches(']').parse::<u64>().unwrap()),
                        None => (t, 1),
                    };
                    let bytes: u64 = scalar[1..].parse::<u64>().unwrap() / 8;
                    end = offset + bytes * n;
                }
                assert!(
                    end <= size,
                    "{}.{}: fields end at {end} > {size}",
                    kind.name(),
                    spec.name
                );
            }
        }
    }
}

/// A `[[chain]]` must be a path a sample can take: each topic after the first written by a task
/// that reads the one before. One that is not is refused, naming the break and what the two
/// topics are joined to; `check --json` gives every chain's data age and interval.
#[test]
fn a_chain_that_is_not_a_path_is_refused_and_check_json_gives_every_chains_interval() {
    let _turn = shared();
    let dir = scratch("chain-path");
    let broken = default_toml().replace(
        "topics = [\"imu.gyro\", \"gyro.filtered\", \"surface.cmd\"]",
        "topics = [\"imu.gyro\", \"surface.cmd\"]",
    );
    assert_ne!(
        broken,
        default_toml(),
        "the default has the gyro-to-surface chain"
    );
    let cfg = write_deployment(&dir, "broken.toml", &broken);
    let out = skybus().arg("check").arg(&cfg).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("broken.toml")
            && err.contains("not a path")
            && err.contains("no task reads `imu.gyro` and writes `surface.cmd`")
            && err.contains("roll-autopilot/autopilot"),
        "{err}"
    );
    let cfg = write_deployment(&dir, "good.toml", &default_toml());
    let out = run_ok(skybus().args(["check", "--json"]).arg(&cfg));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let c = &v["chains"][0];
    assert_eq!(c["name"], "gyro-to-surface", "{v}");
    assert_eq!(c["topics"][1], "gyro.filtered");
    let i = &c["interval"];
    let (lo, hi) = (
        i["bound_min_us"].as_f64().unwrap(),
        i["bound_max_us"].as_f64().unwrap(),
    );
    assert!(
        lo <= i["age_min_us"].as_f64().unwrap() && i["age_max_us"].as_f64().unwrap() <= hi,
        "{i}"
    );
    // The schedule is still there, beside the chains.
    assert!(v["cores"].is_array(), "{v}");
}

/// The low-latency profile's chain, measured along its declared path (the autopilot's output
/// carries the filtered rate's origin, not the older attitude's), lies in the interval `check`
/// derives from the timeline: its median always, its tail where the run missed nothing.
#[test]
fn the_low_latency_chain_is_measured_along_its_path_inside_its_interval() {
    let _turn = exclusive();
    let dir = scratch("chain-low-latency");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("config/low-latency.toml"))
        .unwrap()
        .replace(
            "file = \"aircraft/heavy-transport.toml\"",
            "file = \"embedded:heavy-transport\"",
        );
    let cfg = write_deployment(&dir, "low-latency.toml", &text);
    run_ok(
        skybus()
            .args(["run", "--quiet", "--duration", "5", "--out"])
            .arg(&dir)
            .arg(&cfg),
    );
    let r = report(&dir);
    let c = &r["chains"][0];
    let (lo, hi) = (
        c["analytical"]["bound_min_us"].as_f64().unwrap(),
        c["analytical"]["bound_max_us"].as_f64().unwrap(),
    );
    let e = &c["e2e_us"];
    let p50 = e["p50"].as_f64().unwrap();
    assert!(e["count"].as_u64().unwrap() > 400, "{c}");
    assert!(
        lo <= p50 && p50 <= hi,
        "p50 {p50} µs outside {lo}–{hi}: {c}"
    );
    let missed: u64 = r["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["misses"].as_u64().unwrap() + t["skipped"].as_u64().unwrap())
        .sum();
    if missed == 0 && r["platform"]["max_stall_us"].as_f64().unwrap() < 50.0 {
        let p99 = e["p99"].as_f64().unwrap();
        assert!(
            p99 <= hi,
            "p99 {p99} µs above {hi} in a run without misses or stalls: {c}"
        );
    }
}

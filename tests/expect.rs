//! `[[expect]]` rules and JUnit results: a deployment declares what its run must show (a
//! recorded field over a logical window, a topic's counter, any value of the report); the run
//! checks them afterwards, prints them, and with `--junit FILE` writes JUnit XML with a test
//! case per expectation and per task's deadlines. `junitparser`, a reader nobody here wrote,
//! reads the file back.

use crate::common::*;

/// The default deployment with two rules that hold, one counter and one rule that fails.
fn with_expectations() -> String {
    default_toml()
        + r#"
[[expect]]
name = "wings level before the capture"
topic = "aircraft.state"
field = "bank_rad"
from_s = 0.0
to_s = 1.9
within = { value = 0.0, tolerance = 0.02 }

[[expect]]
topic = "imu.gyro"
counter = "rejected"
equals = 0

[[expect]]
name = "the bank stays under 0.1 rad (it does not: the capture starts at 2 s)"
topic = "aircraft.state"
field = "bank_rad"
from_s = 3.0
max = 0.1
"#
}

fn junit(dir: &std::path::Path, file: &std::path::Path) -> serde_json::Value {
    let out = std::process::Command::new(python())
        .arg(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/read_junit.py"))
        .arg(file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}: {}",
        dir.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn a_run_checks_its_expectations_and_writes_junit_that_an_independent_reader_reads() {
    let _turn = exclusive();
    let dir = scratch("expect-run");
    let cfg = write_deployment(&dir, "d.toml", &with_expectations());
    let xml = dir.join("results.xml");
    let out = skybus()
        .args(["run", "--quiet", "--duration", "4", "--out"])
        .arg(&dir)
        .arg("--junit")
        .arg(&xml)
        .arg(&cfg)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(1),
        "a failed expectation fails the run: {text}"
    );
    assert!(text.contains("EXPECTATIONS 2 of 3 hold"), "{text}");
    let r = report(&dir);
    let e = r["expectations"].as_array().unwrap();
    assert_eq!(e.len(), 3);
    assert_eq!(e[0]["passed"], true, "{}", e[0]);
    // A sample per ms of the 1.9 s, but for the plant's releases the report counts as lost (a
    // platform stall, a late start).
    let plant = task(&r, "plant");
    let lost: u64 = ["misses", "skipped", "late_start"]
        .iter()
        .map(|k| plant[*k].as_u64().unwrap())
        .sum();
    assert!(
        e[0]["checked"].as_u64().unwrap() + lost >= 1890,
        "a sample per ms: {}, {lost} plant releases lost",
        e[0]
    );
    assert_eq!(e[1]["passed"], true, "{}", e[1]);
    assert_eq!(e[2]["passed"], false, "{}", e[2]);
    assert!(
        e[2]["detail"].as_str().unwrap().contains(", not ≤ 0.1"),
        "{}",
        e[2]
    );
    // The JUnit file, as junitparser reads it.
    let j = junit(&dir, &xml);
    let tasks = r["tasks"].as_array().unwrap();
    assert_eq!(
        j["tests"].as_u64().unwrap() as usize,
        3 + tasks.len(),
        "{j}"
    );
    let cases = j["cases"].as_array().unwrap();
    let case = |name: &str| {
        cases
            .iter()
            .find(|c| c["name"] == name)
            .unwrap_or_else(|| panic!("no case {name}: {j}"))
    };
    assert_eq!(case("wings level before the capture")["result"], "pass");
    assert_eq!(case("imu.gyro rejected = 0")["result"], "pass");
    let failed = case("the bank stays under 0.1 rad (it does not: the capture starts at 2 s)");
    assert_eq!(failed["result"], "failure");
    assert!(
        failed["message"].as_str().unwrap().contains("at 3."),
        "{failed}"
    );
    // Every task's deadlines: own misses fail, misses that were all the platform's skip.
    for t in tasks {
        let c = case(&format!(
            "{}/{}",
            t["service"].as_str().unwrap(),
            t["name"].as_str().unwrap()
        ));
        let (own, missed) = (
            t["own_misses"].as_u64().unwrap(),
            t["misses"].as_u64().unwrap() + t["skipped"].as_u64().unwrap(),
        );
        let expected = if own > 0 {
            "failure"
        } else if missed > 0 {
            "skipped"
        } else {
            "pass"
        };
        assert_eq!(c["result"], expected, "{c} for {t}");
        assert!(
            c["classname"].as_str().unwrap().ends_with(".deadline"),
            "{c}"
        );
    }
    assert_eq!(
        j["failures"].as_u64().unwrap(),
        1 + tasks
            .iter()
            .filter(|t| t["own_misses"].as_u64().unwrap() > 0)
            .count() as u64
    );
}

#[test]
fn lockstep_checks_expectations_on_report_values_and_exits_zero_when_they_hold() {
    let _turn = shared();
    let dir = scratch("expect-lockstep");
    let text = default_toml()
        + r#"
[[expect]]
report = "/flight/captures/0/overshoot_deg"
max = 1.0

[[expect]]
topic = "surface.cmd"
field = "aileron_rad"
from_s = 2.0
to_s = 3.0
min = -0.7
max = 0.7
"#;
    let cfg = write_deployment(&dir, "d.toml", &text);
    let xml = dir.join("results.xml");
    let out = run_ok(
        skybus()
            .args(["run", "--lockstep", "--json", "--duration", "6", "--out"])
            .arg(&dir)
            .arg("--junit")
            .arg(&xml)
            .arg(&cfg),
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let e = r["expectations"].as_array().unwrap();
    assert!(e.iter().all(|x| x["passed"] == true), "{e:?}");
    let j = junit(&dir, &xml);
    assert_eq!(j["tests"], 2, "{j}");
    assert_eq!(j["failures"], 0, "{j}");
}

#[test]
fn a_malformed_expectation_is_refused_naming_the_key() {
    let _turn = shared();
    let dir = scratch("expect-bad");
    for (rule, needle) in [
        (
            "topic = \"aircraft.state\"\nfield = \"bank_rad\"",
            "has no bound",
        ),
        (
            "topic = \"aircraft.state\"\nfield = \"bank\"\nmax = 1.0",
            "has no field `bank`",
        ),
        (
            "topic = \"no.such\"\ncounter = \"rejected\"\nequals = 0",
            "`no.such` is not a topic",
        ),
        (
            "topic = \"imu.gyro\"\ncounter = \"lost\"\nequals = 0",
            "`lost` is not a topic counter",
        ),
        ("report = \"flight/x\"\nmax = 1.0", "not a JSON pointer"),
        (
            "topic = \"aircraft.state\"\nfield = \"bank_rad\"\nfrom_s = 5.0\nto_s = 1.0\nmax = 1.0",
            "is after to_s",
        ),
    ] {
        let cfg = write_deployment(
            &dir,
            "bad.toml",
            &(default_toml() + "\n[[expect]]\n" + rule + "\n"),
        );
        let out = skybus().arg("check").arg(&cfg).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{rule}: {err}");
        assert!(
            err.contains("bad.toml") && err.contains("expect[0]") && err.contains(needle),
            "{rule}: {err}"
        );
    }
}

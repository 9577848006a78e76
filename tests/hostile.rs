//! Bad input gets a clear error, never a panic: a service binary given a malformed plan says
//! what is wrong and exits 2.

use crate::common::*;

fn service(plan: &std::path::Path) -> std::process::Output {
    std::process::Command::new(
        std::path::Path::new(env!("CARGO_BIN_EXE_skybus")).with_file_name("skybus-gyro-filter"),
    )
    .args(["--plan"])
    .arg(plan)
    .args(["--service", "gyro-filter"])
    .stdin(std::process::Stdio::null())
    .output()
    .unwrap()
}

#[test]
fn a_service_given_a_malformed_plan_says_what_is_wrong() {
    let _turn = exclusive();
    let dir = scratch("hostile-plan");
    run_ok(
        skybus()
            .args(["run", "--quiet", "--duration", "0.5", "--out"])
            .arg(&dir),
    );
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("plan.json")).unwrap()).unwrap();
    let mut unwired = plan.clone();
    for s in unwired["deployment"]["service"].as_array_mut().unwrap() {
        if s["name"] == "gyro-filter" {
            s["task"][0]["inputs"] = serde_json::json!({});
        }
    }
    let cases = [
        (
            "unwired.json",
            unwired.to_string(),
            "input port `raw` is not wired",
        ),
        ("truncated.json", "{\"deployment\":".to_string(), "plan"),
        ("not-json.json", "hello".to_string(), "expected"),
    ];
    for (name, text, needle) in cases {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        let out = service(&p);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert!(err.contains(needle), "{name}: {err}");
    }
    let out = service(&dir.join("missing.json"));
    assert_eq!(out.status.code(), Some(2));
}

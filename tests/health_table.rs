//! The health-monitor table (ARINC 653's): per error kind a level and an action, the
//! deployment's `[health]` complete, a service's own rules over it. `check` refuses an
//! incomplete or contradictory table naming the key, `check --json` prints the table each
//! service follows, and a run acts by it and records kind, level and action in `report.health`.

use crate::common::*;

/// The default deployment with `line` added to service `service`'s table.
fn with_service_line(service: &str, line: &str) -> String {
    let text = default_toml();
    let at = format!("name = \"{service}\"\n");
    assert!(text.contains(&at), "no service {service}");
    text.replacen(&at, &format!("{at}{line}\n"), 1)
}

const COMPLETE: &str = r#"
[health]
deadline_miss    = { level = "service", action = "restart_warm" }
budget_overrun   = { level = "service", action = "restart_warm" }
hung             = { level = "service", action = "restart_warm" }
crash            = { level = "service", action = "restart_warm" }
memory_violation = { level = "service", action = "restart_cold" }
input_rejections = { level = "task", action = "log", per_second = 100 }
"#;

#[test]
fn check_refuses_an_incomplete_or_contradictory_table_naming_the_key() {
    let _turn = shared();
    let dir = scratch("health-table-check");
    let ok = write_deployment(&dir, "ok.toml", &(default_toml() + COMPLETE));
    let out = run_ok(skybus().args(["check", "--json"]).arg(&ok));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        v["health"]["deck-predictor"]["memory_violation"]["action"], "restart_cold",
        "{}",
        v["health"]
    );
    assert_eq!(v["health"]["imu"]["input_rejections"]["per_second"], 100);
    for (name, text, key, says) in [
        (
            "incomplete",
            default_toml()
                + &COMPLETE.replace(
                    "hung             = { level = \"service\", action = \"restart_warm\" }\n",
                    "",
                ),
            "health.hung",
            "missing",
        ),
        (
            "task-restart",
            default_toml()
                + &COMPLETE.replace(
                    "crash            = { level = \"service\", action = \"restart_warm\" }",
                    "crash = { level = \"task\", action = \"restart_warm\" }",
                ),
            "health.crash",
            "can only log",
        ),
        (
            "threshold",
            default_toml() + &COMPLETE.replace(", per_second = 100", ""),
            "health.input_rejections",
            "per_second",
        ),
        (
            "service-stop-deployment",
            with_service_line(
                "roll-autopilot",
                "health.hung = { level = \"service\", action = \"stop_deployment\" }",
            ),
            "service.roll-autopilot.health.hung",
            "needs level \"deployment\"",
        ),
        (
            "unknown-action",
            with_service_line(
                "roll-autopilot",
                "health.hung = { level = \"service\", action = \"reboot\" }",
            ),
            "reboot",
            "",
        ),
    ] {
        let p = write_deployment(&dir, &format!("{name}.toml"), &text);
        let out = skybus().arg("check").arg(&p).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(key) && err.contains(says), "{name}: {err}");
        assert!(err.contains(&format!("{name}.toml")), "{name}: {err}");
    }
}

#[test]
fn a_run_acts_by_the_table_and_the_report_says_kind_level_and_action() {
    let _turn = exclusive();
    let dir = scratch("health-table-run");
    // The autopilot's crash restarts it cold (no checkpoint taken); the deck predictor's hang
    // stops it for good.
    let text = with_service_line(
        "roll-autopilot",
        "health.crash = { level = \"service\", action = \"restart_cold\" }",
    );
    let text = text.replacen(
        "name = \"deck-predictor\"\n",
        "name = \"deck-predictor\"\nhealth.hung = { level = \"service\", action = \"stop\" }\n",
        1,
    );
    let p = write_deployment(&dir, "table.toml", &text);
    run_ok(
        skybus()
            .args(["run", "--quiet", "--duration", "5", "--out"])
            .arg(dir.join("out"))
            .arg(&p)
            .args([
                "--inject",
                "kill:roll-autopilot@2",
                "--inject",
                "stop:deck-predictor:3@2",
            ]),
    );
    let r = report(&dir.join("out"));
    let events = r["health"].as_array().unwrap();
    let find = |kind: &str, service: &str| {
        events
            .iter()
            .find(|e| e["kind"] == kind && e["service"] == service)
            .unwrap_or_else(|| panic!("no {kind} of {service}: {events:?}"))
    };
    let crash = find("crash", "roll-autopilot");
    assert_eq!(crash["level"], "service");
    assert_eq!(crash["action"], "restart_cold");
    assert_eq!(service(&r, "roll-autopilot")["restarts"], 1);
    // Cold: the restart resumed from no checkpoint.
    let ap = task(&r, "autopilot");
    assert_eq!(ap["resumed_from_s"].as_array().unwrap().len(), 0, "{ap}");
    let hung = find("hung", "deck-predictor");
    assert_eq!(hung["action"], "stop");
    assert_eq!(service(&r, "deck-predictor")["restarts"], 0);
}

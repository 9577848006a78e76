//! The default scenario flown in lockstep (deterministic): the roll paper's claims on our
//! nonlinear plant with the full autopilot, the rudder-pulse recovery, and the monitor's verdict.

use crate::common::*;

#[test]
fn bank_capture_meets_the_papers_overshoot_and_sideslip() {
    let _turn = shared();
    let dir = scratch("flight");
    let out = run_ok(
        skybus()
            .args(["run", "--lockstep", "--json", "--out"])
            .arg(&dir),
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let f = &r["flight"];
    let cap = &f["captures"][0];
    assert_eq!(cap["to_deg"], 30.0);
    let over = cap["overshoot_deg"].as_f64().unwrap();
    eprintln!("30° capture on the nonlinear plant: overshoot {over:.3}° (paper, linear model: 0.15°), max |β| {}° (paper 0.36°)", f["max_sideslip_deg"]);
    assert!(over <= 0.2, "{cap}");
    assert!(
        cap["final_error_deg"].as_f64().unwrap().abs() < 0.1,
        "{cap}"
    );
    assert!(f["max_sideslip_deg"].as_f64().unwrap() <= 0.5, "{f}");
    assert_eq!(f["held_commands"], 0);
    assert_eq!(f["stability"]["verdict"], "stable");
    let margin = f["stability"]["margin"].as_f64().unwrap();
    assert!(
        (0.2..0.4).contains(&margin),
        "slowest closed-loop root ≈ −0.29: {margin}"
    );
    assert!(
        std::fs::read_to_string(dir.join("plots").join("bank_capture.svg"))
            .unwrap()
            .contains("<svg")
    );
}

#[test]
fn sideslip_returns_to_zero_after_a_rudder_pulse() {
    let _turn = shared();
    let input = skybus_flight::analyze::roll::RollAnalysisInput::new(
        skybus_flight::DEFAULT_AIRCRAFT,
        "embedded",
    );
    let p = skybus_flight::analyze::roll::rudder_pulse(&input).unwrap();
    eprintln!("10° rudder pulse: {p:?}");
    assert!(
        p.max_sideslip_deg > 1.0,
        "the pulse really disturbs the aircraft: {p:?}"
    );
    assert!(
        p.final_sideslip_deg < 0.01,
        "sideslip returns to zero: {p:?}"
    );
    assert!(
        p.max_bank_deg < 1.0,
        "the roll loop holds the wings level: {p:?}"
    );
}

#[test]
fn the_classical_first_order_filter_is_interchangeable() {
    let _turn = shared();
    let dir = scratch("flight-first-order");
    let text = default_toml().replace(
        "filter = \"fixed-compensation\"",
        "filter = \"first-order\"",
    );
    let cfg = write_deployment(&dir, "fo.toml", &text);
    let out = run_ok(
        skybus()
            .args(["run", "--lockstep", "--json", "--out"])
            .arg(&dir)
            .arg(&cfg),
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let cap = &r["flight"]["captures"][0];
    assert!(cap["overshoot_deg"].as_f64().unwrap() <= 0.3, "{cap}");
    // A different filter really flew: the filtered stream differs from the default's.
    let base = scratch("flight-fixed");
    run_ok(
        skybus()
            .args(["run", "--lockstep", "--duration", "3", "--out"])
            .arg(&base),
    );
    run_ok(
        skybus()
            .args(["run", "--lockstep", "--duration", "3", "--out"])
            .arg(&dir)
            .arg(&cfg),
    );
    assert_ne!(
        record(&base, "gyro.filtered"),
        record(&dir, "gyro.filtered")
    );
}

//! The `skybus analyze` commands reproduce the seed papers' numbers, with the flags and JSON keys
//! of the CLI contract.

use crate::common::*;
use serde_json::Value;

fn analyze(args: &[&str]) -> Value {
    let out = run_ok(skybus().arg("analyze").args(args));
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{args:?}: {e}: {}", String::from_utf8_lossy(&out.stdout)))
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn roll_autopilot_reproduces_the_roll_paper() {
    let _turn = shared();
    let v = analyze(&["roll-autopilot", "--json"]);
    let t = &v["trim"];
    // Trim example: 30° bank, 100 m/s, 8° pitch.
    assert!(
        close(t["omega_y0_deg_s"].as_f64().unwrap(), -2.78, 0.005),
        "{t}"
    );
    assert!(
        close(t["omega_z0_deg_s"].as_f64().unwrap(), 1.605, 0.0005),
        "{t}"
    );
    assert!(
        close(t["omega_x0_deg_s"].as_f64().unwrap(), -0.45, 0.005),
        "{t}"
    );
    for k in ["n_z0", "rudder_deg", "aileron_deg"] {
        assert!(t[k].is_number(), "{k}");
    }
    // Both open-loop characteristic equations to three significant digits.
    let c = |k: &str| -> Vec<f64> {
        v[k]["coefficients"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    for (key, want) in [
        ("open_loop", [1.0, 0.897, 0.518, 0.233, -0.00292]),
        ("with_crossfeed", [1.0, 0.897, 0.529, 0.234, 0.00361]),
    ] {
        let got = c(key);
        for (g, w) in got.iter().zip(want) {
            assert!(
                close(*g, w, w.abs() * 0.005 + 1e-12),
                "{key}: {got:?} vs {want:?}"
            );
        }
        assert_eq!(v[key]["roots"].as_array().unwrap().len(), 4);
    }
    let roots = |k: &str| -> Vec<(f64, f64)> {
        v[k]["roots"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| (r[0].as_f64().unwrap(), r[1].as_f64().unwrap()))
            .collect()
    };
    let has = |rs: &[(f64, f64)], re: f64, im: f64| {
        rs.iter()
            .any(|r| close(r.0, re, 0.001) && close(r.1.abs(), im, 0.001))
    };
    let roll = roots("roll_loop");
    assert!(
        has(&roll, -0.286, 0.0) && has(&roll, -0.85, 0.527),
        "(39): {roll:?}"
    );
    let yaw = roots("sideslip_loop");
    assert!(
        has(&yaw, -0.5, 0.0) && has(&yaw, -0.567, 0.351),
        "(48): {yaw:?}"
    );
    // The full 6th-order loop stays within the paper's 4.7 % / 5.2 % of the isolated roots.
    let full = roots("full_loop");
    assert_eq!(full.len(), 6);
    for r in roll.iter().chain(&yaw) {
        let nearest = full
            .iter()
            .map(|f| {
                ((f.0 - r.0) / r.0).abs().max(if r.1 != 0.0 {
                    ((f.1.abs() - r.1.abs()) / r.1).abs()
                } else {
                    0.0
                })
            })
            .fold(f64::INFINITY, f64::min);
        assert!(
            nearest <= 0.052,
            "isolated root {r:?} moved {nearest} in the full loop {full:?}"
        );
    }
    for k in ["roll_loop", "sideslip_loop", "full_loop"] {
        assert!(v[k]["gains"].is_object(), "{k}.gains");
    }
    // A 30° capture on the nonlinear plant with the full autopilot.
    let b = &v["bank_capture"];
    assert_eq!(b["target_deg"], 30.0);
    assert!(b["overshoot_deg"].as_f64().unwrap() <= 0.2, "{b}");
    assert!(b["max_sideslip_deg"].as_f64().unwrap().abs() <= 0.5, "{b}");
    assert!(b["settling_s"].as_f64().unwrap() > 0.0);
}

#[test]
fn roll_autopilot_plots_and_refuses_bad_aircraft() {
    let _turn = shared();
    let dir = scratch("analyze-roll");
    let plot = dir.join("capture.svg");
    run_ok(
        skybus()
            .args(["analyze", "roll-autopilot", "--plot"])
            .arg(&plot),
    );
    assert!(std::fs::read_to_string(&plot).unwrap().contains("<svg"));
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        skybus_flight::DEFAULT_AIRCRAFT.replacen("my_omega_y = -", "my_omega_y = ", 1),
    )
    .unwrap();
    let out = skybus()
        .args(["analyze", "roll-autopilot", "--aircraft"])
        .arg(&bad)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bad.toml") && err.contains("my_omega_y"),
        "{err}"
    );
}

#[test]
fn stability_reproduces_the_stability_paper() {
    let _turn = shared();
    // n = 7, leading 3, 2, 1: the single extreme point (s + 2)(s² + 1)³.
    let v = analyze(&["stability", "--order", "7", "--leading", "3,2,1", "--json"]);
    let pts = v["points"].as_array().unwrap();
    assert_eq!(pts.len(), 1);
    assert_eq!(pts[0]["name"], "max");
    let c: Vec<f64> = pts[0]["coefficients"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    for (g, w) in c.iter().zip([2.0, 1.0, 6.0, 3.0, 6.0, 3.0, 2.0, 1.0]) {
        assert!(close(*g, w, 1e-9), "{c:?}");
    }
    // n = 6: points A and B.
    let v = analyze(&["stability", "--order", "6", "--leading", "3,2,1", "--json"]);
    let names: Vec<_> = v["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(names, ["A", "B"]);
    // The extreme point lies on the boundary: its roots touch the imaginary axis.
    let a: Vec<String> = v["points"][0]["coefficients"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.to_string())
        .collect();
    let on = analyze(&["stability", "--coeffs", &a.join(","), "--json"]);
    let max_re = on["roots"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r[0].as_f64().unwrap())
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(max_re.abs() < 1e-3, "{on}");
    // A clearly stable polynomial: (s + 1)³.
    let s = analyze(&["stability", "--coeffs", "1,3,3,1", "--json"]);
    assert_eq!(s["stable"], true);
    assert_eq!(s["hurwitz_minors"].as_array().unwrap().len(), 3);
    assert_eq!(s["roots"].as_array().unwrap().len(), 3);
    assert!(s["points"].is_array());
    let u = analyze(&["stability", "--coeffs", "1,-1,1", "--json"]);
    assert_eq!(u["stable"], false);
}

#[test]
fn datalink_reproduces_tables_1_and_2() {
    let _turn = shared();
    let v = analyze(&["datalink", "--json"]);
    let got: Vec<f64> = v["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["constant_velocity_error_m"].as_f64().unwrap())
        .collect();
    let printed = [28.1113, 113.6681, 355.5370, 0.0078, 0.0316, 0.0963];
    for (g, p) in got.iter().zip(printed) {
        assert!((g - p).abs() < 5e-5, "{got:?}");
    }
    let one = analyze(&[
        "datalink",
        "--speed",
        "10",
        "--accel",
        "0.01",
        "--turn-rate",
        "0.0175",
        "--period",
        "36",
        "--json",
    ]);
    assert!((one["constant_velocity_error_m"].as_f64().unwrap() - 113.6681).abs() < 5e-5);
    assert!(
        one["maneuver_aware_error_m"].as_f64().unwrap() < 1e-6,
        "exact for constant a and ω"
    );
    let dir = scratch("analyze-dl");
    run_ok(
        skybus()
            .args(["analyze", "datalink", "--plot"])
            .arg(dir.join("err.svg")),
    );
    assert!(dir.join("err.svg").exists());
}

#[test]
fn stability_refuses_coefficients_that_are_not_a_polynomial() {
    let _turn = shared();
    for (coeffs, needle) in [
        ("1,nan,2", "not a finite number"),
        ("1,inf,2", "not a finite number"),
        ("0,0,0", "leading coefficient"),
        ("0,1,2", "leading coefficient"),
        ("1,x,2", "not a finite number"),
    ] {
        let out = skybus()
            .args(["analyze", "stability", "--coeffs", coeffs, "--json"])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{coeffs} was accepted");
        assert!(out.stdout.is_empty(), "{coeffs}: a verdict was printed");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{coeffs}: {err}");
    }
}

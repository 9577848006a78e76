//! The sensing papers: the sun sensor and the INS corrector as services (lockstep), and their
//! `analyze` commands against the papers' numbers.

use crate::common::*;
use serde_json::Value;

fn analyze(args: &[&str]) -> Value {
    let out = run_ok(skybus().arg("analyze").args(args));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn sun_sensor_service_excludes_the_dark_detector_and_isolates_the_stuck_one() {
    let _turn = shared();
    let dir = scratch("sensing-run");
    let out = run_ok(
        skybus()
            .args(["run", "--lockstep", "--json", "--out"])
            .arg(&dir),
    );
    let r: Value = serde_json::from_slice(&out.stdout).unwrap();
    let sun = &r["flight"]["sun"];
    assert_eq!(
        sun["isolated_detectors"],
        serde_json::json!([11]),
        "the stuck detector 11, and only it: {sun}"
    );
    assert!(sun["rms_angle_error_rad"].as_f64().unwrap() < 2e-3, "{sun}");
    // After 8 s detector 4 is dark: excluded (bit 3), never used.
    for (t, _, cells) in record(&dir, "sun.estimate") {
        // Columns: direction[0..3], covariance[0..9], used_mask, excluded_mask, …
        let excluded: u64 = cells[13].parse().unwrap();
        if t > 8_200_000_000 {
            assert!(excluded & (1 << 3) != 0, "dark detector 4 excluded at {t}");
        }
    }
    let ins = &r["flight"]["ins"];
    assert_eq!(ins["sessions"], 2, "{ins}");
    assert!(ins["beta_rms_error_rad"].as_f64().unwrap() < 2e-4, "{ins}");
}

#[test]
fn ins_sessions_survive_gross_astro_failures() {
    let _turn = shared();
    let dir = scratch("ins-outliers");
    let text = default_toml().replace("outlier_probability = 0.05", "outlier_probability = 0.2");
    let cfg = write_deployment(&dir, "d.toml", &text);
    let out = run_ok(
        skybus()
            .args(["run", "--lockstep", "--json", "--duration", "60", "--out"])
            .arg(&dir)
            .arg(&cfg),
    );
    let r: Value = serde_json::from_slice(&out.stdout).unwrap();
    let ins = &r["flight"]["ins"];
    assert!(ins["sessions"].as_u64().unwrap() >= 8, "{ins}");
    assert!(
        ins["rejected_measurements"].as_u64().unwrap() > 0,
        "outliers were normalised: {ins}"
    );
    // Gross failures are 2e-4..5e-3 rad; the corrected β stays an order of magnitude better.
    assert!(ins["beta_rms_error_rad"].as_f64().unwrap() < 5e-4, "{ins}");
}

#[test]
fn analyze_sun_sensor_reproduces_the_papers_matrices() {
    let _turn = shared();
    let v = analyze(&["sun-sensor", "--json"]);
    let c = &v["covariance"];
    for (i, want) in [3.333e-7, 1.429e-7, 3.333e-7].iter().enumerate() {
        let got = c[i][i].as_f64().unwrap();
        assert!((got - want).abs() < 0.01 * want, "R_C[{i}][{i}] = {got}");
    }
    assert!(v["rms_angle_error_rad"].as_f64().unwrap() > 0.0);
    // Two failed detectors (4 and 11): the paper's matrix.
    let v = analyze(&["sun-sensor", "--failed", "4,11", "--json"]);
    let c = &v["covariance"];
    for (i, j, want) in [
        (0, 0, 4.3e-7),
        (0, 1, -4.2e-8),
        (0, 2, 3.3e-8),
        (1, 1, 1.7e-7),
        (1, 2, 6.9e-9),
        (2, 2, 3.8e-7),
    ] {
        let got = c[i][j].as_f64().unwrap();
        assert!(
            (got - want).abs() < 0.02 * want.abs(),
            "R_C[{i}][{j}] = {got} vs printed {want}"
        );
    }
    // Failures not excluded: the mean error is −q·e_c.
    let v = analyze(&[
        "sun-sensor",
        "--failure-prob",
        "0.1",
        "--trials",
        "20000",
        "--seed",
        "3",
        "--json",
    ]);
    let mc = &v["monte_carlo"];
    for k in ["not_excluded_rms_rad", "excluded_rms_rad", "mean_bias"] {
        assert!(!mc[k].is_null(), "{k}");
    }
    let e_c = [0.2, 0.959, 0.2];
    for (i, e) in e_c.iter().enumerate() {
        let b = mc["mean_bias"][i].as_f64().unwrap();
        assert!((b + 0.1 * e).abs() < 0.01, "bias[{i}] = {b}");
    }
    assert!(
        mc["excluded_rms_rad"].as_f64().unwrap()
            < mc["not_excluded_rms_rad"].as_f64().unwrap() / 10.0
    );
    let dir = scratch("sun-plot");
    run_ok(
        skybus()
            .args(["analyze", "sun-sensor", "--trials", "500", "--plot"])
            .arg(dir.join("fig4.svg")),
    );
    assert!(std::fs::read_to_string(dir.join("fig4.svg"))
        .unwrap()
        .contains("<svg"));
}

#[test]
fn analyze_sun_sensor_refuses_bad_layouts() {
    let _turn = shared();
    let dir = scratch("sun-bad");
    let zero = dir.join("zero.toml");
    std::fs::write(&zero, "[[detector]]\nnormal = [0.0, 0.0, 0.0]\n[[detector]]\nnormal = [0.0, 1.0, 0.0]\n[[detector]]\nnormal = [1.0, 0.0, 0.0]\n[[detector]]\nnormal = [0.0, 0.0, 1.0]\n").unwrap();
    let out = skybus()
        .args(["analyze", "sun-sensor", "--layout"])
        .arg(&zero)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("zero.toml") && err.contains("detector 1"),
        "{err}"
    );
    let two = dir.join("two.toml");
    std::fs::write(
        &two,
        "[[detector]]\nnormal = [0.0, 1.0, 0.0]\n[[detector]]\nnormal = [1.0, 0.0, 0.0]\n",
    )
    .unwrap();
    let out = skybus()
        .args(["analyze", "sun-sensor", "--layout"])
        .arg(&two)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("two.toml"));
}

#[test]
fn analyze_ins_processes_files_and_compares_with_kalman() {
    let _turn = shared();
    let dir = scratch("ins-analyze");
    let csv = dir.join("s.csv");
    let mut text = String::from("t_s,beta_rad\n");
    for i in 0..14 {
        let t = 60.0 * (i + 1) as f64;
        let outlier = if i == 7 { 3e-3 } else { 0.0 };
        text += &format!("{t},{}\n", 1e-3 + 2e-7 * t + outlier);
    }
    std::fs::write(&csv, text).unwrap();
    let v = analyze(&["ins", "--input", csv.to_str().unwrap(), "--json"]);
    let drift = v["drift_rad_s"].as_f64().unwrap();
    assert!((drift - 2e-7).abs() < 5e-8, "drift {drift}");
    assert_eq!(v["beta_rad"].as_array().unwrap().len(), 14);
    assert!(
        v["rejected"].as_array().unwrap().iter().any(|i| i == 7),
        "the gross outlier is normalised: {v}"
    );
    let v = analyze(&[
        "ins",
        "--compare",
        "--sessions",
        "300",
        "--outlier-prob",
        "0.1",
        "--seed",
        "5",
        "--json",
    ]);
    for m in ["session", "kalman"] {
        for q in ["beta", "drift"] {
            assert!(v["rms"][m][q].as_f64().unwrap() > 0.0, "{m}.{q}");
        }
    }
    let short = dir.join("short.csv");
    std::fs::write(&short, "t_s,beta_rad\n60,0.001\n120,0.001\n").unwrap();
    let out = skybus()
        .args(["analyze", "ins", "--input"])
        .arg(&short)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("short.csv"));
    let nan = dir.join("nan.csv");
    std::fs::write(&nan, "t_s,beta_rad\n60,0.001\n120,NaN\n180,0.001\n").unwrap();
    let out = skybus()
        .args(["analyze", "ins", "--input"])
        .arg(&nan)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nan.csv"));
}

#[test]
fn analyze_mems_filter_has_the_contract_keys_and_the_papers_shape() {
    let _turn = shared();
    let v = analyze(&["mems-filter", "--samples", "50000", "--json"]);
    let fc = v["noise_ratio"]["fixed_compensation"].as_f64().unwrap();
    let fo = v["noise_ratio"]["first_order"].as_f64().unwrap();
    assert!(fc > 0.5 && fc < 0.7, "fixed compensation σ_out/σ_in = {fc}");
    assert!(fo > 0.0 && fo < 1.0);
    let s = analyze(&[
        "mems-filter",
        "--samples",
        "30000",
        "--sweep-compensation",
        "--json",
    ]);
    let sweep = s["sweep"].as_array().unwrap();
    let best = s["optimum"]["compensation"].as_f64().unwrap();
    let first = sweep.first().unwrap()["compensation"].as_f64().unwrap();
    let last = sweep.last().unwrap()["compensation"].as_f64().unwrap();
    assert!(
        best > first && best < last,
        "Fig. 3's optimum is interior: {best} in ({first}, {last})"
    );
    let f = analyze(&["mems-filter", "--frequency-response", "--json"]);
    let rows = f["frequency_response"].as_array().unwrap();
    assert_eq!(rows.len(), 21, "7 frequencies × 3 amplitudes (Tables 1–2)");
    for r in rows {
        for k in ["fixed_compensation", "first_order"] {
            assert!(
                r[k]["amplitude_ratio"].is_number() && r[k]["phase_lag_deg"].is_number(),
                "{r}"
            );
        }
    }
    assert!(f["table3"].is_object() || f["table3"].is_array());
    let dir = scratch("mems-plots");
    run_ok(
        skybus()
            .args(["analyze", "mems-filter", "--samples", "20000", "--plot"])
            .arg(&dir),
    );
    assert!(
        dir.join("fig3_noise_vs_compensation.svg").exists()
            && dir.join("fig5_frequency_response.svg").exists()
    );
    let out = skybus()
        .args(["analyze", "mems-filter", "--noise", "pink"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn analyze_identification_recovers_the_unknowns_with_the_least_trace_splitting() {
    let _turn = shared();
    let v = analyze(&["identification", "--json"]);
    for k in ["u24", "u31", "u33", "u34"] {
        let t = v["true"][k].as_f64().unwrap();
        let e = v["estimated"][k].as_f64().unwrap();
        let s = v["std"][k].as_f64().unwrap();
        assert!(
            s > 0.0 && (e - t).abs() <= 4.0 * s,
            "{k}: estimated {e} ± {s}, true {t}"
        );
    }
    // The paper's preferred (second) transforming matrix has the least noise trace.
    assert_eq!(v["k1_columns"], serde_json::json!([3, 4]));
    assert_eq!(v["k2_columns"], serde_json::json!([1, 2]));
    let alts = v["alternatives"].as_array().unwrap();
    assert!(alts.len() > 1);
    let traces: Vec<f64> = alts
        .iter()
        .map(|a| a["noise_trace"].as_f64().unwrap())
        .collect();
    assert!(
        traces.windows(2).all(|w| w[0] <= w[1]),
        "ranked by noise trace"
    );
    // Noise-free data: recovered (almost) exactly.
    let z = analyze(&["identification", "--noise-scale", "0", "--json"]);
    for k in ["u24", "u31", "u33", "u34"] {
        let t = z["true"][k].as_f64().unwrap();
        let e = z["estimated"][k].as_f64().unwrap();
        assert!(((e - t) / t).abs() < 1e-6, "{k}: {e} vs {t}");
    }
    let dir = scratch("ident-bad");
    let bad = dir.join("short.csv");
    std::fs::write(&bad, "t_s,x1,x2,x3,x4,u\n0,0,0,0,0,0\n0.05,0,0,0,0,0\n").unwrap();
    let out = skybus()
        .args(["analyze", "identification", "--input"])
        .arg(&bad)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("short.csv"));
}

//! `skybus analyze sun-sensor`'s JSON and text (sun-sensor paper): the estimate's covariance
//! (eq. 2) with failed and unlit detectors excluded, its rms angle error (eq. 7), and the Monte
//! Carlo beside the failure models (eq. 4–6), from `algo::sun_sensor`.

use crate::algo::sun_sensor::*;
use serde_json::{json, Value};

/// `--failure-prob q --trials N --seed S`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct McParams {
    pub q: f64,
    pub trials: usize,
    pub seed: u64,
}

fn num(x: f64) -> Value {
    // JSON has no NaN/inf: null.
    if x.is_finite() {
        json!(x)
    } else {
        Value::Null
    }
}

fn one_based(mask: u64) -> Vec<usize> {
    mask_to_indices(mask).into_iter().map(|i| i + 1).collect()
}

/// `skybus analyze sun-sensor`: the covariance (eq. 2) of the estimate with the `failed`
/// (1-based) detectors and the unlit ones excluded, its rms angle error `√tr R` (eq. 7), and
/// optionally the Monte Carlo with eq. (4)–(6) and the exclusion model alongside.
pub fn analyze_json(
    layout: &DetectorLayout,
    sun: [f64; 3],
    noise_rel: f64,
    failed_1based: &[usize],
    mc: Option<McParams>,
) -> Result<Value, SunError> {
    check_sigma(noise_rel)?;
    let e_c = unit(sun)?;
    let n = layout.len();
    let mut failed = 0u64;
    for &d in failed_1based {
        if d == 0 || d > n {
            return Err(SunError::NoSuchDetector {
                detector: d,
                count: n,
            });
        }
        failed |= 1 << (d - 1);
    }
    let threshold = default_threshold(noise_rel);
    let lit = layout.illuminated(e_c, threshold);
    let used = lit & !failed;
    let cov = covariance(layout, used, noise_rel)?;
    let mut out = json!({
        "detectors": n,
        "sun": e_c,
        "noise_rel": noise_rel,
        "threshold_rel": threshold,
        "failed": failed_1based,
        "illuminated": one_based(lit),
        "used": one_based(used),
        "covariance": cov,
        "rms_angle_error_rad": trace(&cov).sqrt(),
        "component_sigma_rad": [cov[0][0].sqrt(), cov[1][1].sqrt(), cov[2][2].sqrt()],
    });
    if let Some(p) = mc {
        let m = monte_carlo(layout, e_c, noise_rel, p.q, p.trials, p.seed)?;
        let (bias, r_c1) = failure_model(layout, e_c, p.q, noise_rel)?;
        let (_, model_rms) = failure_model_rms(layout, e_c, p.q, noise_rel)?;
        let ex = excluded_model_rms(layout, e_c, p.q, noise_rel, threshold)?;
        out["monte_carlo"] = json!({
            "failure_prob": p.q,
            "trials": p.trials,
            "seed": p.seed,
            "not_excluded_rms_rad": num(m.not_excluded_rms_rad),
            "excluded_rms_rad": num(m.excluded_rms_rad),
            "mean_bias": m.mean_bias,
            "not_excluded_covariance": m.not_excluded_covariance,
            "not_excluded_angle_rms_rad": num(m.not_excluded_angle_rms_rad),
            "excluded_angle_rms_rad": num(m.excluded_angle_rms_rad),
            "excluded_unavailable_trials": m.excluded_unavailable,
            "model": {
                "bias": bias,
                "r_c1": r_c1,
                "not_excluded_rms_rad": num(model_rms),
                "excluded_rms_rad": ex.map_or(Value::Null, |e| num(e.0)),
                "excluded_unavailable_prob": ex.map_or(Value::Null, |e| num(e.1)),
            },
        });
    }
    Ok(out)
}

/// Plain-text rendering of [`analyze_json`]'s value (for the CLI without `--json`).
pub fn analyze_text(v: &Value) -> String {
    let mut s = String::new();
    let f = |x: &Value| x.as_f64().map_or("n/a".to_string(), |x| format!("{x:.4e}"));
    s += &format!(
        "sun {}  noise σ/u_m {}  failed {}  used {}\n",
        v["sun"], v["noise_rel"], v["failed"], v["used"]
    );
    s += "covariance\n";
    if let Some(rows) = v["covariance"].as_array() {
        for r in rows {
            let r: Vec<String> = r
                .as_array()
                .into_iter()
                .flatten()
                .map(|x| format!("{:>12}", f(x)))
                .collect();
            s += &format!("  [{}]\n", r.join(" "));
        }
    }
    s += &format!("rms_angle_error_rad {}\n", f(&v["rms_angle_error_rad"]));
    let m = &v["monte_carlo"];
    if !m.is_null() {
        s += &format!(
            "monte_carlo (q = {}, {} trials, seed {})\n  not_excluded_rms_rad {}   (eq. 5-6: {})\n  excluded_rms_rad     {}   (enumeration: {})\n  mean_bias {}   (eq. 4: {})\n  not_excluded_angle_rms_rad {}  excluded unavailable {}\n",
            m["failure_prob"], m["trials"], m["seed"],
            f(&m["not_excluded_rms_rad"]), f(&m["model"]["not_excluded_rms_rad"]),
            f(&m["excluded_rms_rad"]), f(&m["model"]["excluded_rms_rad"]),
            m["mean_bias"], m["model"]["bias"],
            f(&m["not_excluded_angle_rms_rad"]), m["excluded_unavailable_trials"],
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    const SIG: f64 = PAPER_SIGMA_REL;

    /// Printed value `p` with two significant digits matches `x`.
    fn printed(x: f64, p: f64) -> bool {
        let e = 10f64.powf(p.abs().log10().floor());
        (x - p).abs() <= 0.5 * 0.1 * e * 1.0001 + 1e-30
    }

    #[test]
    fn too_few_wrong_or_coplanar_detectors_are_errors() {
        let l = DetectorLayout::paper_default();
        // 11 failed
        let failed: Vec<usize> = (1..=11).collect();
        let e = analyze_json(&l, PAPER_SUN, SIG, &failed, None).unwrap_err();
        assert!(e.to_string().contains("at least 3"), "{e}");
        // three coplanar survivors: 1 (axis), 2 and 5 (upper ring α = 0°, 180°) lie in the x-y plane
        let failed: Vec<usize> = (1..=13).filter(|d| ![1, 2, 5].contains(d)).collect();
        let e = analyze_json(&l, PAPER_SUN, SIG, &failed, None).unwrap_err();
        assert!(matches!(e, SunError::NotSpanning { usable: 3 }), "{e}");
        // bad detector numbers, no sun direction
        assert!(matches!(
            analyze_json(&l, PAPER_SUN, SIG, &[14], None),
            Err(SunError::NoSuchDetector {
                detector: 14,
                count: 13
            })
        ));
        assert!(matches!(
            analyze_json(&l, PAPER_SUN, SIG, &[0], None),
            Err(SunError::NoSuchDetector { detector: 0, .. })
        ));
        assert!(analyze_json(&l, [0.0; 3], SIG, &[], None).is_err());
    }

    #[test]
    fn analyze_json_keys() {
        let l = DetectorLayout::paper_default();
        let v = analyze_json(
            &l,
            PAPER_SUN,
            SIG,
            &[4, 11],
            Some(McParams {
                q: 0.1,
                trials: 2000,
                seed: 3,
            }),
        )
        .unwrap();
        let c = v["covariance"].as_array().unwrap();
        assert_eq!(c.len(), 3);
        assert!(printed(c[0][0].as_f64().unwrap(), 4.3e-7));
        assert_eq!(v["used"].as_array().unwrap().len(), 11);
        let rms = v["rms_angle_error_rad"].as_f64().unwrap();
        assert!((rms - (4.345e-7f64 + 1.710e-7 + 3.841e-7).sqrt()).abs() < 1e-6);
        let m = &v["monte_carlo"];
        for k in ["not_excluded_rms_rad", "excluded_rms_rad", "mean_bias"] {
            assert!(!m[k].is_null(), "{k}");
        }
        assert!(analyze_text(&v).contains("rms_angle_error_rad"));
        let v0 = analyze_json(&l, PAPER_SUN, SIG, &[], None).unwrap();
        assert!(v0.get("monte_carlo").is_none());
        assert!(
            (v0["rms_angle_error_rad"].as_f64().unwrap()
                - 1e-3 * (2.0 / 3.0 + 1.0 / 7.0f64).sqrt())
            .abs()
                < 1e-12
        );
    }
}

//! `skybus analyze ins`'s JSON (INS-correction paper): one astro session's drift, corrected
//! measurements and rejections from a CSV, and the session method against a Kalman filter over
//! simulated sessions, from `algo::ins_session`.

use crate::algo::ins_session::*;
use serde_json::{json, Value};

/// JSON for `skybus analyze ins --input FILE`: `drift_rad_s`, `beta_rad` (β̃_i, eq. 20),
/// `rejected` (0-based indices of normalised measurements). The whole file is one session.
pub fn analyze_input_json(
    params: &SessionParams,
    text: &str,
    origin: &str,
) -> Result<Value, InsError> {
    let m = read_csv(text, origin)?;
    let r = process_session(params, &m)?;
    Ok(json!({
        "drift_rad_s": r.drift_rad_s,
        "beta_rad": r.beta_rad,
        "rejected": r.rejected,
    }))
}

/// JSON for `skybus analyze ins --compare --sessions N --outlier-prob p --seed S`:
/// `{"rms": {"session": {"beta", "drift"}, "kalman": {"beta", "drift"}}}`.
pub fn analyze_compare_json(
    params: &SessionParams,
    sessions: usize,
    outlier_prob: f64,
    seed: u64,
) -> Result<Value, InsError> {
    let c = compare(params, sessions, outlier_prob, seed)?;
    Ok(json!({ "rms": c.rms }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p14() -> SessionParams {
        SessionParams::default()
    }

    #[test]
    fn csv_and_input_json() {
        let text = "# astro session\nt_s,beta_rad\n0,1e-4\n60,1.1e-4\n120,1.2e-4\n180,5e-3\n";
        let j = analyze_input_json(&p14(), text, "s.csv").unwrap();
        let mut keys: Vec<&String> = j.as_object().unwrap().keys().collect();
        keys.sort();
        assert_eq!(keys, ["beta_rad", "drift_rad_s", "rejected"]);
        assert_eq!(j["beta_rad"].as_array().unwrap().len(), 4);
        assert_eq!(j["rejected"], json!([3]));
    }

    #[test]
    fn the_comparison_json_has_both_methods_rms() {
        let j = analyze_compare_json(&p14(), 20, 0.05, 1).unwrap();
        let keys: Vec<&String> = j.as_object().unwrap().keys().collect();
        assert_eq!(keys, ["rms"]);
        for m in ["session", "kalman"] {
            for q in ["beta", "drift"] {
                assert!(j["rms"][m][q].as_f64().unwrap() > 0.0);
            }
        }
    }
}

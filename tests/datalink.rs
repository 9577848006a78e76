//! The ship datalink (datalink paper) flown in lockstep: MLS and RSBN channels, the two deck
//! predictors scored against the simulator's truth, and bad or missing updates.

use crate::common::*;

fn lockstep(dir: &std::path::Path, text: &str, seconds: u32) -> serde_json::Value {
    let cfg = write_deployment(dir, "d.toml", text);
    let out = run_ok(
        skybus()
            .args([
                "run",
                "--lockstep",
                "--json",
                "--duration",
                &seconds.to_string(),
                "--out",
            ])
            .arg(dir)
            .arg(&cfg),
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The default deployment recording only the ship side (long runs stay small).
fn ship_only(text: &str) -> String {
    let i = text.find("[record]").unwrap();
    format!(
        "{}[record]\ntopics = [\"ship.state\", \"ship.link\", \"deck.prediction\"]\n",
        &text[..i]
    )
}

#[test]
fn mls_keeps_both_predictors_within_a_tenth_of_a_metre_away_from_maneuver_onsets() {
    let _turn = shared();
    let dir = scratch("dl-mls");
    let r = lockstep(&dir, &ship_only(&default_toml()), 60);
    let dl = &r["flight"]["datalink"];
    assert_eq!(dl["channel"], "mls");
    for k in ["constant_velocity_steady", "maneuver_aware_steady"] {
        let max = dl[k]["max_m"].as_f64().unwrap();
        assert!(max < 0.1, "{k}: max {max} m over MLS: {dl}");
        assert!(dl[k]["samples"].as_u64().unwrap() > 2500);
    }
    // The maneuver-aware predictor is the better one even at 0.6 s.
    assert!(
        dl["maneuver_aware"]["rms_m"].as_f64().unwrap()
            < dl["constant_velocity"]["rms_m"].as_f64().unwrap()
    );
    assert!(dir.join("plots").join("deck_prediction_error.svg").exists());
}

#[test]
fn rsbn_maneuver_aware_error_is_at_most_a_tenth_of_the_constant_course_one() {
    let _turn = shared();
    let dir = scratch("dl-rsbn");
    let text = ship_only(&default_toml())
        .replace("channel = \"mls\"", "channel = \"rsbn\"")
        .replace("period_us = 600000", "period_us = 36000000");
    // Half an hour of a turning, accelerating ship: long against the 36 s update period.
    let r = lockstep(&dir, &text, 1800);
    let dl = &r["flight"]["datalink"];
    assert_eq!(dl["channel"], "rsbn");
    let rms = |k: &str| dl[k]["rms_m"].as_f64().unwrap();
    let (cv, ma) = (rms("constant_velocity"), rms("maneuver_aware"));
    // Also scored once the first update after the onset has arrived: before it, no predictor can
    // know that the ship turns.
    let (cvs, mas) = (
        rms("constant_velocity_steady"),
        rms("maneuver_aware_steady"),
    );
    eprintln!("RSBN 36 s, 1800 s: RMS constant-course {cv:.2} m, maneuver-aware {ma:.2} m (after the onset's first update: {cvs:.2} vs {mas:.2} m)");
    assert!(
        cv > 10.0,
        "the legacy predictor must be visibly wrong over 36 s: {cv}"
    );
    assert!(
        ma <= 0.1 * cv,
        "whole run: maneuver-aware {ma} m vs constant-course {cv} m: {dl}"
    );
    assert!(
        mas <= 0.1 * cvs,
        "after the onset: maneuver-aware {mas} m vs constant-course {cvs} m: {dl}"
    );
}

#[test]
fn bad_and_missing_updates_are_rejected_counted_and_flagged() {
    let _turn = shared();
    let dir = scratch("dl-faults");
    let text = ship_only(&default_toml()).replace(
        "transmit_maneuver = false",
        "transmit_maneuver = false\n[[datalink.fault]]\nat_s = 10.0\nkind = \"nan\"\n[[datalink.fault]]\nat_s = 20.0\nkind = \"jump\"",
    );
    let r = lockstep(&dir, &text, 40);
    let dl = &r["flight"]["datalink"];
    assert_eq!(
        dl["rejected_updates"], 1,
        "the 1 km jump is rejected by the predictors: {dl}"
    );
    // The NaN never reached the predictor: the bus rejected it (the ship.link reader counts it).
    let preds = record(&dir, "deck.prediction");
    let link = record(&dir, "ship.link");
    assert!(link
        .iter()
        .all(|l| l.2[1].parse::<f64>().unwrap().is_finite()));
    // Predictions kept coming through both faults, and uncertainty grew while no good update came.
    let at = |s: f64| preds.iter().find(|p| p.0 >= (s * 1e9) as u64).unwrap();
    let sigma = |p: &(u64, u32, Vec<String>)| p.2[6].parse::<f64>().unwrap();
    let before = at(19.95);
    let during = at(20.55);
    assert!(
        sigma(during) > sigma(before),
        "uncertainty grows after a rejected update"
    );
    // After the faults the predictors recover: steady errors stay small.
    assert!(
        dl["maneuver_aware_steady"]["max_m"].as_f64().unwrap() < 0.1,
        "{dl}"
    );

    // A lossy link: three missed updates in a row make the link stale, flagged on the bus.
    let dir = scratch("dl-lossy");
    let r = lockstep(
        &dir,
        &ship_only(&default_toml()).replace("drop_probability = 0.0", "drop_probability = 0.6"),
        60,
    );
    let dl = &r["flight"]["datalink"];
    assert!(dl["stale_predictions"].as_u64().unwrap() > 0, "{dl}");
    let stale: Vec<_> = record(&dir, "deck.prediction")
        .into_iter()
        .filter(|p| p.2[9] == "1")
        .collect();
    assert!(!stale.is_empty());
    for p in &stale {
        let age: f64 = p.2[8].parse().unwrap();
        assert!(
            age > 3.0 * 0.6,
            "flagged stale only after three missed 0.6 s periods (age {age} s)"
        );
    }
}

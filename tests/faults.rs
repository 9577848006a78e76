//! NaN, ±inf and out-of-range gyro samples are rejected by the filter's reader and counted;
//! nothing derived from them is flown.

use crate::common::*;

#[test]
fn corrupted_gyro_samples_are_rejected_and_never_flown() {
    let _turn = exclusive();
    let dir = scratch("faults");
    let text = default_toml()
        + r#"
[[scenario.fault]]
at_s = 1.0
kind = "nan"
count = 3
[[scenario.fault]]
at_s = 1.5
kind = "pos-inf"
count = 3
[[scenario.fault]]
at_s = 2.0
kind = "neg-inf"
count = 3
[[scenario.fault]]
at_s = 2.5
kind = "out-of-range"
count = 3
"#;
    let cfg = write_deployment(&dir, "faults.toml", &text);
    run_ok(
        skybus()
            .args(["run", "--quiet", "--duration", "4", "--out"])
            .arg(&dir)
            .arg(&cfg),
    );
    let r = report(&dir);
    let gyro = topic(&r, "imu.gyro");
    assert_eq!(gyro["rejected"], 12, "{gyro}");
    for t in ["gyro.filtered", "surface.cmd", "aircraft.state"] {
        assert_eq!(topic(&r, t)["rejected"], 0, "{t}");
        assert_eq!(topic(&r, t)["refused"], 0, "{t}");
    }
    // Every value that left the filter and the autopilot is finite and in range.
    for t in ["gyro.filtered", "surface.cmd"] {
        for (logical, _, cells) in record(&dir, t) {
            for c in cells {
                let v: f64 = c.parse().unwrap();
                assert!(v.is_finite() && v.abs() < 1.0, "{t} at {logical}: {v}");
            }
        }
    }
    // Nothing derived from a rejected sample: the corrupted gyro samples of imu releases
    // k0..k0+2 (valid from k0+1 .. k0+3 ms) never reach the filter. Its release at k0+1 has no
    // fresh input and publishes nothing; at k0+2 and k0+3 the input is stale (older than one
    // producer period) and it holds its last good output (flag HOLD); at k0+4 it resumes.
    // Release by release this is the timeline's doing, so it is checked on the lockstep run of
    // the same deployment: a platform stall in the process run may add holds of its own.
    let ls = scratch("faults-lockstep");
    run_ok(
        skybus()
            .args(["run", "--lockstep", "--duration", "4", "--out"])
            .arg(&ls)
            .arg(&cfg),
    );
    let filtered: std::collections::HashMap<u64, (u32, Vec<String>)> = record(&ls, "gyro.filtered")
        .into_iter()
        .map(|(t, f, c)| (t, (f, c)))
        .collect();
    let ms = |m: u64| m * 1_000_000;
    for k0 in [1000u64, 1500, 2000, 2500] {
        let last_good = &filtered[&ms(k0 + 1)];
        assert_eq!(last_good.0, 1, "normal output before the fault");
        assert!(
            !filtered.contains_key(&ms(k0 + 2)),
            "no output at {} ms",
            k0 + 2
        );
        for held in [k0 + 3, k0 + 4] {
            let h = &filtered[&ms(held)];
            assert_eq!(h.0, 3, "held output (VALID|HOLD) at {held} ms");
            assert_eq!(h.1, last_good.1, "a held output repeats the last good one");
        }
        assert_eq!(
            filtered[&ms(k0 + 5)].0,
            1,
            "the filter resumed at {} ms",
            k0 + 5
        );
    }
}

#[test]
fn without_realtime_it_still_runs_and_says_so() {
    let _turn = exclusive();
    let dir = scratch("no-rt");
    let text = default_toml().replace("realtime = \"auto\"", "realtime = \"off\"");
    let cfg = write_deployment(&dir, "no-rt.toml", &text);
    run_ok(
        skybus()
            .args(["run", "--quiet", "--duration", "2", "--out"])
            .arg(&dir)
            .arg(&cfg),
    );
    let r = report(&dir);
    assert_eq!(
        r["realtime"], false,
        "the report must say the run was not real-time"
    );
    for t in r["tasks"].as_array().unwrap() {
        assert_eq!(t["realtime"], false, "{}", t["name"]);
    }
    let f = task(&r, "filter");
    let accounted = ["releases", "skipped", "late_start"]
        .iter()
        .map(|k| f[k].as_u64().unwrap())
        .sum::<u64>();
    assert_eq!(
        accounted, 2000,
        "every release of the 2 s timeline ran or is accounted for: {f}"
    );
    assert!(f["releases"].as_u64().unwrap() > 0, "it ran anyway");
}

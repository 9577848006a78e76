//! NaN, ±inf and out-of-range gyro samples are rejected by the filter's reader and counted;
//! nothing derived from them is flown.

mod common;
use common::*;

#[test]
fn corrupted_gyro_samples_are_rejected_and_never_flown() {
    let _turn = RUNS.lock().unwrap_or_else(|e| e.into_inner());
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
    run_ok(skybus().args(["run", "--quiet", "--duration", "4", "--out"]).arg(&dir).arg(&cfg));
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
    // The filter produced no output from a rejected sample: for each corrupted gyro release
    // (valid from t+1 ms), the filter release at t+1 ms has no fresh input and publishes nothing.
    let filtered: std::collections::HashSet<u64> = record(&dir, "gyro.filtered").iter().map(|r| r.0).collect();
    for at_ms in [1000u64, 1500, 2000, 2500] {
        for k in 0..3 {
            let filter_valid_from = (at_ms + k + 1 + 1) * 1_000_000;
            assert!(!filtered.contains(&filter_valid_from), "output derived from a rejected sample at {filter_valid_from}");
        }
        assert!(filtered.contains(&((at_ms + 5) * 1_000_000)), "the filter resumed after the fault");
    }
}

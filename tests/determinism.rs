//! The same deployment run twice as processes with the same seed produces bit-identical streams:
//! logical-time (LET) semantics, not luck of timing. A deadline miss is the only thing allowed to
//! break this, so the comparison stops at the first miss either run counted.

mod common;
use common::*;

#[test]
fn two_runs_with_the_same_seed_fly_identical_surface_commands() {
    let _turn = RUNS.lock().unwrap_or_else(|e| e.into_inner());
    let a = scratch("det-a");
    let b = scratch("det-b");
    let lockstep = scratch("det-lockstep");
    // The same deployment in one process on a virtual clock (DESIGN.md's time rules at work).
    run_ok(
        skybus()
            .args(["run", "--lockstep", "--duration", "6", "--out"])
            .arg(&lockstep),
    );
    let first_miss = |d: &std::path::Path| {
        report(d)["tasks"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|t| t["first_miss_s"].as_f64())
            .fold(f64::INFINITY, f64::min)
    };
    // On a shared VM the host can stall a core at any moment; a run needs a few miss-free seconds
    // to show anything. Retry (at most three times) a pair whose first miss came too early.
    let mut cutoff_s = 0.0;
    for attempt in 1..=3 {
        for d in [&a, &b] {
            run_ok(
                skybus()
                    .args(["run", "--quiet", "--duration", "6", "--out"])
                    .arg(d),
            );
        }
        cutoff_s = first_miss(&a).min(first_miss(&b));
        if cutoff_s >= 2.0 {
            break;
        }
        eprintln!("note: attempt {attempt}: a deadline miss at {cutoff_s} s (platform stall); running the pair again");
    }
    assert!(
        cutoff_s >= 2.0,
        "three pairs of runs never had 2 s without a deadline miss: {}",
        report(&a)["platform"]
    );
    // Outputs valid before the first miss (plus one autopilot LET of slack) must agree.
    let cutoff_ns = if cutoff_s.is_finite() {
        (cutoff_s * 1e9) as u64
    } else {
        u64::MAX
    };
    for topic in ["surface.cmd", "gyro.filtered", "aircraft.state", "imu.gyro"] {
        let ra: Vec<_> = record(&a, topic)
            .into_iter()
            .filter(|r| r.0 < cutoff_ns)
            .collect();
        let rb: Vec<_> = record(&b, topic)
            .into_iter()
            .filter(|r| r.0 < cutoff_ns)
            .collect();
        assert!(
            ra.len() > 100,
            "{topic}: only {} samples before the cutoff {cutoff_s} s",
            ra.len()
        );
        let rl: Vec<_> = record(&lockstep, topic)
            .into_iter()
            .filter(|r| r.0 < cutoff_ns)
            .collect();
        assert_eq!(ra.len(), rb.len(), "{topic}: different sample counts");
        assert_eq!(
            ra.len(),
            rl.len(),
            "{topic}: process run and lockstep differ in sample count"
        );
        for ((x, y), z) in ra.iter().zip(&rb).zip(&rl) {
            assert_eq!(
                x, y,
                "{topic}: the two process runs differ at logical {} ns",
                x.0
            );
            assert_eq!(
                x, z,
                "{topic}: process run and lockstep differ at logical {} ns",
                x.0
            );
        }
    }
    if cutoff_s.is_finite() {
        eprintln!("note: compared up to the first deadline miss at {cutoff_s} s");
    }
}

#[test]
fn a_different_seed_changes_the_sensor_stream() {
    // The comparison above would pass trivially if the noise ignored the seed; check it does not.
    use skybus::sim::gyro::{GyroNoise, GyroNoiseParams};
    let p = GyroNoiseParams {
        white_sigma: 0.008,
        flicker_sigma: 0.001,
        bias: 0.0,
        sample_rate_hz: 1000.0,
    };
    let mut x = GyroNoise::new(p, 42).unwrap();
    let mut y = GyroNoise::new(p, 43).unwrap();
    assert!((0..10).any(|_| x.sample() != y.sample()));
}

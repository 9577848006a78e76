//! `skybus doctor` against the machine that runs it: every fact it reports is read again here
//! from `/proc` and `/sys` (and the kernel config through `zcat`, a tool nobody here wrote), and
//! a run's report carries the same facts.

use crate::common::*;

fn file(p: &str) -> String {
    std::fs::read_to_string(p)
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

#[test]
fn doctor_reports_what_proc_and_sys_say_and_a_run_report_carries_it() {
    let turn = shared();
    let out = run_ok(skybus().args(["doctor", "--json", "--probe-seconds", "1"]));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let h = &v["host"];
    assert_eq!(h["kernel"], file("/proc/sys/kernel/osrelease"));
    assert_eq!(
        h["rt_runtime_us"].as_i64().unwrap().to_string(),
        file("/proc/sys/kernel/sched_rt_runtime_us")
    );
    assert_eq!(
        h["rt_period_us"].as_i64().unwrap().to_string(),
        file("/proc/sys/kernel/sched_rt_period_us")
    );
    assert_eq!(h["isolated_cpus"], file("/sys/devices/system/cpu/isolated"));
    assert_eq!(
        h["irq_default_affinity"],
        file("/proc/irq/default_smp_affinity")
    );
    let thp = file("/sys/kernel/mm/transparent_hugepage/enabled");
    if !thp.is_empty() {
        let chosen = thp.split_whitespace().find(|w| w.starts_with('[')).unwrap();
        assert_eq!(h["transparent_hugepages"], chosen.trim_matches(['[', ']']));
    }
    let mut rl = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut rl) };
    if rl.rlim_cur == libc::RLIM_INFINITY {
        assert!(h["memlock_limit_bytes"].is_null());
    } else {
        assert_eq!(h["memlock_limit_bytes"].as_u64(), Some(rl.rlim_cur));
    }
    let cpus = std::thread::available_parallelism().unwrap().get();
    assert_eq!(h["online_cpus"].as_u64(), Some(cpus as u64));
    // The preemption model: PREEMPT_RT from the version string, else the kernel config (unless
    // the command line or debugfs chose another at boot), read with zcat.
    let version = file("/proc/sys/kernel/version");
    let config = std::process::Command::new("zcat")
        .arg("/proc/config.gz")
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).to_string());
    let model = h["preemption"].as_str().unwrap();
    let source = h["preemption_source"].as_str().unwrap();
    if version.contains("PREEMPT_RT") {
        assert_eq!(model, "rt");
    } else if let (Some(c), true) = (&config, source.starts_with("/proc/config.gz")) {
        let key = match model {
            "none" => "CONFIG_PREEMPT_NONE=y",
            "voluntary" => "CONFIG_PREEMPT_VOLUNTARY=y",
            "full" => "CONFIG_PREEMPT=y",
            "lazy" => "CONFIG_PREEMPT_LAZY=y",
            other => panic!("model {other} from the config"),
        };
        assert!(
            c.lines().any(|l| l == key),
            "{key} not in the kernel config"
        );
        assert!(
            !file("/proc/cmdline").contains("preempt="),
            "the command line would override"
        );
    }
    assert_eq!(h["preempt_dynamic"], version.contains("PREEMPT_DYNAMIC"));
    if let Some(c) = &config {
        let hz = c
            .lines()
            .find_map(|l| l.strip_prefix("CONFIG_HZ="))
            .unwrap();
        assert_eq!(h["timer_hz"].as_u64().unwrap().to_string(), hz);
    }
    // Every check has a verdict and advice; the probe ran 1 s of 1 kHz sleeps on every CPU.
    let checks = v["checks"].as_array().unwrap();
    assert!(checks.len() >= 9);
    assert!(checks
        .iter()
        .all(|c| c["ok"].is_boolean() && !c["advice"].as_str().unwrap().is_empty()));
    let probe = v["wakeup_probe"].as_array().unwrap();
    assert_eq!(probe.len(), cpus);
    for p in probe {
        let l = &p["latency_us"];
        assert_eq!(l["count"], 1000, "{p}");
        assert!(l["p50"].as_f64().unwrap() <= l["p99"].as_f64().unwrap());
        assert!(l["p99"].as_f64().unwrap() <= l["max"].as_f64().unwrap());
    }
    for s in v["steal_share"].as_array().unwrap() {
        let x = s[1].as_f64().unwrap();
        assert!((0.0..=1.01).contains(&x), "{s}");
    }

    // A run's report says what it was measured on.
    drop(turn);
    let _turn = exclusive();
    let dir = scratch("doctor-run");
    run_ok(
        skybus()
            .args(["run", "--quiet", "--duration", "1", "--out"])
            .arg(&dir)
            .arg(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/config/determinism.toml"
            )),
    );
    let r = report(&dir);
    assert_eq!(r["platform"]["host"]["kernel"], h["kernel"]);
    assert_eq!(r["platform"]["host"]["preemption"], h["preemption"]);
    assert_eq!(r["platform"]["host"]["rt_runtime_us"], h["rt_runtime_us"]);
}

//! `skybus export systemd`: the units pass `systemd-analyze verify`, carry exactly the CPUs,
//! priorities and restart policy of `skybus check`'s plan, and — started in the order systemd
//! would start them, with a notify socket of our own standing in for systemd's — fly the
//! deployment to a complete report, a service killed and restarted by its unit included.

use crate::common::*;
use std::collections::{BTreeMap, BTreeSet};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn export(config: &Path, units: &Path, run_dir: &Path) {
    run_ok(
        skybus()
            .args(["export", "systemd"])
            .arg(config)
            .arg(units)
            .arg("--run-dir")
            .arg(run_dir),
    );
}

/// `[Section] Key=Value` of a unit file (the last value of a repeated key).
fn keys(text: &str) -> BTreeMap<String, String> {
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with('['))
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

fn unit(units: &Path, name: &str) -> BTreeMap<String, String> {
    keys(&std::fs::read_to_string(units.join(name)).unwrap_or_else(|e| panic!("{name}: {e}")))
}

fn short_deployment(dir: &Path, seconds: f64) -> PathBuf {
    let text = default_toml().replace("duration_s = 20.0", &format!("duration_s = {seconds}"));
    write_deployment(dir, "short.toml", &text)
}

#[test]
fn units_verify_and_match_the_plan() {
    let _turn = shared();
    let dir = scratch("systemd-verify");
    let config = short_deployment(&dir, 20.0);
    let units = dir.join("units");
    export(&config, &units, Path::new("/var/lib/skybus/default"));

    let mut files: Vec<PathBuf> = std::fs::read_dir(&units)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .collect();
    files.sort();
    assert_eq!(files.len(), 14 + 2, "{files:?}");
    let verify = Command::new("systemd-analyze")
        .arg("verify")
        .args(&files)
        .output()
        .expect("systemd-analyze (apt install systemd; .ci/run does)");
    let err = String::from_utf8_lossy(&verify.stderr);
    assert!(verify.status.success(), "systemd-analyze verify: {err}");
    assert!(!err.contains("skybus-"), "systemd-analyze complains: {err}");

    // The plan, as `check` computes it.
    let check = run_ok(skybus().args(["check", "--json"]).arg(&config));
    let check: serde_json::Value = serde_json::from_slice(&check.stdout).unwrap();
    let mut cores: BTreeMap<String, BTreeSet<u64>> = BTreeMap::new();
    let mut priority: BTreeMap<String, u64> = BTreeMap::new();
    for c in check["cores"].as_array().unwrap() {
        for t in c["tasks"].as_array().unwrap() {
            let s = t["service"].as_str().unwrap().to_string();
            cores
                .entry(s.clone())
                .or_default()
                .insert(t["core"].as_u64().unwrap());
            let p = priority.entry(s).or_default();
            *p = (*p).max(t["priority"].as_u64().unwrap());
        }
    }
    let loaded = crate::common::load(Some(&config));
    for s in &loaded.deployment.services {
        let u = unit(&units, &format!("skybus-default-{}.service", s.name));
        let background = s.tasks.iter().all(|t| t.is_background());
        if background {
            assert_eq!(u["CPUSchedulingPolicy"], "other", "{}", s.name);
        } else {
            assert_eq!(u["CPUSchedulingPolicy"], "fifo", "{}", s.name);
            assert_eq!(
                u["CPUSchedulingPriority"],
                priority[&s.name].to_string(),
                "{}",
                s.name
            );
            let want: Vec<String> = cores[&s.name].iter().map(|c| c.to_string()).collect();
            assert_eq!(u["CPUAffinity"], want.join(" "), "{}", s.name);
        }
        let restart = match s.restart {
            skybus::config::RestartPolicy::Never => "no",
            skybus::config::RestartPolicy::OnFailure => "on-failure",
            skybus::config::RestartPolicy::Always => "always",
        };
        assert_eq!(u["Restart"], restart, "{}", s.name);
        assert_eq!(u["RestartSec"], format!("{}ms", s.backoff_ms));
        assert_eq!(u["StartLimitBurst"], (s.max_restarts + 1).to_string());
        assert_eq!(u["LimitMEMLOCK"], "infinity");
        assert_eq!(u["RemoveIPC"], "no");
        assert_eq!(u["BindsTo"], "skybus-default-run.service");
        assert_eq!(u["After"], "skybus-default-run.service");
        let exec: Vec<&str> = u["ExecStart"].split_whitespace().collect();
        assert!(Path::new(exec[0]).is_file(), "{}", exec[0]);
        assert!(exec.windows(2).any(|w| w == ["--service", s.name.as_str()]));
    }
    let target = unit(&units, "skybus-default.target");
    for s in &loaded.deployment.services {
        assert!(target["Wants"].contains(&format!("skybus-default-{}.service", s.name)));
    }
    assert!(target["Wants"].contains("skybus-default-run.service"));

    // An unschedulable deployment exports nothing, as `run` refuses it.
    let bad = default_toml()
        .replace("wcet_us = 50\ncore = 0", "wcet_us = 600\ncore = 0")
        .replace("wcet_us = 200\ncore = 0", "wcet_us = 5000\ncore = 0");
    let bad = write_deployment(&dir, "bad.toml", &bad);
    let out = skybus()
        .args(["export", "systemd"])
        .arg(&bad)
        .arg(dir.join("bad-units"))
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("refused"));
}

/// `ExecStart=` split into a command, with the notify socket systemd would give it.
fn start(units: &Path, name: &str, notify: &Path) -> Child {
    let u = unit(units, name);
    let argv: Vec<&str> = u["ExecStart"].split_whitespace().collect();
    Command::new(argv[0])
        .args(&argv[1..])
        .env("NOTIFY_SOCKET", notify)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn wait_ready(sock: &UnixDatagram, n: usize, what: &str) {
    let mut buf = [0u8; 256];
    for i in 0..n {
        let len = sock
            .recv(&mut buf)
            .unwrap_or_else(|e| panic!("{what}: {i} of {n} READY=1 before {e}"));
        assert_eq!(&buf[..len], b"READY=1", "{what}");
    }
}

#[test]
fn the_units_fly_the_deployment() {
    let _g = exclusive();
    let dir = scratch("systemd-fly");
    let config = short_deployment(&dir, 6.0);
    let units = dir.join("units");
    let run_dir = dir.join("run");
    export(&config, &units, &run_dir);
    let notify_path = dir.join("notify.sock");
    let sock = UnixDatagram::bind(&notify_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_secs(60)))
        .unwrap();

    // systemd's order: the run unit until it is ready, then every service after it.
    let mut run = start(&units, "skybus-default-run.service", &notify_path);
    wait_ready(&sock, 1, "the run unit");
    assert!(run_dir.join("plan.json").is_file());
    let loaded = crate::common::load(Some(&config));
    let mut services: Vec<Child> = loaded
        .deployment
        .services
        .iter()
        .map(|s| {
            start(
                &units,
                &format!("skybus-default-{}.service", s.name),
                &notify_path,
            )
        })
        .collect();
    wait_ready(&sock, services.len(), "the service units");

    // Kill the IMU once it flies; its unit (Restart=on-failure) starts it again.
    let t0 = Instant::now();
    while !run_dir.join("start").exists() {
        assert!(t0.elapsed() < Duration::from_secs(30), "no epoch was set");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(1500));
    let imu = loaded
        .deployment
        .services
        .iter()
        .position(|s| s.name == "imu")
        .unwrap();
    services[imu].kill().unwrap();
    assert!(!services[imu].wait().unwrap().success());
    std::thread::sleep(Duration::from_millis(100)); // RestartSec
    services.push(start(&units, "skybus-default-imu.service", &notify_path));
    wait_ready(&sock, 1, "the restarted imu");

    let st = run.wait().unwrap();
    assert!(st.success(), "the run unit failed: {st}");
    for mut s in services {
        let _ = s.wait();
    }
    let r = report(&run_dir);
    for t in r["tasks"].as_array().unwrap() {
        assert!(
            t["releases"].as_u64().unwrap() > 0,
            "{} never ran",
            t["name"]
        );
    }
    let svc = |name: &str| service(&r, name).clone();
    assert_eq!(svc("imu")["restarts"], 1, "{}", svc("imu"));
    assert_eq!(svc("aircraft")["restarts"], 0);
    assert_eq!(svc("imu")["exits"][0], "ended without metrics (killed?)");
    // The restarted imu joined the timeline where it stood, not at zero.
    assert!(
        task(&r, "gyro")["late_start"].as_u64().unwrap() > 1000,
        "{}",
        task(&r, "gyro")
    );
    assert!(run_dir.join("report.txt").is_file() && run_dir.join("record.mcap").is_file());
    assert!(
        leftovers_of(run.id()).is_empty(),
        "{:?}",
        leftovers_of(run.id())
    );
}

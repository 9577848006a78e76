//! Without root, skybus still runs, on every box: a user without CAP_SYS_NICE, CAP_IPC_LOCK or a
//! large RLIMIT_MEMLOCK gets a complete report that says `"realtime": false` and which privilege
//! was missing, even right after root has run (whose iceoryx2 files other users cannot enter).
//!
//! As root (CI), the test runs skybus as `nobody` through `setpriv`, with RLIMIT_MEMLOCK at 8 MiB
//! and RLIMIT_RTPRIO at 0 — what a fresh user account has. Run as any other user it runs skybus
//! as that user, with whatever limits it has.

use crate::common::*;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::os::unix::process::CommandExt;
use std::path::Path;

fn is_root() -> bool {
    unsafe { libc::geteuid() == 0 }
}

/// A fresh output directory at `path` that the unprivileged user may write.
fn writable_by_anyone(path: &Path) {
    let _ = std::fs::remove_dir_all(path);
    std::fs::create_dir_all(path).unwrap();
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o777)).unwrap();
}

/// `skybus ARGS` as an unprivileged user: `nobody` when we are root, else ourselves.
fn unprivileged(args: &[&str], out: &Path) -> std::process::Output {
    let bin = env!("CARGO_BIN_EXE_skybus");
    let mut cmd = if is_root() {
        let mut c = as_nobody(std::path::Path::new(bin));
        // SAFETY: only async-signal-safe setrlimit calls between fork and exec.
        unsafe {
            c.pre_exec(|| {
                let memlock = libc::rlimit {
                    rlim_cur: 8 << 20,
                    rlim_max: 8 << 20,
                };
                let rtprio = libc::rlimit {
                    rlim_cur: 0,
                    rlim_max: 0,
                };
                libc::setrlimit(libc::RLIMIT_MEMLOCK, &memlock);
                libc::setrlimit(libc::RLIMIT_RTPRIO, &rtprio);
                Ok(())
            });
        }
        c.env("HOME", "/tmp").env_remove("SKYBUS_IPC_ROOT");
        c
    } else {
        std::process::Command::new(bin)
    };
    cmd.args(args).arg("--out").arg(out);
    cmd.output().expect("start skybus")
}

#[test]
fn an_unprivileged_user_gets_a_complete_report_right_after_a_root_run() {
    let _turn = exclusive();
    if is_root() {
        // Root runs first and leaves its iceoryx2 root behind, as on any shared box; the
        // iceoryx2 default root, owner-only, is what broke other users before.
        let root_run = scratch("unpriv-root-first");
        run_ok(
            skybus()
                .args(["run", "--quiet", "--duration", "1", "--out"])
                .arg(&root_run),
        );
        let _ = std::fs::create_dir_all("/tmp/iceoryx2");
        let _ = std::fs::set_permissions("/tmp/iceoryx2", std::fs::Permissions::from_mode(0o750));
    } else {
        eprintln!("note: not root: running as this user with its own limits");
    }
    // The output directory must be the user's to write.
    let out = std::env::temp_dir().join(format!("skybus-unpriv-{}", std::process::id()));
    writable_by_anyone(&out);

    let o = unprivileged(&["run", "--quiet", "--duration", "3"], &out);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success(),
        "unprivileged run failed: {}\nstdout:\n{}\nstderr:\n{stderr}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
    );
    let r = report(&out);
    let p = &r["privileges"];
    if is_root() {
        assert_eq!(r["realtime"], false, "{p}");
        assert_eq!(p["sched_fifo"], false, "{p}");
        assert_eq!(p["memlock_limit_bytes"], 8 << 20, "{p}");
        assert_ne!(
            p["memory_lock"], "all",
            "MCL_FUTURE under a finite limit breaks mappings: {p}"
        );
        // Affinity needs no privilege: it is kept even when FIFO and locking are not.
        assert_eq!(p["affinity"], true, "{p}");
        assert!(!p["notes"].as_array().unwrap().is_empty(), "{p}");
        // One warning for the whole run, naming what is missing, not one per service.
        assert_eq!(stderr.matches("warning").count(), 1, "{stderr}");
        assert!(stderr.contains("SCHED_FIFO"), "{stderr}");
        // Its iceoryx2 files live in a root of its own, private to it.
        let root = Path::new("/tmp/skybus-65534");
        let m = std::fs::metadata(root).expect("nobody's iceoryx2 root");
        assert_eq!(m.uid(), NOBODY);
        assert_eq!(m.mode() & 0o077, 0, "owner-only");
    }
    // A complete report: every task of every service ran its timeline or accounts for it.
    let tasks = r["tasks"].as_array().unwrap();
    assert_eq!(tasks.len(), 14);
    for t in tasks {
        let period_us = t["period_us"].as_f64().unwrap();
        let expected = (3.0e6 / period_us).ceil() as u64;
        let accounted: u64 = ["releases", "skipped", "late_start"]
            .iter()
            .map(|k| t[*k].as_u64().unwrap())
            .sum();
        assert_eq!(accounted, expected, "{}", t["name"]);
        assert!(t["releases"].as_u64().unwrap() > 0, "{}", t["name"]);
    }
    for s in r["services"].as_array().unwrap() {
        assert_eq!(s["exits"][0], "exit 0", "{s}; health: {}", r["health"]);
    }
    assert!(r["flight"]["captures"][0]["to_deg"] == 30.0);
    // It left no shared memory and no empty node directories behind.
    let launcher_files: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| {
            e.metadata().is_ok_and(|m| {
                m.uid()
                    == if is_root() {
                        NOBODY
                    } else {
                        unsafe { libc::getuid() }
                    }
            })
        })
        .filter(|e| e.file_name().to_string_lossy().starts_with("skybus"))
        .map(|e| e.path())
        .collect();
    assert!(
        launcher_files.is_empty(),
        "left in /dev/shm: {launcher_files:?}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// What only root may set up — deadline reservations, per-core cpusets, memory and pids
/// limits — degrades for anyone else as SCHED_FIFO does: one warning naming each, a report
/// whose `privileges` says which were not enforced, and a complete run; under
/// `realtime = "require"` the run is refused before a service starts, naming what is missing.
#[test]
fn without_privileges_deadline_cpusets_and_limits_degrade_with_one_warning_or_refuse() {
    let _turn = exclusive();
    let out = std::env::temp_dir().join(format!("skybus-unpriv-dl-{}", std::process::id()));
    writable_by_anyone(&out);
    let asks = [
        "--set",
        "exec.policy=deadline",
        "--set",
        "service.deck-predictor.memory_limit_mib=400",
        "--set",
        "service.ins-corrector.pids_limit=64",
    ];
    let mut args = vec!["run", "--quiet", "--duration", "2"];
    args.extend(asks);
    let o = unprivileged(&args, &out);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{}\n{stderr}", o.status);
    let r = report(&out);
    let p = &r["privileges"];
    if is_root() {
        // Said once, in the launcher's privilege warning, not once per task or service.
        let said: Vec<_> = stderr
            .lines()
            .filter(|l| l.contains("SCHED_DEADLINE") || l.contains("partition"))
            .collect();
        assert_eq!(said.len(), 1, "{stderr}");
        assert!(said[0].starts_with("skybus: warning:"), "{stderr}");
        for what in [
            "SCHED_DEADLINE",
            "cpusets",
            "memory and pids limits",
            "SCHED_FIFO",
            "deck-predictor, ins-corrector",
        ] {
            assert!(said[0].contains(what), "{what}: {stderr}");
        }
        assert_eq!(p["deadline"], false, "{p}");
        assert_eq!(p["cpusets"], false, "{p}");
        assert_eq!(p["memory_limits"], false, "{p}");
    }
    for t in r["tasks"].as_array().unwrap() {
        assert!(t["releases"].as_u64().unwrap() > 0, "{}", t["name"]);
    }
    for s in r["services"].as_array().unwrap() {
        assert_eq!(s["exits"][0], "exit 0", "{s}; health: {}", r["health"]);
    }
    if is_root() {
        let mut args = vec![
            "run",
            "--quiet",
            "--duration",
            "2",
            "--set",
            "exec.realtime=require",
        ];
        args.extend(asks);
        let refused = out.join("refused");
        writable_by_anyone(&refused);
        let o = unprivileged(&args, &refused);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "require must refuse: {stderr}");
        assert!(stderr.contains("realtime = \"require\", but"), "{stderr}");
        for what in ["SCHED_DEADLINE", "cpusets", "/sys/fs/cgroup/memory"] {
            assert!(stderr.contains(what), "{what}: {stderr}");
        }
        assert!(!refused.join("pids").exists(), "no service was started");
    }
    let _ = std::fs::remove_dir_all(&out);
}

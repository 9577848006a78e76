//! Shared memory that only the deployment can touch: while a run flies, a process of another
//! user (`nobody`, through setpriv) can neither join its iceoryx2 domain — to subscribe or to
//! publish — nor open its shared-memory files or status pages, and is told so; and a second
//! deployment flying beside it neither sees nor disturbs it.

use crate::common::*;

#[test]
fn another_user_cannot_touch_a_run_and_a_second_run_cannot_disturb_it() {
    let _turn = exclusive();
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("SKIPPED: needs root to act as another user (CI runs as root)");
        return;
    }
    let dir = scratch("lockdown");
    // The run directory itself is readable: the protection is the shared memory's, not a
    // hidden connect.json.
    let mut first = skybus()
        .args(["run", "--quiet", "--duration", "8", "--out"])
        .arg(&dir)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let connect = dir.join("connect.json");
    let t0 = std::time::Instant::now();
    while !(connect.exists() && dir.join("pids").join("aircraft.0").exists()) {
        assert!(t0.elapsed().as_secs() < 30);
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(1500));
    // The world may read the directory (e.g. /tmp), not the memory.
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).unwrap();

    // A foreign subscriber (the iceoryx2 Python binding) as nobody: refused at the domain.
    let sub = as_nobody(&python())
        .arg(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/read_topic.py"))
        .arg(&connect)
        .args(["aircraft.state", "1"])
        .output()
        .unwrap();
    assert!(
        !sub.status.success(),
        "nobody read the topic: {}",
        String::from_utf8_lossy(&sub.stdout)
    );
    let err = String::from_utf8_lossy(&sub.stderr);
    assert!(err.contains("NodeCreationFailure"), "{err}");
    // A foreign publisher the same (the bank command topic of the operator console).
    let publ = as_nobody(&python())
        .arg(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/command_bank.py"))
        .arg(&connect)
        .args(["surface.cmd", "10", "1"])
        .output()
        .unwrap();
    assert!(!publ.status.success(), "nobody published");
    let err = String::from_utf8_lossy(&publ.stderr);
    assert!(err.contains("NodeCreationFailure"), "{err}");
    // The segments and the status pages are owner-only: not even readable.
    let files = leftovers_of(first.id());
    assert!(files.iter().any(|f| f.starts_with("/dev/shm")), "{files:?}");
    for f in files.iter().filter(|f| f.starts_with("/dev/shm")).take(20) {
        let cat = as_nobody(std::path::Path::new("/usr/bin/head"))
            .args(["-c", "1"])
            .arg(f)
            .output()
            .unwrap();
        assert!(!cat.status.success(), "nobody read {}", f.display());
    }
    // skybus's own tools say why.
    let top = as_nobody(std::path::Path::new(env!("CARGO_BIN_EXE_skybus")))
        .args(["top", "--once"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(top.status.code(), Some(1));
    let err = String::from_utf8_lossy(&top.stderr);
    assert!(err.contains("belongs to another user"), "{err}");

    // A second deployment beside it, same topics, same cores: its own domain.
    let second = scratch("lockdown-second");
    run_ok(
        skybus()
            .args(["run", "--quiet", "--duration", "2", "--out"])
            .arg(&second),
    );
    assert!(first.wait().unwrap().success());
    let r = report(&dir);
    for t in r["topics"].as_array().unwrap() {
        // Nothing foreign or garbled reached the first run's readers, and they saw no more
        // than its own writer published. (A reader delayed by the two runs' contention for the
        // same cores may lose samples to its own queue — `dropped` — which is timing, not
        // disturbance of the data; a review run saw 17 of 7935 under a host stall.)
        assert_eq!(t["rejected"], 0, "{t}");
        let n = |k: &str| t[k].as_u64().unwrap();
        assert!(
            n("received") + n("dropped") <= n("published") * n("readers"),
            "{t}"
        );
        if n("dropped") > 0 {
            eprintln!(
                "note: {} samples dropped by a late reader: {t}",
                n("dropped")
            );
        }
    }
    for s in r["services"].as_array().unwrap() {
        assert_eq!(s["restarts"], 0, "{s}");
    }
    for t in r["tasks"].as_array().unwrap() {
        assert_eq!(
            t["counters"]["writer_restarts"].as_u64().unwrap_or(0),
            0,
            "a second writer appeared: {t}"
        );
    }
}

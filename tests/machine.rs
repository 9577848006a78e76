//! Machine-wide admission: a deployment is admitted only if the union of its task set and those
//! already flying at SCHED_FIFO on this machine passes the response-time analysis. Two that fit
//! fly together; one that fits alone but not beside the other is refused with the task, the
//! core and the numbers, and admitted once the other has ended.

use crate::common::*;

#[test]
fn two_that_fit_fly_together_and_two_that_do_not_are_refused() {
    let _turn = exclusive();
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("SKIPPED: without SCHED_FIFO nothing is admitted machine-wide (CI runs as root)");
        return;
    }
    let dir = scratch("machine");
    let registry = dir.join("admitted");
    // The default deployment with a filter that fills CPU 0: schedulable on its own.
    let heavy = default_toml()
        .replacen("name = \"default\"", "name = \"heavy\"", 1)
        .replacen("wcet_us = 50\ncore = 0", "wcet_us = 960\ncore = 0", 1);
    let heavy = write_deployment(&dir, "heavy.toml", &heavy);
    run_ok(skybus().arg("check").arg(&heavy));

    let mut first = skybus()
        .args(["run", "--quiet", "--duration", "8", "--out"])
        .arg(dir.join("first"))
        .env("SKYBUS_ADMISSION_DIR", &registry)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let listing = registry.join(format!("{}.json", first.id()));
    let t0 = std::time::Instant::now();
    while !listing.exists() {
        assert!(
            t0.elapsed().as_secs() < 30,
            "the first deployment was never listed"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }

    // Does not fit beside it: refused before anything starts.
    let out = skybus()
        .args(["run", "--quiet", "--duration", "2", "--out"])
        .arg(dir.join("heavy"))
        .arg(&heavy)
        .env("SKYBUS_ADMISSION_DIR", &registry)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("would miss its deadline")
            && err.contains("CPU 0")
            && err.contains(&format!("`default` (pid {})", first.id())),
        "{err}"
    );
    assert!(!dir.join("heavy").join("report.json").exists());

    // Fits beside it: flies, and so does the first.
    run_ok(
        skybus()
            .args(["run", "--quiet", "--duration", "2", "--out"])
            .arg(dir.join("second"))
            .env("SKYBUS_ADMISSION_DIR", &registry),
    );
    assert!(first.wait().unwrap().success());
    assert!(
        !listing.exists(),
        "the first deployment's listing outlived it"
    );

    // Alone on the machine again, the heavy one is admitted.
    run_ok(
        skybus()
            .args(["run", "--quiet", "--duration", "1", "--out"])
            .arg(dir.join("heavy-later"))
            .arg(&heavy)
            .env("SKYBUS_ADMISSION_DIR", &registry),
    );
}

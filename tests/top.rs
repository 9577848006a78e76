//! `skybus top` in a real terminal (tmux): it attaches to a running deployment, shows every task
//! and topic with live rates, quits on `q` without disturbing the run, and a second one leaves
//! by itself when the deployment ends.

use crate::common::*;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

fn tmux(socket: &str, args: &[&str]) -> std::process::Output {
    Command::new("tmux")
        .arg("-L")
        .arg(socket)
        .args(args)
        .output()
        .expect("tmux (apt install tmux; .ci/run does)")
}

fn capture(socket: &str, session: &str) -> String {
    String::from_utf8_lossy(&tmux(socket, &["capture-pane", "-p", "-t", session]).stdout).into()
}

/// Waits up to `limit` for `f` to give a value.
fn wait_for<T>(limit: Duration, what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let t0 = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(t0.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The numbers of a task row in the pane: (rate Hz, health).
fn task_row(pane: &str, key: &str) -> Option<(f64, String)> {
    let line = pane
        .lines()
        .find(|l| l.trim_start_matches(['│', ' ']).starts_with(key))?;
    let cells: Vec<&str> = line.trim_matches(['│', ' ']).split_whitespace().collect();
    // TASK CORE PRIO RATE LAST PEAK P99 MISS BUDGET STALE RST HEALTH
    Some((cells.get(3)?.parse().ok()?, cells.last()?.to_string()))
}

#[test]
fn nothing_running_is_said_clearly() {
    let _turn = shared();
    let root = scratch("top-empty-root");
    let out = skybus()
        .arg("top")
        .env("SKYBUS_IPC_ROOT", &root)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no skybus deployment is running"), "{err}");

    let out = skybus().args(["top", "/nonexistent/run"]).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("/nonexistent/run") && err.contains("plan.json"),
        "{err}"
    );
}

#[test]
fn top_in_a_real_terminal() {
    let _g = exclusive();
    let dir = scratch("top-run");
    let root = scratch("top-root");
    let socket = format!("skybus-top-{}", std::process::id());
    let bin = env!("CARGO_BIN_EXE_skybus");
    let mut run = skybus()
        .args(["run", "--quiet", "--duration", "14", "--out"])
        .arg(&dir)
        .env("SKYBUS_IPC_ROOT", &root)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Attached once the run is flying.
    wait_for(Duration::from_secs(30), "the run to fly", || {
        let out = Command::new(bin)
            .args(["top", "--once"])
            .arg(&dir)
            .output()
            .ok()?;
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        (out.status.success() && task_row(&text, "aircraft/plant")?.0 > 0.0).then_some(())
    });

    // The first top finds the only run by itself, and quits on `q`.
    let exit_file = dir.join("top-exit");
    let cmd = format!(
        "env SKYBUS_IPC_ROOT={} {bin} top; echo $? > {}; sleep 60",
        root.display(),
        exit_file.display()
    );
    let st = tmux(
        &socket,
        &[
            "new-session",
            "-d",
            "-s",
            "top",
            "-x",
            "200",
            "-y",
            "50",
            &cmd,
        ],
    );
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let pane = wait_for(Duration::from_secs(20), "every task with a rate", || {
        let p = capture(&socket, "top");
        let tasks = [
            "aircraft/plant",
            "imu/gyro",
            "gyro-filter/filter",
            "roll-autopilot/autopilot",
            "ship/ship",
            "deck-predictor/deck",
        ];
        tasks
            .iter()
            .all(|t| task_row(&p, t).is_some_and(|(rate, health)| rate > 0.0 && health == "ok"))
            .then_some(p)
    });
    assert!(pane.contains("skybus top — `default`"), "{pane}");
    for topic in [
        "aircraft.state",
        "surface.cmd",
        "ship.link",
        "deck.prediction",
    ] {
        assert!(pane.contains(topic), "topic {topic} missing:\n{pane}");
    }
    // The 1 kHz plant at about 1 kHz: rates are measured, not made up (a wide band: the
    // host's weather moves them, the order of magnitude it cannot).
    let (rate, _) = task_row(&pane, "aircraft/plant").unwrap();
    assert!(
        (300.0..3000.0).contains(&rate),
        "plant at {rate} Hz:\n{pane}"
    );
    tmux(&socket, &["send-keys", "-t", "top", "q"]);
    let code = wait_for(Duration::from_secs(10), "top to quit on q", || {
        std::fs::read_to_string(&exit_file)
            .ok()
            .filter(|s| !s.is_empty())
    });
    assert_eq!(code.trim(), "0", "top's exit status");
    assert!(
        run.try_wait().unwrap().is_none(),
        "quitting top ended the run"
    );

    // A second top, given the directory, leaves by itself at the end.
    let end_file = dir.join("top-end");
    let cmd = format!(
        "{bin} top {}; echo $? > {}; sleep 60",
        dir.display(),
        end_file.display()
    );
    tmux(
        &socket,
        &[
            "new-session",
            "-d",
            "-s",
            "end",
            "-x",
            "200",
            "-y",
            "50",
            &cmd,
        ],
    );
    let code = wait_for(Duration::from_secs(60), "top to leave at the end", || {
        std::fs::read_to_string(&end_file)
            .ok()
            .filter(|s| !s.is_empty())
    });
    assert_eq!(code.trim(), "0");
    let pane = capture(&socket, "end");
    assert!(pane.contains("deployment `default` ended"), "{pane}");
    tmux(&socket, &["kill-server"]);

    let st = run.wait().unwrap();
    assert!(st.success(), "the run failed with top attached");
    let r = report(&dir);
    for s in r["services"].as_array().unwrap() {
        assert_eq!(s["restarts"], 0, "{}", s["name"]);
    }
    for t in r["tasks"].as_array().unwrap() {
        assert!(t["releases"].as_u64().unwrap() > 0, "{}", t["name"]);
    }
    // The run's pages go with its domain.
    let pid = run.id();
    assert!(leftovers_of(pid).is_empty(), "{:?}", leftovers_of(pid));
    assert!(!Path::new(&root.join("runs").join(pid.to_string())).exists());
}

//! A participant nobody here wrote: the iceoryx2 Python binding (PyPI `iceoryx2` 0.10), with no
//! hand-written shared-memory code, joins a running deployment knowing only `DIR/connect.json`
//! and reads a topic live. What it decodes must be, bit for bit, what the deployment recorded.

use crate::common::*;
use std::path::Path;
use std::time::{Duration, Instant};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Starts `skybus run … --out DIR CFG` and waits until its `connect.json` is there: what a
/// foreign participant needs to join.
fn start_until_connect(dir: &Path, cfg: &Path, args: &[&str]) -> std::process::Child {
    let run = skybus()
        .arg("run")
        .args(args)
        .args(["--quiet", "--out"])
        .arg(dir)
        .arg(cfg)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !dir.join("connect.json").exists() {
        assert!(t0.elapsed() < Duration::from_secs(30), "no connect.json");
        std::thread::sleep(Duration::from_millis(20));
    }
    run
}

/// Runs the foreign participant `script` (tests/python) with `args` beside the running `run`,
/// waits for both, and returns what the script printed (one JSON object).
fn participant(
    run: &mut std::process::Child,
    script: &str,
    args: &[&std::ffi::OsStr],
) -> serde_json::Value {
    let out = std::process::Command::new(python())
        .arg(Path::new(ROOT).join("tests/python").join(script))
        .args(args)
        .current_dir(Path::new(ROOT).join("tests/python"))
        .output()
        .unwrap();
    assert!(run.wait().unwrap().success(), "the run failed");
    assert!(
        out.status.success(),
        "{script} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// `skybus replay DIR/record.mcap` feeds the external participant's `topic` back to its
/// consumers from their receipts, at the releases that saw each sample, and every recomputed
/// topic is what was flown (see `common::assert_replays`).
fn replays_feeding(dir: &Path, topic: &str) {
    let r = assert_replays(dir);
    assert!(
        r["inputs"].as_array().unwrap().iter().any(|i| i == topic),
        "`{topic}` not fed: {r}"
    );
    let receipts = std::fs::read_dir(dir.join("record"))
        .unwrap()
        .filter_map(|e| e.ok())
        .any(|e| {
            e.file_name()
                .to_string_lossy()
                .starts_with(&format!("{topic}@"))
        });
    assert!(receipts, "no receipts of `{topic}` recorded");
}

#[test]
fn the_iceoryx2_python_binding_reads_a_live_topic_from_connect_json() {
    let py = python();
    let _turn = exclusive();
    let dir = scratch("foreign-read");
    let mut run = skybus()
        .args(["run", "--quiet", "--duration", "4", "--out"])
        .arg(&dir)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // connect.json exists as soon as the domain does, before the services fly.
    let connect = dir.join("connect.json");
    let t0 = Instant::now();
    while !dir.join("pids").join("aircraft.0").exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the run never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        connect.exists(),
        "connect.json is written before the services start"
    );
    let out = std::process::Command::new(&py)
        .arg(Path::new(ROOT).join("tests/python/read_topic.py"))
        .arg(&connect)
        .args(["aircraft.state", "2.0"])
        .output()
        .unwrap();
    assert!(run.wait().unwrap().success());
    assert!(
        out.status.success(),
        "python reader failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let got: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(got["type_name"], "skybus.AircraftState.v1");
    let n = got["received"].as_u64().unwrap();
    assert!(n > 100, "only {n} samples in 2 s of a 1 kHz topic: {got}");
    assert_eq!(got["logical_time_increasing"], true);
    // The last sample Python decoded is, field for field, a row the recorder wrote.
    let last = &got["last"];
    assert_eq!(last["header.flags"], 1, "VALID");
    let logical = last["header.logical_ns"].as_u64().unwrap();
    let row = record(&dir, "aircraft.state")
        .into_iter()
        .find(|r| r.0 == logical)
        .expect("the sample Python read was recorded");
    let names = [
        "bank_rad",
        "roll_rate_rad_s",
        "yaw_rate_rad_s",
        "sideslip_rad",
        "aileron_rad",
        "rudder_rad",
        "sim_time_s",
    ];
    for (i, name) in names.iter().enumerate() {
        let recorded: f64 = row.2[i].parse().unwrap();
        let decoded = last[format!("{name}#bits")].as_u64().unwrap();
        assert_eq!(
            decoded,
            recorded.to_bits(),
            "{name} at logical {logical}: Python {}, recorded {recorded}",
            last[*name]
        );
    }
}

#[test]
fn a_python_console_commands_the_bank_angle_and_bad_commands_are_refused() {
    let _py = python();
    let _turn = exclusive();
    let dir = scratch("foreign-command");
    let cfg = Path::new(ROOT).join("config/operator-console.toml");
    // An external participant cannot follow a virtual clock: lockstep says so.
    let out = skybus()
        .args(["run", "--lockstep", "--out"])
        .arg(&dir)
        .arg(&cfg)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("external participants"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut run = start_until_connect(&dir, &cfg, &["--duration", "12"]);
    // The console: one NaN, one 80° command, then 20° at 20 Hz for 7 s; then it goes quiet.
    let connect = dir.join("connect.json");
    let sent = participant(
        &mut run,
        "command_bank.py",
        &[
            connect.as_os_str(),
            "bank.command".as_ref(),
            "20".as_ref(),
            "7".as_ref(),
        ],
    );
    let r = report(&dir);
    // Both bad commands were rejected and counted; every good one was received.
    let t = topic(&r, "bank.command");
    assert_eq!(t["rejected"], 2, "{t}");
    assert!(
        t["received"].as_u64().unwrap() >= sent["good_sent"].as_u64().unwrap(),
        "{t} {sent}"
    );
    // The autopilot flew the console's command, never a rejected one: its bank command (slewed)
    // reaches 20° and never exceeds it, and the aircraft banks to within 1° of it and stays
    // there after the console went quiet (the last valid command is held).
    let target = 20f64.to_radians();
    let cmds = record(&dir, "surface.cmd");
    let bank_cmd: Vec<f64> = cmds.iter().map(|c| c.2[2].parse().unwrap()).collect();
    assert!(bank_cmd
        .iter()
        .all(|b| b.is_finite() && *b <= target + 1e-12));
    assert!(
        bank_cmd.iter().any(|b| (b - target).abs() < 1e-12),
        "the command never reached 20°"
    );
    assert!((bank_cmd.last().unwrap() - target).abs() < 1e-12);
    let states = record(&dir, "aircraft.state");
    let final_bank: f64 = states.last().unwrap().2[0].parse().unwrap();
    assert!(
        (final_bank - target).abs() < 1f64.to_radians(),
        "final bank {}°",
        final_bank.to_degrees()
    );
    // connect.json names the console as the topic's writer.
    let connect: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("connect.json")).unwrap()).unwrap();
    assert_eq!(
        connect["topics"]["bank.command"]["writer"],
        "external/console"
    );
    // The console's commands replay as the autopilot saw them.
    drop(_turn); // the replay is not real time: beside other tests
    let _turn = shared();
    replays_feeding(&dir, "bank.command");
}

#[test]
fn detector_electronics_outside_skybus_feed_the_sun_sensor() {
    let _py = python();
    let _turn = exclusive();
    let dir = scratch("foreign-sun");
    let cfg = Path::new(ROOT).join("config/sun-hil.toml");
    let mut run = start_until_connect(&dir, &cfg, &[]);
    // The electronics: one sample with a NaN signal, then 20 Hz for 6 s; then they go quiet.
    let (connect, layout) = (
        dir.join("connect.json"),
        Path::new(ROOT).join("config/sun-sensor-13.toml"),
    );
    let sent = participant(
        &mut run,
        "sun_detectors.py",
        &[
            connect.as_os_str(),
            "sun.signals".as_ref(),
            "6".as_ref(),
            layout.as_os_str(),
        ],
    );
    assert_eq!(sent["detectors"], 13);
    let r = report(&dir);
    // The NaN sample was refused and counted, never solved.
    let t = topic(&r, "sun.signals");
    assert_eq!(t["rejected"], 1, "{t}");
    // Every estimate is the electronics' own direction: noise-free signals, solved exactly.
    let estimates = record(&dir, "sun.estimate");
    assert!(estimates.len() >= 40, "{} estimates", estimates.len());
    for (_, _, v) in &estimates {
        let num = |i: usize| -> f64 { v[i].parse().unwrap() };
        let (d, truth) = ([num(0), num(1), num(2)], [num(18), num(19), num(20)]);
        let cos: f64 = (0..3).map(|i| d[i] * truth[i]).sum();
        assert!(
            cos.clamp(-1.0, 1.0).acos() < 1e-6,
            "direction {d:?} against {truth:?}"
        );
    }
    let sun = &r["flight"]["sun"];
    assert!(sun["rms_angle_error_rad"].as_f64().unwrap() < 1e-6, "{sun}");
    // When the electronics went quiet, the sun sensor said so and published nothing.
    let task = task(&r, "sun");
    assert!(
        task["counters"]["stale_releases"].as_u64().unwrap() >= 10,
        "{task}"
    );
    drop(_turn); // the replay is not real time: beside other tests
    let _turn = shared();
    replays_feeding(&dir, "sun.signals");
}

/// The identifier fed by flight-test instrumentation outside skybus: a Python playback
/// (iceoryx2 binding, connect.json only) simulates its own Tu-154B-like flight test — its own
/// RK4, its own noise generator — and plays it in frames; the identifier refuses the NaN frame,
/// collects every other one from its queuing port and identifies the four unknowns within three
/// of their standard deviations of the model file's truth, which it was never told.
#[test]
fn a_flight_data_playback_outside_skybus_feeds_the_identifier() {
    let _py = python();
    let _turn = exclusive();
    let dir = scratch("foreign-ident");
    let cfg = Path::new(ROOT).join("config/identification-hil.toml");
    let model_file = Path::new(ROOT).join("config/aircraft/tu154b-longitudinal.toml");
    let mut run = start_until_connect(&dir, &cfg, &[]);
    let connect = dir.join("connect.json");
    let sent = participant(
        &mut run,
        "flight_playback.py",
        &[
            connect.as_os_str(),
            "longitudinal.record".as_ref(),
            model_file.as_os_str(),
            "7".as_ref(),
        ],
    );
    assert_eq!(sent["samples"], 4801, "{sent}");
    let r = report(&dir);
    let t = topic(&r, "longitudinal.record");
    assert_eq!(t["rejected"], 1, "the NaN frame: {t}");
    let task = task(&r, "identifier");
    let c = &task["counters"];
    assert_eq!(c["frames"], sent["frames_sent"], "{task}");
    assert_eq!(c["record_samples"], 4801, "{task}");
    assert_eq!(c["record_restarts"], 0, "{task}");
    assert_eq!(c["identification_failed"], 0, "{task}");
    let id = &r["flight"]["identification"];
    let model: toml::Table = std::fs::read_to_string(&model_file)
        .unwrap()
        .parse()
        .unwrap();
    for (i, k) in ["u24", "u31", "u33", "u34"].iter().enumerate() {
        let truth = model["truth"][*k].as_float().unwrap();
        let (e, std) = (
            id["estimated"][i].as_f64().unwrap(),
            id["std"][i].as_f64().unwrap(),
        );
        assert!(std > 0.0 && std < 0.5 * truth.abs(), "{k}: σ {std}");
        assert!(
            (e - truth).abs() < 3.0 * std,
            "{k}: {e} ± {std} against the truth {truth}"
        );
    }
    // Real data carries no truth: the report does not invent one.
    assert!(id.get("truth").is_none_or(|t| t.is_null()), "{id}");
    // Every frame replays to the identifier's queuing port at the release that drained it.
    drop(_turn); // the replay is not real time: beside other tests
    let _turn = shared();
    replays_feeding(&dir, "longitudinal.record");
}

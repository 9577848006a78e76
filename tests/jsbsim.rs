//! A flight dynamics model nobody here wrote: JSBSim (its Python package, 1.3.3). `skybus
//! aircraft from-jsbsim` trims an airliner, takes JSBSim's own linearization and writes an
//! aircraft file; the file must pass the same physical-sign checks as the shipped one, and the
//! roll paper's design for it must capture a 30° bank on skybus's nonlinear lateral plant.

use crate::common::*;
use std::path::Path;

fn derive(dir: &Path, model: &str, extra: &[&str]) -> std::process::Output {
    skybus()
        .env("SKYBUS_PYTHON", python())
        .args(["aircraft", "from-jsbsim", "--model", model, "--out"])
        .arg(dir.join(format!("{model}.toml")))
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn jsbsim_airliners_become_aircraft_files_the_papers_design_flies() {
    let _turn = shared();
    let dir = scratch("jsbsim-derive");
    for model in ["737", "A320", "787-8"] {
        let out = derive(&dir, model, &[]);
        assert!(
            out.status.success(),
            "{model}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let path = dir.join(format!("{model}.toml"));
        let text = std::fs::read_to_string(&path).unwrap();
        // The file says where it came from, and is an aircraft file like any other.
        assert!(text.contains(&format!("source = \"jsbsim:{model}:20000ft:280kt\"")));
        let file = skybus_flight::sim::aircraft::AircraftFile::from_toml_str(&text, model).unwrap();
        // 280 kt is calibrated: the true airspeed at 20 000 ft is about √(ρ0/ρ) times more.
        let tas = 280.0 * 0.514444 * (1.225 / file.flight.air_density_kg_m3).sqrt();
        let v = file.flight.speed_m_s;
        assert!(
            (v - tas).abs() < 0.04 * tas,
            "{model}: V {v} m/s, expected about {tas}"
        );
        // The paper's design at the file's own flight condition: a 30° capture on the
        // nonlinear plant, within the figures the rig must meet.
        let out = run_ok(
            skybus()
                .args(["analyze", "roll-autopilot", "--json", "--aircraft"])
                .arg(&path)
                .args(["--speed", &file.flight.speed_m_s.to_string()])
                .args(["--pitch-deg", &file.flight.pitch_deg.to_string()]),
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let c = &v["bank_capture"];
        assert!(c["overshoot_deg"].as_f64().unwrap() < 2.0, "{model}: {c}");
        assert!(
            c["max_sideslip_deg"].as_f64().unwrap() < 1.0,
            "{model}: {c}"
        );
        assert!(c["settling_s"].as_f64().is_some(), "{model} settles: {c}");
    }
}

#[test]
fn a_model_that_cannot_trim_or_a_python_without_jsbsim_is_refused_clearly() {
    let _turn = shared();
    let dir = scratch("jsbsim-refuse");
    // The C-130 cannot fly 280 kt at 20 000 ft.
    let out = derive(&dir, "C130", &[]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cannot trim `C130`"), "{err}");
    assert!(!dir.join("C130.toml").exists(), "nothing written");
    // A Python without the jsbsim package: the error says how to install it.
    let fake = dir.join("python-without-jsbsim");
    std::fs::write(&fake, "#!/bin/sh\nexit 1\n").unwrap();
    std::process::Command::new("chmod")
        .arg("+x")
        .arg(&fake)
        .status()
        .unwrap();
    let out = skybus()
        .env("SKYBUS_PYTHON", &fake)
        .args(["aircraft", "from-jsbsim", "--model", "737", "--out"])
        .arg(dir.join("x.toml"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("pip install jsbsim==1.3.3"), "{err}");
}

fn free_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// `config/hil-jsbsim.toml` with its own ports, flying `aircraft` (or the shipped 737 file).
/// Flies the rig for the deployment's 30 s (two captures), or for `duration_s`; returns its report.
fn fly_rig(dir: &Path, aircraft: Option<&Path>, duration_s: Option<&str>) -> serde_json::Value {
    let (a, b) = (free_port(), free_port());
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("config/hil-jsbsim.toml"))
        .unwrap()
        .replace("127.0.0.1:47101", &format!("127.0.0.1:{a}"))
        .replace("127.0.0.1:47102", &format!("127.0.0.1:{b}"));
    // Beside the shipped one, so its relative paths (aircraft file, bridge) still hold.
    let cfg = root
        .join("config")
        .join(format!("hil-test-{}.toml", std::process::id()));
    std::fs::write(&cfg, text).unwrap();
    let mut cmd = skybus();
    cmd.env("SKYBUS_PYTHON", python())
        .args(["run", "--quiet", "--out"])
        .arg(dir)
        .arg(&cfg);
    if let Some(d) = duration_s {
        cmd.args(["--duration", d]);
    }
    if let Some(f) = aircraft {
        // The file's own flight condition: the rig's deployment names no speed or pitch.
        cmd.arg("--set")
            .arg(format!("aircraft.file={}", f.display()));
    }
    let out = cmd.output().unwrap();
    let _ = std::fs::remove_file(&cfg);
    assert!(
        out.status.success(),
        "the rig failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    report(dir)
}

fn assert_capture_figures(r: &serde_json::Value, what: &str, captures: usize) {
    let f = &r["flight"];
    let caps = f["captures"].as_array().unwrap();
    assert_eq!(caps.len(), captures, "{what}: {f}");
    for c in caps {
        assert!(c["overshoot_deg"].as_f64().unwrap() < 2.0, "{what}: {c}");
        assert!(
            c["final_error_deg"].as_f64().unwrap().abs() < 0.5,
            "{what}: {c}"
        );
        assert!(c["settling_s"].as_f64().is_some(), "{what}: {c}");
    }
    assert!(f["max_sideslip_deg"].as_f64().unwrap() < 1.0, "{what}: {f}");
    for t in ["filter", "autopilot"] {
        assert_eq!(task(r, t)["own_misses"], 0, "{what}: {t}");
    }
    // JSBSim was the plant: every state came through the gateway, none was refused.
    let gw = &task(r, "udp")["counters"];
    assert!(
        gw["state.accepted"].as_u64().unwrap() > 1000,
        "{what}: {gw}"
    );
    for k in [
        "state.short",
        "state.long",
        "state.non_finite",
        "state.out_of_range",
    ] {
        assert_eq!(gw[k], 0, "{what}: {k} {gw}");
    }
    let h = &r["helpers"][0];
    assert_eq!(h["name"], "jsbsim");
    assert_eq!(h["restarts"], 0, "{what}: {h}");
}

#[test]
fn the_rig_flies_the_capture_on_jsbsims_737_and_on_another_airliner_in_real_time() {
    let dir = scratch("jsbsim-rig");
    // Any airliner JSBSim trims: derive the A320 (JSBSim's own trim, not real time, so beside
    // other tests) and fly the same rig on it.
    {
        let _turn = shared();
        let out = derive(&dir, "A320", &[]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    // Each aircraft flies the rig's first capture (30° at 2 s, settled by about 13 s; the step
    // back at 17 s is the same manoeuvre mirrored), the machine to itself.
    let (r737, a320) = {
        let _turn = exclusive();
        (
            fly_rig(&dir.join("737"), None, Some("16")),
            fly_rig(&dir.join("a320"), Some(&dir.join("A320.toml")), Some("16")),
        )
    };
    let _turn = shared();
    assert_capture_figures(&r737, "737", 1);
    assert_capture_figures(&a320, "A320", 1);
    // The rig's recording carries the deployment and JSBSim's side (the gateway's
    // aircraft.state): `skybus replay FILE.mcap` alone re-flies it, the bridge not started.
    let replay = assert_replays(&dir.join("737"));
    assert!(
        replay["inputs"]
            .as_array()
            .unwrap()
            .iter()
            .any(|i| i == "aircraft.state"),
        "the gateway's output is fed: {replay}"
    );
    assert!(
        replay["notes"][0]
            .as_str()
            .unwrap()
            .contains("helper `jsbsim` not started"),
        "{replay}"
    );
    assert_replays(&dir.join("a320"));
}

/// The identification paper on data nobody here simulated: JSBSim's 737 flies elevator doublets
/// open loop (`tools/jsbsim/longitudinal.py`, altitude held so the air density stays the trim's,
/// as the paper's 4-state model assumes), and `analyze identification` estimates u24, u31, u33,
/// u34 from each record. Over eight records with independent seeded measurement noise, the mean
/// estimate of each must agree with JSBSim's own linearization within the estimator's reported
/// standard deviation or 10 %, whichever is wider; the scatter between records must be what the
/// estimator reports; and the identified short-period and phugoid eigenvalues must be JSBSim's
/// within 10 %.
#[test]
fn the_identifier_recovers_jsbsims_737_from_its_recorded_flights() {
    let _turn = shared();
    let dir = scratch("jsbsim-identification");
    let names = ["u24", "u31", "u33", "u34"];
    let mut est: Vec<[f64; 4]> = vec![];
    let mut std: Vec<[f64; 4]> = vec![];
    let mut reference = [0.0; 4];
    let mut modes: Vec<[f64; 4]> = vec![];
    let mut ref_modes = [0.0; 4];
    let seeds = 1..=8;
    for seed in seeds.clone() {
        let rec = dir.join(format!("seed-{seed}"));
        run_ok(
            std::process::Command::new(python())
                .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/jsbsim/longitudinal.py"))
                .args(["737", "5000", "200"])
                .arg(&rec)
                .args([&seed.to_string(), "--hold-altitude"]),
        );
        let out = run_ok(
            skybus()
                .args(["analyze", "identification", "--model"])
                .arg(rec.join("model.toml"))
                .arg("--input")
                .arg(rec.join("flight.csv")),
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let get = |key: &str| names.map(|n| v[key][n].as_f64().unwrap());
        est.push(get("estimated"));
        std.push(get("std"));
        reference = get("reference");
        let mode = |which: &str| {
            let e = &v["eigenvalues"][which];
            let (sp, ph) = (&e["short_period"], &e["phugoid"]);
            [&sp[0], &sp[1], &ph[0], &ph[1]].map(|x| x.as_f64().unwrap_or_else(|| panic!("{v}")))
        };
        modes.push(mode("estimated"));
        ref_modes = mode("reference");
        if seed == 1 {
            // The paper's structure holds JSBSim's linearization exactly: the reference modes
            // from the structure are JSBSim's eigenvalues.
            let lin: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(rec.join("linearization.json")).unwrap(),
            )
            .unwrap();
            let eig: Vec<[f64; 2]> = serde_json::from_value(lin["eigenvalues"].clone()).unwrap();
            let want = [eig[0][0], eig[0][1].abs(), eig[2][0], eig[2][1].abs()];
            for (got, want) in ref_modes.iter().zip(want) {
                assert!((got - want).abs() <= 1e-6 * want.abs(), "{lin}");
            }
        }
    }
    let n = est.len() as f64;
    for (i, name) in names.iter().enumerate() {
        let mean = est.iter().map(|e| e[i]).sum::<f64>() / n;
        let sd = std.iter().map(|s| s[i]).sum::<f64>() / n;
        let scatter = (est.iter().map(|e| (e[i] - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        let tol = sd.max(0.1 * reference[i].abs());
        assert!(
            (mean - reference[i]).abs() <= tol,
            "{name}: mean of {n} estimates {mean}, JSBSim {}, tolerance {tol}",
            reference[i]
        );
        // The reported σ describes the scatter between records (within a factor of two: eight
        // records give the scatter to about ±25 %).
        assert!(
            scatter <= 2.0 * sd && scatter >= 0.5 * sd,
            "{name}: scatter {scatter}, reported σ {sd}"
        );
    }
    for (k, what) in [
        "short-period Re",
        "short-period Im",
        "phugoid Re",
        "phugoid Im",
    ]
    .iter()
    .enumerate()
    {
        let mean = modes.iter().map(|m| m[k]).sum::<f64>() / n;
        assert!(
            (mean - ref_modes[k]).abs() <= 0.1 * ref_modes[k].abs(),
            "{what}: identified {mean}, JSBSim {}",
            ref_modes[k]
        );
    }
}

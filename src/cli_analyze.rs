//! `skybus analyze …`: each paper's analysis from the command line, its figures as text or
//! JSON (the library's `analyze` modules compute them; this reads the inputs and prints).

use crate::*;

pub fn analyze(what: AnalyzeCmd) -> ExitCode {
    use skybus::analyze;
    match what {
        AnalyzeCmd::RollAutopilot {
            aircraft,
            bank_deg,
            speed,
            pitch_deg,
            bank_rate,
            plot,
            json,
        } => {
            let (text, origin) = match &aircraft {
                None => (
                    skybus::flight::DEFAULT_AIRCRAFT.to_string(),
                    "<embedded>/config/aircraft/heavy-transport.toml".to_string(),
                ),
                Some(p) => match std::fs::read_to_string(p) {
                    Ok(t) => (t, p.display().to_string()),
                    Err(e) => return fail(format!("{}: {e}", p.display())),
                },
            };
            let mut input = analyze::roll::RollAnalysisInput::new(text, origin);
            input.bank_deg = bank_deg;
            input.speed = speed;
            input.pitch_deg = pitch_deg;
            input.bank_command_rate_deg_s = bank_rate;
            let v = match analyze::roll::analyze_roll(&input) {
                Ok(v) => v,
                Err(e) => return fail(e),
            };
            if let Some(p) = plot {
                let trace = match analyze::roll::bank_capture_trace(&input) {
                    Ok(t) => t,
                    Err(e) => return fail(e),
                };
                let pts: Vec<_> = trace
                    .iter()
                    .map(|r| (r.0, r.1, r.2, r.3, r.4, bank_deg))
                    .collect();
                if let Err(e) = skybus::flight::plots::bank_capture(
                    &p,
                    &format!("{bank_deg}° bank capture, nonlinear plant"),
                    &pts,
                ) {
                    return fail(e);
                }
            }
            if json {
                outln!("{}", serde_json::to_string_pretty(&v).expect("json"));
            } else {
                print_roll_summary(&v);
            }
            ExitCode::SUCCESS
        }
        AnalyzeCmd::Stability {
            coeffs,
            order,
            leading,
            json,
        } => {
            let v = match (coeffs, order, leading) {
                (Some(c), None, None) => match parse_list("--coeffs", &c) {
                    Ok(c) if c[0] == 0.0 => {
                        return fail("--coeffs: a0, the leading coefficient, must not be 0")
                    }
                    Ok(c) if c.len() >= 2 => skybus::analyze::stability::analyze_coeffs_json(&c),
                    Ok(_) => return fail("--coeffs needs at least a0,a1"),
                    Err(e) => return fail(e),
                },
                (None, Some(n), Some(l)) => match parse_list("--leading", &l) {
                    Ok(l) if l.len() == 3 => {
                        match skybus::analyze::stability::analyze_order_json(n, [l[0], l[1], l[2]])
                        {
                            Ok(v) => v,
                            Err(e) => return fail(e),
                        }
                    }
                    Ok(_) => return fail("--leading needs three numbers: a_{n-2},a_{n-1},a_n"),
                    Err(e) => return fail(e),
                },
                (None, None, None) => {
                    // The paper's own examples: n = 7 and n = 6 with leading coefficients 3, 2, 1.
                    let a = skybus::analyze::stability::analyze_order_json(7, [3.0, 2.0, 1.0])
                        .expect("paper example");
                    let b = skybus::analyze::stability::analyze_order_json(6, [3.0, 2.0, 1.0])
                        .expect("paper example");
                    serde_json::json!({ "examples": [a, b] })
                }
                _ => return fail("give either --coeffs a0,…,an or --order N --leading a,b,c"),
            };
            if json {
                outln!("{}", serde_json::to_string_pretty(&v).expect("json"));
            } else {
                outln!("{}", serde_json::to_string_pretty(&v).expect("json"));
            }
            ExitCode::SUCCESS
        }
        AnalyzeCmd::SunSensor {
            layout,
            sun,
            noise,
            failed,
            failure_prob,
            trials,
            seed,
            plot,
            json,
        } => {
            use skybus::algo::sun_sensor::DetectorLayout;
            use skybus::analyze::sun_sensor::{analyze_json, analyze_text, McParams};
            let layout = match &layout {
                None => DetectorLayout::paper_default(),
                Some(p) => match std::fs::read_to_string(p) {
                    Ok(t) => match DetectorLayout::from_toml_str(&t, &p.display().to_string()) {
                        Ok(l) => l,
                        Err(e) => return fail(e),
                    },
                    Err(e) => return fail(format!("{}: {e}", p.display())),
                },
            };
            let sun = match sun.as_deref().map(|s| parse_list("--sun", s)) {
                None => skybus::analyze::sensing::PAPER_SUN,
                Some(Ok(v)) if v.len() == 3 => [v[0], v[1], v[2]],
                Some(Ok(_)) => return fail("--sun needs x,y,z"),
                Some(Err(e)) => return fail(e),
            };
            let failed: Vec<usize> = match failed.as_deref().map(|s| parse_list("--failed", s)) {
                None => Vec::new(),
                Some(Ok(v)) if v.iter().all(|x| *x >= 1.0 && x.fract() == 0.0) => {
                    v.iter().map(|x| *x as usize).collect()
                }
                Some(Ok(_)) => return fail("--failed: detector numbers are 1-based integers"),
                Some(Err(e)) => return fail(e),
            };
            if !(noise.is_finite() && noise > 0.0) {
                return fail("--noise must be positive");
            }
            let mc = failure_prob.map(|q| McParams { q, trials, seed });
            if let Some(p) = plot {
                if let Err(e) = skybus::analyze::sensing::plot_fig4(
                    &p,
                    &layout,
                    sun,
                    noise,
                    trials.min(20_000),
                    seed,
                ) {
                    return fail(e);
                }
            }
            match analyze_json(&layout, sun, noise, &failed, mc) {
                Ok(v) if json => outln!("{}", serde_json::to_string_pretty(&v).expect("json")),
                Ok(v) => out!("{}", analyze_text(&v)),
                Err(e) => return fail(e),
            }
            ExitCode::SUCCESS
        }
        AnalyzeCmd::Ins {
            input,
            compare,
            sessions,
            outlier_prob,
            seed,
            json,
        } => {
            use skybus::algo::ins_session::SessionParams;
            use skybus::analyze::ins::{analyze_compare_json, analyze_input_json};
            let params = SessionParams::default();
            let v = match (input, compare) {
                (Some(p), false) => match std::fs::read_to_string(&p) {
                    Ok(t) => analyze_input_json(&params, &t, &p.display().to_string()),
                    Err(e) => return fail(format!("{}: {e}", p.display())),
                },
                (None, true) => {
                    if !(0.0..1.0).contains(&outlier_prob) || sessions == 0 {
                        return fail("--outlier-prob in [0, 1) and --sessions ≥ 1");
                    }
                    analyze_compare_json(&params, sessions, outlier_prob, seed)
                }
                _ => return fail("give --input FILE (CSV t_s,beta_rad) or --compare"),
            };
            match v {
                Ok(v) => outln!("{}", serde_json::to_string_pretty(&v).expect("json")),
                Err(e) => return fail(e),
            }
            let _ = json;
            ExitCode::SUCCESS
        }
        AnalyzeCmd::MemsFilter {
            sigma,
            window,
            compensation,
            samples,
            seed,
            noise,
            sweep,
            frequency_response,
            plot,
            json,
        } => {
            use skybus::analyze::mems::{
                frequency_response_json, noise_ratio_json, plots, sweep_json, MemsInput,
            };
            let noise = match noise.parse() {
                Ok(n) => n,
                Err(e) => return fail(format!("--noise: {e}")),
            };
            let input = MemsInput {
                sigma_deg_s: sigma,
                window,
                compensation,
                samples,
                seed,
                noise,
                ..Default::default()
            };
            if let Err(e) = input.validate() {
                return fail(e);
            }
            if let Some(dir) = plot {
                if let Err(e) = std::fs::create_dir_all(&dir)
                    .map_err(|e| e.to_string())
                    .and_then(|()| plots(&input, &dir))
                {
                    return fail(e);
                }
            }
            let v = if sweep {
                sweep_json(&input)
            } else if frequency_response {
                frequency_response_json(&input)
            } else {
                noise_ratio_json(&input)
            };
            let _ = json;
            outln!("{}", serde_json::to_string_pretty(&v).expect("json"));
            ExitCode::SUCCESS
        }
        AnalyzeCmd::Identification {
            input,
            model,
            noise_scale,
            trials,
            seed,
            json,
        } => {
            use skybus::algo::identification::IdentificationInput;
            use skybus::analyze::identification::analyze_json;
            let csv = match &input {
                None => None,
                Some(p) => match std::fs::read_to_string(p) {
                    Ok(t) => Some(t),
                    Err(e) => return fail(format!("{}: {e}", p.display())),
                },
            };
            let origin = input
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_else(|| "simulated flight data".into());
            let model_text = match &model {
                None => skybus::flight::TU154B_LONGITUDINAL.to_string(),
                Some(p) => match std::fs::read_to_string(p) {
                    Ok(t) => t,
                    Err(e) => return fail(format!("{}: {e}", p.display())),
                },
            };
            let v = IdentificationInput::new(&model_text, csv, noise_scale, trials, seed)
                .and_then(analyze_json);
            match v {
                Ok(v) => outln!("{}", serde_json::to_string_pretty(&v).expect("json")),
                Err(e) => return fail(format!("{origin}: {e}")),
            }
            let _ = json;
            ExitCode::SUCCESS
        }
        AnalyzeCmd::Datalink {
            speed,
            accel,
            turn_rate,
            period,
            plot,
            json,
        } => {
            if let Some(p) = plot {
                if let Err(e) = analyze::datalink::plot_error_vs_period(&p) {
                    return fail(e);
                }
            }
            let v = match (speed, period) {
                (Some(w), Some(dt)) => {
                    if !(w.is_finite()
                        && w >= 0.0
                        && dt.is_finite()
                        && dt > 0.0
                        && accel.is_finite()
                        && turn_rate.is_finite())
                    {
                        return fail("--speed ≥ 0, --period > 0, finite --accel and --turn-rate");
                    }
                    analyze::datalink::case_json(w, accel, turn_rate, dt)
                }
                (None, None) => analyze::datalink::tables_json(),
                _ => {
                    return fail(
                        "give both --speed and --period (or neither, for the paper's tables)",
                    )
                }
            };
            if json {
                outln!("{}", serde_json::to_string_pretty(&v).expect("json"));
            } else if let Some(cases) = v["cases"].as_array() {
                outln!(
                    "{:>8} {:>8} {:>10} {:>8} {:>16} {:>16}",
                    "W, m/s",
                    "a, m/s²",
                    "ω, rad/s",
                    "ΔT, s",
                    "const-course, m",
                    "maneuver, m"
                );
                for c in cases {
                    outln!(
                        "{:>8} {:>8} {:>10} {:>8} {:>16.4} {:>16.4}",
                        c["speed"].as_f64().unwrap_or(f64::NAN),
                        c["accel"].as_f64().unwrap_or(f64::NAN),
                        c["turn_rate"].as_f64().unwrap_or(f64::NAN),
                        c["period"].as_f64().unwrap_or(f64::NAN),
                        c["constant_velocity_error_m"].as_f64().unwrap_or(f64::NAN),
                        c["maneuver_aware_error_m"].as_f64().unwrap_or(f64::NAN)
                    );
                }
            } else {
                outln!(
                    "constant-course error ΔR = {:.4} m, maneuver-aware error = {:.4} m",
                    v["constant_velocity_error_m"].as_f64().unwrap_or(f64::NAN),
                    v["maneuver_aware_error_m"].as_f64().unwrap_or(f64::NAN)
                );
            }
            ExitCode::SUCCESS
        }
    }
}

fn print_roll_summary(v: &serde_json::Value) {
    let t = &v["trim"];
    outln!(
        "trim: ω_y0 {:.3} °/s, ω_z0 {:.3} °/s, ω_x0 {:.3} °/s, n_z0 {:.6}, rudder {:.3}°, aileron {:.3}°",
        t["omega_y0_deg_s"].as_f64().unwrap_or(f64::NAN), t["omega_z0_deg_s"].as_f64().unwrap_or(f64::NAN),
        t["omega_x0_deg_s"].as_f64().unwrap_or(f64::NAN), t["n_z0"].as_f64().unwrap_or(f64::NAN),
        t["rudder_deg"].as_f64().unwrap_or(f64::NAN), t["aileron_deg"].as_f64().unwrap_or(f64::NAN)
    );
    for k in ["open_loop", "with_crossfeed"] {
        outln!(
            "{k}: coefficients {}, roots {}",
            v[k]["coefficients"],
            v[k]["roots"]
        );
    }
    for k in ["roll_loop", "sideslip_loop", "full_loop"] {
        outln!("{k}: roots {}", v[k]["roots"]);
    }
    let b = &v["bank_capture"];
    outln!(
        "bank capture to {}°: overshoot {:.3}°, max |sideslip| {:.3}°, settling {} s",
        b["target_deg"],
        b["overshoot_deg"].as_f64().unwrap_or(f64::NAN),
        b["max_sideslip_deg"].as_f64().unwrap_or(f64::NAN),
        b["settling_s"]
    );
}

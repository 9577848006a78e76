//! `skybus analyze …` (the `skybus-analyze` binary): each paper's analysis from the command
//! line, its figures as text or JSON. The crate's `analyze` modules compute them; each function
//! here reads one paper's inputs and prints. Flags and JSON keys are a contract
//! (`tests/analyze.rs`).

use super::{fail, out, outln, parse_list};
use crate::analyze;
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

/// Compute what the seven papers compute, for your inputs or (without them) the papers' own
/// examples.
#[derive(Parser)]
#[command(name = "skybus analyze", version, about)]
struct Cli {
    #[command(subcommand)]
    what: AnalyzeCmd,
}

/// The `main` of `skybus-analyze` (what `skybus analyze …` runs).
pub fn main() -> ExitCode {
    run(Cli::parse().what)
}

/// Runs one analysis.
pub fn run(what: AnalyzeCmd) -> ExitCode {
    match what {
        AnalyzeCmd::RollAutopilot(a) => roll_autopilot(a),
        AnalyzeCmd::Stability(a) => stability(a),
        AnalyzeCmd::SunSensor(a) => sun_sensor(a),
        AnalyzeCmd::Ins(a) => ins(a),
        AnalyzeCmd::MemsFilter(a) => mems_filter(a),
        AnalyzeCmd::Identification(a) => identification(a),
        AnalyzeCmd::Datalink(a) => datalink(a),
    }
}

/// What `skybus analyze` computes.
#[derive(Subcommand)]
pub enum AnalyzeCmd {
    /// Roll paper: trim, open-loop polynomials, roll/sideslip/full closed loops, a bank capture
    /// on the nonlinear plant.
    RollAutopilot(RollAutopilotArgs),
    /// Stability-domain paper: stability, roots and Hurwitz minors of a polynomial, and the
    /// extreme points of the domain.
    Stability(StabilityArgs),
    /// Sun-sensor paper: least-squares direction, its covariance, failures not excluded vs excluded.
    SunSensor(SunSensorArgs),
    /// INS-correction paper: session processing of a CSV (t_s,beta_rad), or a comparison with a
    /// Kalman filter over simulated sessions.
    Ins(InsArgs),
    /// MEMS-filter paper: noise suppression, the Δσ sweep (Fig. 3), frequency response (Tables 1–3).
    MemsFilter(MemsFilterArgs),
    /// Identification paper: longitudinal parameters u24, u31, u33, u34 by modal splitting.
    Identification(IdentificationArgs),
    /// Datalink paper: prediction error of the constant-course predictor (ΔR, eq. 7) and of
    /// skybus's maneuver-aware one; without motion flags, the paper's Tables 1–2.
    Datalink(DatalinkArgs),
}

/// `skybus analyze roll-autopilot`.
#[derive(Args)]
pub struct RollAutopilotArgs {
    /// Aircraft file (default: the embedded heavy transport).
    #[arg(long)]
    pub aircraft: Option<PathBuf>,
    #[arg(long, default_value_t = 30.0)]
    pub bank_deg: f64,
    #[arg(long, default_value_t = 100.0)]
    pub speed: f64,
    #[arg(long, default_value_t = 8.0)]
    pub pitch_deg: f64,
    /// Slew limit of the capture's bank command, °/s (0 = a pure step).
    #[arg(long, default_value_t = 15.0)]
    pub bank_rate: f64,
    /// Write the bank-capture plot (SVG) here.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

/// `skybus analyze stability`.
#[derive(Args)]
pub struct StabilityArgs {
    /// a0,a1,…,an (ascending powers, P(s) = a0 + a1·s + … + an·sⁿ).
    #[arg(long, allow_hyphen_values = true)]
    pub coeffs: Option<String>,
    /// Order n, with --leading.
    #[arg(long)]
    pub order: Option<usize>,
    /// a_{n-2},a_{n-1},a_n.
    #[arg(long)]
    pub leading: Option<String>,
    #[arg(long)]
    pub json: bool,
}

/// `skybus analyze sun-sensor`.
#[derive(Args)]
pub struct SunSensorArgs {
    /// Detector layout file (default: the paper's 13-detector hemisphere).
    #[arg(long)]
    pub layout: Option<PathBuf>,
    /// Sun direction x,y,z (default: the paper's e_c = 0.2,0.959,0.2).
    #[arg(long, allow_hyphen_values = true)]
    pub sun: Option<String>,
    /// Detector noise σ/u_m.
    #[arg(long, default_value_t = 0.001)]
    pub noise: f64,
    /// Failed (dark) detectors, 1-based as in the paper: i,j,…
    #[arg(long)]
    pub failed: Option<String>,
    #[arg(long = "failure-prob")]
    pub failure_prob: Option<f64>,
    #[arg(long, default_value_t = 10_000)]
    pub trials: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write Fig. 4 (rms error vs q, with and without exclusion) as SVG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

/// `skybus analyze ins`.
#[derive(Args)]
pub struct InsArgs {
    #[arg(long)]
    pub input: Option<PathBuf>,
    #[arg(long)]
    pub compare: bool,
    #[arg(long, default_value_t = 2000)]
    pub sessions: usize,
    #[arg(long = "outlier-prob", default_value_t = 0.05)]
    pub outlier_prob: f64,
    #[arg(long, default_value_t = 42)]
    pub seed: u64,
    #[arg(long)]
    pub json: bool,
}

/// `skybus analyze mems-filter`.
#[derive(Args)]
pub struct MemsFilterArgs {
    /// Input noise σ, °/s.
    #[arg(long, default_value_t = 0.46)]
    pub sigma: f64,
    #[arg(long, default_value_t = 65)]
    pub window: usize,
    /// k in Δσ = k·σ.
    #[arg(long, default_value_t = 1.0)]
    pub compensation: f64,
    #[arg(long, default_value_t = 200_000)]
    pub samples: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// white | flicker | mixed
    #[arg(long, default_value = "white")]
    pub noise: String,
    #[arg(long = "sweep-compensation")]
    pub sweep: bool,
    #[arg(long = "frequency-response")]
    pub frequency_response: bool,
    /// Write Fig. 3- and Fig. 5-like plots into this directory.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

/// `skybus analyze identification`.
#[derive(Args)]
pub struct IdentificationArgs {
    /// Recorded data, CSV t_s,x1,x2,x3,x4,u (default: simulated flight data).
    #[arg(long)]
    pub input: Option<PathBuf>,
    /// The model: known elements, prior and reference of the unknowns, noise (default: the
    /// embedded Tu-154B-like file, config/aircraft/tu154b-longitudinal.toml).
    #[arg(long)]
    pub model: Option<PathBuf>,
    #[arg(long = "noise-scale", default_value_t = 1.0)]
    pub noise_scale: f64,
    #[arg(long, default_value_t = 0)]
    pub trials: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long)]
    pub json: bool,
}

/// `skybus analyze datalink`.
#[derive(Args)]
pub struct DatalinkArgs {
    #[arg(long)]
    pub speed: Option<f64>,
    #[arg(long, default_value_t = 0.0)]
    pub accel: f64,
    /// rad/s.
    #[arg(long = "turn-rate", default_value_t = 0.0, allow_hyphen_values = true)]
    pub turn_rate: f64,
    /// Update period, s.
    #[arg(long)]
    pub period: Option<f64>,
    /// Write ΔR vs update period for the paper's three cases (SVG).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

/// The roll autopilot paper's analysis.
fn roll_autopilot(a: RollAutopilotArgs) -> ExitCode {
    let RollAutopilotArgs {
        aircraft,
        bank_deg,
        speed,
        pitch_deg,
        bank_rate,
        plot,
        json,
    } = a;
    let (text, origin) = match &aircraft {
        None => (
            crate::DEFAULT_AIRCRAFT.to_string(),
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
        if let Err(e) = crate::plots::bank_capture(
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

/// The stability paper's analysis.
fn stability(a: StabilityArgs) -> ExitCode {
    let StabilityArgs {
        coeffs,
        order,
        leading,
        json,
    } = a;
    let v = match (coeffs, order, leading) {
        (Some(c), None, None) => match parse_list("--coeffs", &c) {
            Ok(c) if c[0] == 0.0 => {
                return fail("--coeffs: a0, the leading coefficient, must not be 0")
            }
            Ok(c) if c.len() >= 2 => crate::analyze::stability::analyze_coeffs_json(&c),
            Ok(_) => return fail("--coeffs needs at least a0,a1"),
            Err(e) => return fail(e),
        },
        (None, Some(n), Some(l)) => match parse_list("--leading", &l) {
            Ok(l) if l.len() == 3 => {
                match crate::analyze::stability::analyze_order_json(n, [l[0], l[1], l[2]]) {
                    Ok(v) => v,
                    Err(e) => return fail(e),
                }
            }
            Ok(_) => return fail("--leading needs three numbers: a_{n-2},a_{n-1},a_n"),
            Err(e) => return fail(e),
        },
        (None, None, None) => {
            // The paper's own examples: n = 7 and n = 6 with leading coefficients 3, 2, 1.
            let a = crate::analyze::stability::analyze_order_json(7, [3.0, 2.0, 1.0])
                .expect("paper example");
            let b = crate::analyze::stability::analyze_order_json(6, [3.0, 2.0, 1.0])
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

/// The sun sensor paper's analysis.
fn sun_sensor(a: SunSensorArgs) -> ExitCode {
    let SunSensorArgs {
        layout,
        sun,
        noise,
        failed,
        failure_prob,
        trials,
        seed,
        plot,
        json,
    } = a;
    use crate::algo::sun_sensor::DetectorLayout;
    use crate::analyze::sun_sensor::{analyze_json, analyze_text, McParams};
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
        None => crate::analyze::sensing::PAPER_SUN,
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
        if let Err(e) =
            crate::analyze::sensing::plot_fig4(&p, &layout, sun, noise, trials.min(20_000), seed)
        {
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

/// The ins paper's analysis.
fn ins(a: InsArgs) -> ExitCode {
    let InsArgs {
        input,
        compare,
        sessions,
        outlier_prob,
        seed,
        json,
    } = a;
    use crate::algo::ins_session::SessionParams;
    use crate::analyze::ins::{analyze_compare_json, analyze_input_json};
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

/// The mems filter paper's analysis.
fn mems_filter(a: MemsFilterArgs) -> ExitCode {
    let MemsFilterArgs {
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
    } = a;
    use crate::analyze::mems::{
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

/// The identification paper's analysis.
fn identification(a: IdentificationArgs) -> ExitCode {
    let IdentificationArgs {
        input,
        model,
        noise_scale,
        trials,
        seed,
        json,
    } = a;
    use crate::algo::identification::IdentificationInput;
    use crate::analyze::identification::analyze_json;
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
        None => crate::TU154B_LONGITUDINAL.to_string(),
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

/// The datalink paper's analysis.
fn datalink(a: DatalinkArgs) -> ExitCode {
    let DatalinkArgs {
        speed,
        accel,
        turn_rate,
        period,
        plot,
        json,
    } = a;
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
        _ => return fail("give both --speed and --period (or neither, for the paper's tables)"),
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

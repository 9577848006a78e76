//! The `skybus` command line: run a deployment, check its schedulability.

use clap::{Parser, Subcommand};

/// Writes to stdout; a closed pipe (`skybus … | head`) ends the program quietly instead of
/// panicking.
fn emit(text: &str) {
    use std::io::Write;
    let mut o = std::io::stdout().lock();
    if o.write_all(text.as_bytes())
        .and_then(|()| o.flush())
        .is_err()
    {
        std::process::exit(0);
    }
}

macro_rules! out {
    ($($t:tt)*) => { emit(&format!($($t)*)) };
}

macro_rules! outln {
    ($($t:tt)*) => {{ emit(&format!($($t)*)); emit("\n"); }};
}
mod cli_analyze;
use cli_analyze::analyze;

use skybus::config;
use skybus::launch::{self, plan, RunOptions};
use std::path::PathBuf;
use std::process::ExitCode;

/// Zero-copy shared-memory real-time middleware for avionics.
///
/// Without a subcommand, runs the embedded default deployment (a heavy transport's roll loop, a
/// ship datalink, the sensing services and the identification pipeline: fourteen service
/// processes on two cores) and prints the deadline table.
#[derive(Parser)]
#[command(name = "skybus", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Cmd>,
}

#[derive(Subcommand)]
enum Cmd {
    /// Start every service of a deployment as its own process, fly it, print and write the report.
    Run {
        /// Deployment file (default: the embedded config/default.toml).
        config: Option<PathBuf>,
        /// Logical duration, s (default: the deployment's duration_s).
        #[arg(long)]
        duration: Option<f64>,
        /// Output directory for report.json, report.txt, histograms/, record/.
        #[arg(long, default_value = "skybus-out")]
        out: PathBuf,
        /// Print report.json to stdout instead of the table.
        #[arg(long)]
        json: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Fly the whole deployment on a virtual clock (no real time): in this process, or with
        /// user binaries as their own processes stepped by the launcher; the streams a
        /// miss-free real run must reproduce bit for bit.
        #[arg(long)]
        lockstep: bool,
        /// Write the MCAP recording here (default: DIR/record.mcap).
        #[arg(long, value_name = "FILE.mcap")]
        record: Option<PathBuf>,
        /// Fly this aircraft file instead of the deployment's (its flight condition too), e.g.
        /// one from `skybus aircraft from-jsbsim`.
        #[arg(long, value_name = "FILE.toml")]
        aircraft: Option<PathBuf>,
        /// Do not start the services: their units do (`export systemd`). Create the domain, wait
        /// for every service to announce itself, set the epoch, record, monitor and report.
        #[arg(long)]
        external_services: bool,
        /// Logical 0 at this CLOCK_REALTIME instant, ns since 1970 (or `+SECS` from now): boxes
        /// given the same instant fly one timeline (their clocks synchronised, e.g. by PTP).
        #[arg(long, value_name = "NS|+SECS", value_parser = parse_epoch)]
        epoch_realtime: Option<i64>,
        /// Inject a fault at a logical time (repeatable): kill:SERVICE, stop:SERVICE:SECS,
        /// overrun:TASK:MICROS, garbage:TOPIC, slow-reader:TOPIC, corrupt:TOPIC, each @SECONDS.
        #[arg(long, value_name = "FAULT@SECONDS")]
        inject: Vec<skybus::config::InjectedFault>,
    },
    /// Compute what the seven papers compute, for your inputs or (without them) the papers' own examples.
    Analyze {
        #[command(subcommand)]
        what: AnalyzeCmd,
    },
    /// Feed a recording's inputs back into a deployment on the lockstep clock and check that
    /// every other recorded topic comes out bit for bit the same (exit 1 at the first difference).
    Replay {
        /// The recording (`run --out DIR` writes DIR/record.mcap).
        recording: PathBuf,
        /// Deployment file (default: the embedded config/default.toml).
        config: Option<PathBuf>,
        /// Topics to feed from the recording, comma-separated (default: the first topic of
        /// every [[chain]] and the outputs of tasks that read nothing).
        #[arg(long, value_delimiter = ',')]
        inputs: Option<Vec<String>>,
        /// Output directory for replay.json and the recomputed topics.
        #[arg(long, default_value = "skybus-replay")]
        out: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Aircraft files: derive one from a third-party flight dynamics model.
    Aircraft {
        #[command(subcommand)]
        what: AircraftCmd,
    },
    /// Is this box fit for real time? Checks what decides whether deadlines hold, with the
    /// measured value and what to change, and probes wake-up latency on every CPU.
    Doctor {
        /// Length of the wake-up-latency probe, s.
        #[arg(long, default_value_t = 5.0)]
        probe_seconds: f64,
        #[arg(long)]
        json: bool,
    },
    /// Watch a running deployment live: per task rate, response times, misses, stale reads,
    /// restarts and health; per topic rates and losses. Reads the run's status pages, so it
    /// never touches a real-time path; `q` quits.
    Top {
        /// The run's output directory (`run --out DIR`; default: the only deployment running).
        dir: Option<PathBuf>,
        /// Print one snapshot as text and exit (for scripts; no terminal needed).
        #[arg(long)]
        once: bool,
    },
    /// Convert a recording for other tools.
    Export {
        #[command(subcommand)]
        what: ExportCmd,
    },
    /// Validate a deployment and print its schedulability analysis.
    Check {
        /// Deployment file (default: the embedded config/default.toml).
        config: Option<PathBuf>,
        #[arg(long)]
        json: bool,
        /// Propose offsets (and LETs) that phase-align every chain, checked by the same
        /// analysis; with --json, print the proposal.
        #[arg(long)]
        propose_offsets: bool,
        /// With --propose-offsets: each stage's LET is its WCRT plus this, µs (what the host's
        /// wake-up outliers need).
        #[arg(long, default_value_t = 100, value_name = "US")]
        let_margin_us: u64,
        /// With --propose-offsets: keep the LETs, align the offsets only.
        #[arg(long)]
        keep_lets: bool,
    },
}

#[derive(Subcommand)]
enum AircraftCmd {
    /// Trim a JSBSim model (its Python package), linearize it with JSBSim's FGLinearization and
    /// write the lateral model as a skybus aircraft file (checked as any aircraft file is).
    FromJsbsim {
        /// A JSBSim aircraft, e.g. 737, A320, C130.
        #[arg(long)]
        model: String,
        #[arg(long, default_value_t = 20000.0)]
        altitude_ft: f64,
        /// Calibrated airspeed, kt.
        #[arg(long, default_value_t = 280.0)]
        speed_kts: f64,
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Subcommand)]
enum ExportCmd {
    /// systemd units: one per service (CPUs, SCHED_FIFO priority and restart policy from the
    /// plan `check` prints), a run unit that coordinates, records and reports, and a target.
    Systemd {
        /// Deployment file.
        config: PathBuf,
        /// Where to write the units (e.g. /etc/systemd/system).
        dir: PathBuf,
        /// The run directory on the box (report, recording, plan).
        #[arg(long, value_name = "DIR")]
        run_dir: Option<PathBuf>,
        /// Where the service binaries are installed (default: beside this skybus).
        #[arg(long, value_name = "DIR")]
        bin_dir: Option<PathBuf>,
    },
    /// One CSV per topic (the columns `run` writes under record/).
    Csv {
        /// The recording.
        recording: PathBuf,
        /// Topics to export (default: all).
        topics: Vec<String>,
        /// Output directory.
        #[arg(long, default_value = ".")]
        out: PathBuf,
    },
}

#[derive(Subcommand)]
enum AnalyzeCmd {
    /// Roll paper: trim, open-loop polynomials, roll/sideslip/full closed loops, a bank capture
    /// on the nonlinear plant.
    RollAutopilot {
        /// Aircraft file (default: the embedded heavy transport).
        #[arg(long)]
        aircraft: Option<PathBuf>,
        #[arg(long, default_value_t = 30.0)]
        bank_deg: f64,
        #[arg(long, default_value_t = 100.0)]
        speed: f64,
        #[arg(long, default_value_t = 8.0)]
        pitch_deg: f64,
        /// Slew limit of the capture's bank command, °/s (0 = a pure step).
        #[arg(long, default_value_t = 15.0)]
        bank_rate: f64,
        /// Write the bank-capture plot (SVG) here.
        #[arg(long)]
        plot: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Stability-domain paper: stability, roots and Hurwitz minors of a polynomial, and the
    /// extreme points of the domain.
    Stability {
        /// a0,a1,…,an (ascending powers, P(s) = a0 + a1·s + … + an·sⁿ).
        #[arg(long, allow_hyphen_values = true)]
        coeffs: Option<String>,
        /// Order n, with --leading.
        #[arg(long)]
        order: Option<usize>,
        /// a_{n-2},a_{n-1},a_n.
        #[arg(long)]
        leading: Option<String>,
        #[arg(long)]
        json: bool,
    },
    /// Sun-sensor paper: least-squares direction, its covariance, failures not excluded vs excluded.
    SunSensor {
        /// Detector layout file (default: the paper's 13-detector hemisphere).
        #[arg(long)]
        layout: Option<PathBuf>,
        /// Sun direction x,y,z (default: the paper's e_c = 0.2,0.959,0.2).
        #[arg(long, allow_hyphen_values = true)]
        sun: Option<String>,
        /// Detector noise σ/u_m.
        #[arg(long, default_value_t = 0.001)]
        noise: f64,
        /// Failed (dark) detectors, 1-based as in the paper: i,j,…
        #[arg(long)]
        failed: Option<String>,
        #[arg(long = "failure-prob")]
        failure_prob: Option<f64>,
        #[arg(long, default_value_t = 10_000)]
        trials: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Write Fig. 4 (rms error vs q, with and without exclusion) as SVG.
        #[arg(long)]
        plot: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// INS-correction paper: session processing of a CSV (t_s,beta_rad), or a comparison with a
    /// Kalman filter over simulated sessions.
    Ins {
        #[arg(long)]
        input: Option<PathBuf>,
        #[arg(long)]
        compare: bool,
        #[arg(long, default_value_t = 2000)]
        sessions: usize,
        #[arg(long = "outlier-prob", default_value_t = 0.05)]
        outlier_prob: f64,
        #[arg(long, default_value_t = 42)]
        seed: u64,
        #[arg(long)]
        json: bool,
    },
    /// MEMS-filter paper: noise suppression, the Δσ sweep (Fig. 3), frequency response (Tables 1–3).
    MemsFilter {
        /// Input noise σ, °/s.
        #[arg(long, default_value_t = 0.46)]
        sigma: f64,
        #[arg(long, default_value_t = 65)]
        window: usize,
        /// k in Δσ = k·σ.
        #[arg(long, default_value_t = 1.0)]
        compensation: f64,
        #[arg(long, default_value_t = 200_000)]
        samples: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// white | flicker | mixed
        #[arg(long, default_value = "white")]
        noise: String,
        #[arg(long = "sweep-compensation")]
        sweep: bool,
        #[arg(long = "frequency-response")]
        frequency_response: bool,
        /// Write Fig. 3- and Fig. 5-like plots into this directory.
        #[arg(long)]
        plot: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Identification paper: longitudinal parameters u24, u31, u33, u34 by modal splitting.
    Identification {
        /// Recorded data, CSV t_s,x1,x2,x3,x4,u (default: simulated flight data).
        #[arg(long)]
        input: Option<PathBuf>,
        /// The model: known elements, prior and reference of the unknowns, noise (default: the
        /// embedded Tu-154B-like file, config/aircraft/tu154b-longitudinal.toml).
        #[arg(long)]
        model: Option<PathBuf>,
        #[arg(long = "noise-scale", default_value_t = 1.0)]
        noise_scale: f64,
        #[arg(long, default_value_t = 0)]
        trials: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long)]
        json: bool,
    },
    /// Datalink paper: prediction error of the constant-course predictor (ΔR, eq. 7) and of
    /// skybus's maneuver-aware one; without motion flags, the paper's Tables 1–2.
    Datalink {
        #[arg(long)]
        speed: Option<f64>,
        #[arg(long, default_value_t = 0.0)]
        accel: f64,
        /// rad/s.
        #[arg(long = "turn-rate", default_value_t = 0.0, allow_hyphen_values = true)]
        turn_rate: f64,
        /// Update period, s.
        #[arg(long)]
        period: Option<f64>,
        /// Write ΔR vs update period for the paper's three cases (SVG).
        #[arg(long)]
        plot: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let cmd = cli.command.unwrap_or(Cmd::Run {
        config: None,
        duration: None,
        out: "skybus-out".into(),
        json: false,
        quiet: false,
        lockstep: false,
        record: None,
        aircraft: None,
        external_services: false,
        epoch_realtime: None,
        inject: Vec::new(),
    });
    match cmd {
        Cmd::Check {
            config,
            json,
            propose_offsets,
            let_margin_us,
            keep_lets,
        } => check(
            config,
            json,
            propose_offsets.then_some((let_margin_us, !keep_lets)),
        ),
        Cmd::Replay {
            recording,
            config,
            inputs,
            out,
            json,
        } => replay(recording, config, inputs, out, json),
        Cmd::Aircraft {
            what:
                AircraftCmd::FromJsbsim {
                    model,
                    altitude_ft,
                    speed_kts,
                    out,
                },
        } => from_jsbsim(&model, altitude_ft, speed_kts, &out),
        Cmd::Doctor {
            probe_seconds,
            json,
        } => doctor(probe_seconds, json),
        Cmd::Top { dir, once } => top(dir, once),
        Cmd::Export {
            what:
                ExportCmd::Systemd {
                    config,
                    dir,
                    run_dir,
                    bin_dir,
                },
        } => export_systemd(config, dir, run_dir, bin_dir),
        Cmd::Export {
            what:
                ExportCmd::Csv {
                    recording,
                    topics,
                    out,
                },
        } => export_csv(recording, topics, out),
        Cmd::Analyze { what } => analyze(what),
        Cmd::Run {
            config,
            duration,
            out,
            json,
            quiet: _,
            lockstep: true,
            record,
            aircraft,
            external_services: _,
            epoch_realtime: _,
            inject: _,
        } => run_lockstep(config, aircraft, duration, out, record, json),
        Cmd::Run {
            config,
            duration,
            out,
            json,
            quiet,
            lockstep: false,
            record,
            aircraft,
            external_services,
            epoch_realtime,
            inject,
        } => run(
            config,
            aircraft,
            duration,
            out,
            record,
            json,
            quiet,
            external_services,
            epoch_realtime,
            inject,
        ),
    }
}

/// `--epoch-realtime`: ns since 1970 on CLOCK_REALTIME, or `+SECS` from now.
fn parse_epoch(s: &str) -> Result<i64, String> {
    if let Some(rel) = s.strip_prefix('+') {
        let secs: f64 = rel
            .parse()
            .map_err(|_| format!("`{s}`: +SECS needs a number of seconds"))?;
        if !(secs.is_finite() && secs > 0.0 && secs < 3600.0) {
            return Err(format!("`{s}`: between 0 and 3600 s from now"));
        }
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_err(|e| e.to_string())?;
        return Ok(now.as_nanos() as i64 + (secs * 1e9) as i64);
    }
    s.parse::<i64>()
        .ok()
        .filter(|&v| v > 0)
        .ok_or_else(|| format!("`{s}`: ns since 1970 (CLOCK_REALTIME) or +SECS"))
}

fn export_systemd(
    config: PathBuf,
    dir: PathBuf,
    run_dir: Option<PathBuf>,
    bin_dir: Option<PathBuf>,
) -> ExitCode {
    use launch::systemd;
    let Some(loaded) = load(Some(&config)) else {
        return ExitCode::from(2);
    };
    let absolute = |p: PathBuf| std::path::absolute(&p).unwrap_or(p);
    let opts = systemd::SystemdOptions {
        config: Some(absolute(config)),
        run_dir: absolute(run_dir.unwrap_or_else(|| {
            PathBuf::from(format!("/var/lib/skybus/{}", loaded.deployment.name))
        })),
        skybus: std::env::current_exe()
            .map(absolute)
            .unwrap_or_else(|_| "skybus".into()),
        bin_dir: absolute(bin_dir.unwrap_or_else(launch::default_bin_dir)),
    };
    let units = match systemd::units(&loaded, &opts) {
        Ok(u) => u,
        Err(e) => {
            eprintln!("skybus: {e}");
            return ExitCode::from(1);
        }
    };
    if let Err(e) = std::fs::create_dir_all(&dir) {
        eprintln!("skybus: {}: {e}", dir.display());
        return ExitCode::from(2);
    }
    for u in &units {
        let p = dir.join(&u.name);
        if let Err(e) = std::fs::write(&p, &u.text) {
            eprintln!("skybus: {}: {e}", p.display());
            return ExitCode::from(2);
        }
        outln!("{}", p.display());
    }
    ExitCode::SUCCESS
}

fn top(dir: Option<PathBuf>, once: bool) -> ExitCode {
    use skybus::top;
    let attached = top::find_run(dir.as_deref(), &skybus::bus::user_root())
        .and_then(|d| top::Attached::open(&d));
    let mut attached = match attached {
        Ok(a) => a,
        Err(e) => {
            eprintln!("skybus top: {e}");
            return ExitCode::from(1);
        }
    };
    if once {
        // Two reads half a second apart, so rates are measured, not zero.
        attached.sample();
        std::thread::sleep(std::time::Duration::from_millis(500));
        out!("{}", attached.sample().to_text());
        return ExitCode::SUCCESS;
    }
    match top::ui::run(attached) {
        Ok((exit, last)) => {
            if exit == top::ui::Exit::Ended {
                outln!(
                    "skybus top: deployment `{}` ended at logical {:.2} s",
                    last.deployment,
                    last.logical_s
                );
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("skybus top: terminal: {e}");
            ExitCode::from(2)
        }
    }
}

fn replay(
    recording: PathBuf,
    config: Option<PathBuf>,
    inputs: Option<Vec<String>>,
    out: PathBuf,
    json: bool,
) -> ExitCode {
    let Some(loaded) = load(config.as_deref()) else {
        return ExitCode::from(2);
    };
    match launch::replay::replay(&loaded, &recording, inputs, &out) {
        Ok(r) => {
            if json {
                outln!("{}", serde_json::to_string_pretty(&r).expect("serialises"));
            } else {
                let n: u64 = r.compared.iter().map(|(_, n)| n).sum();
                outln!(
                    "replay of {} into `{}`: fed {:?}, recomputed {:?}",
                    r.recording,
                    r.deployment,
                    r.inputs,
                    r.compared.iter().map(|(t, _)| t).collect::<Vec<_>>()
                );
                match &r.first_difference {
                    None => outln!("identical: {n} samples, bit for bit"),
                    Some(d) => outln!(
                        "DIFFERENT: `{}` at logical {:.6} s (sample {}), field `{}`: recorded {}, replayed {}",
                        d.topic, d.logical_s, d.index, d.field, d.recorded, d.replayed
                    ),
                }
            }
            if r.identical {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Err(e) => {
            eprintln!("skybus: {e}");
            ExitCode::from(2)
        }
    }
}

fn from_jsbsim(model: &str, altitude_ft: f64, speed_kts: f64, out: &std::path::Path) -> ExitCode {
    use skybus::sim::{aircraft::AircraftFile, jsbsim};
    let python = launch::helper::python();
    let text = match jsbsim::linearize(&python, model, altitude_ft, speed_kts)
        .and_then(|l| jsbsim::aircraft_file(&l))
    {
        Ok(t) => t,
        Err(e) => {
            eprintln!("skybus: {e}");
            return ExitCode::from(2);
        }
    };
    let file = match AircraftFile::from_toml_str(&text, &out.display().to_string()) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("skybus: JSBSim's `{model}` does not make a valid lateral model here: {e}");
            return ExitCode::from(1);
        }
    };
    if let Err(e) = std::fs::write(out, &text) {
        eprintln!("skybus: {}: {e}", out.display());
        return ExitCode::from(2);
    }
    let c = file.coefficients();
    let p = skybus::sim::aircraft::LinearLateralModel::from_coefficients(&c)
        .characteristic_polynomial();
    outln!(
        "{}: {} — true airspeed {:.1} m/s, pitch {:.2}°; Mx^wx {:.4}, Mx^b {:.4}, My^b {:.4}, My^wy {:.4}, Z^b {:.4}; open loop p^4 + {:.4} p^3 + {:.4} p^2 + {:.4} p + {:.5}",
        out.display(),
        file.meta.description,
        file.flight.speed_m_s,
        file.flight.pitch_deg,
        c.mx_omega_x,
        c.mx_beta,
        c.my_beta,
        c.my_omega_y,
        c.z_beta,
        p[1],
        p[2],
        p[3],
        p[4]
    );
    ExitCode::SUCCESS
}

fn doctor(probe_seconds: f64, json: bool) -> ExitCode {
    use skybus::exec::host;
    if !(probe_seconds.is_finite() && (0.0..=600.0).contains(&probe_seconds)) {
        eprintln!("skybus: --probe-seconds {probe_seconds}: give 0 to 600 s");
        return ExitCode::from(2);
    }
    let facts = host::HostFacts::probe();
    let advice = facts.advice();
    let steal = host::steal_share(500);
    let cpus: Vec<usize> = (0..facts.online_cpus).collect();
    let probe = if probe_seconds > 0.0 {
        host::wakeup_probe(&cpus, probe_seconds)
    } else {
        Vec::new()
    };
    if json {
        let v = serde_json::json!({
            "host": facts,
            "checks": advice.iter().map(|(c, v, ok, a)| serde_json::json!({"check": c, "value": v, "ok": ok, "advice": a})).collect::<Vec<_>>(),
            "steal_share": steal,
            "wakeup_probe": probe.iter().map(|(c, rt, p)| serde_json::json!({"cpu": c, "realtime": rt, "latency_us": p})).collect::<Vec<_>>(),
            "probe_seconds": probe_seconds,
        });
        outln!("{}", serde_json::to_string_pretty(&v).expect("serialises"));
        return ExitCode::SUCCESS;
    }
    outln!(
        "skybus doctor: kernel {}, {} CPUs",
        facts.kernel,
        facts.online_cpus
    );
    for (check, value, ok, a) in &advice {
        outln!(
            "{:<4} {:<24} {:<40} {}",
            if *ok { "ok" } else { "FIX" },
            check,
            value,
            a
        );
    }
    let worst = steal.iter().map(|s| s.1).fold(0.0, f64::max);
    outln!(
        "{:<4} {:<24} {:<40} {}",
        if worst < 0.01 { "ok" } else { "FIX" },
        "hypervisor steal",
        format!("{:.2} % (worst CPU, 0.5 s)", worst * 100.0),
        if worst < 0.01 {
            "the hypervisor is not taking this VM's CPUs"
        } else {
            "another guest is taking CPU time: dedicated vCPUs (pinning on the host) avoid it"
        }
    );
    for (cpu, rt, p) in &probe {
        outln!(
            "{:<4} {:<24} {:<40} {}",
            if p.p999 < 100.0 { "ok" } else { "FIX" },
            format!("wake-up latency cpu{cpu}"),
            format!(
                "p50 {:.1} p99 {:.1} p99.9 {:.1} max {:.1} µs",
                p.p50, p.p99, p.p999, p.max
            ),
            format!(
                "{} s of 1 kHz absolute sleeps{}",
                probe_seconds,
                if *rt {
                    " at SCHED_FIFO 90"
                } else {
                    " WITHOUT SCHED_FIFO (no CAP_SYS_NICE)"
                }
            )
        );
    }
    ExitCode::SUCCESS
}

fn export_csv(recording: PathBuf, topics: Vec<String>, out: PathBuf) -> ExitCode {
    let streams = match launch::mcap_file::read(&recording) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("skybus: {e}");
            return ExitCode::from(2);
        }
    };
    for t in &topics {
        if !streams.contains_key(t) {
            eprintln!(
                "skybus: {}: no topic `{t}` (it has {:?})",
                recording.display(),
                streams.keys().collect::<Vec<_>>()
            );
            return ExitCode::from(2);
        }
    }
    if let Err(e) = std::fs::create_dir_all(&out) {
        eprintln!("skybus: {}: {e}", out.display());
        return ExitCode::from(2);
    }
    for (topic, s) in &streams {
        if !topics.is_empty() && !topics.contains(topic) {
            continue;
        }
        let mut text = launch::recorder::csv_header(&s.layout);
        text.push('\n');
        for (_, bytes) in &s.samples {
            launch::recorder::csv_row(&s.layout, bytes, &mut text);
        }
        let path = out.join(format!("{topic}.csv"));
        if let Err(e) = std::fs::write(&path, text) {
            eprintln!("skybus: {}: {e}", path.display());
            return ExitCode::from(2);
        }
        outln!("{}: {} rows", path.display(), s.samples.len());
    }
    ExitCode::SUCCESS
}

/// Loads a deployment, flying `aircraft` instead of its own when given.
fn load_with(
    path: Option<&std::path::Path>,
    aircraft: Option<&std::path::Path>,
) -> Option<config::LoadedDeployment> {
    let loaded = load(path)?;
    match aircraft {
        None => Some(loaded),
        Some(a) => skybus::flight::with_aircraft(loaded, a)
            .map_err(|e| eprintln!("skybus: {e}"))
            .ok(),
    }
}

/// Loads a deployment (None = the embedded default), printing why it cannot be loaded.
fn load(path: Option<&std::path::Path>) -> Option<config::LoadedDeployment> {
    config::load(path, &skybus::flight::FLIGHT)
        .map_err(|e| eprintln!("skybus: {e}"))
        .ok()
}

/// `propose`: (LET margin µs, shrink LETs) when `--propose-offsets` was given.
fn check(path: Option<PathBuf>, json: bool, propose: Option<(u64, bool)>) -> ExitCode {
    let Some(loaded) = load(path.as_deref()) else {
        return ExitCode::from(2);
    };
    let schedule = match plan::schedule(&loaded.deployment) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("skybus: {}: {e}", loaded.origin);
            return ExitCode::from(2);
        }
    };
    let proposal = match propose {
        None => None,
        Some((margin_us, shrink_lets)) => {
            let opts = skybus::sched::align::AlignOptions {
                tick_ns: loaded.deployment.base_tick_us * 1000,
                margin_ns: margin_us * 1000,
                shrink_lets,
            };
            match launch::align::propose(&loaded.deployment, &loaded.catalog, &schedule, opts) {
                Ok((p, _)) => Some(p),
                Err(e) => {
                    eprintln!("skybus: {}: {e}", loaded.origin);
                    return ExitCode::from(1);
                }
            }
        }
    };
    if let (true, Some(p)) = (json, &proposal) {
        outln!(
            "{}",
            serde_json::to_string_pretty(p).expect("proposal serialises")
        );
    } else if json {
        outln!(
            "{}",
            serde_json::to_string_pretty(&schedule).expect("schedule serialises")
        );
    } else {
        outln!(
            "deployment `{}` ({})",
            loaded.deployment.name,
            loaded.origin
        );
        out!("{schedule}");
        for (s, t) in loaded.deployment.tasks().filter(|(_, t)| t.is_background()) {
            outln!(
                "background: {} (service {}) on CPU {}: SCHED_OTHER nice 10, period {} µs, deadline {} µs, not in the analysis",
                t.name,
                s.name,
                t.core.unwrap_or(loaded.deployment.cores[0]),
                t.period_us,
                t.deadline_us()
            );
        }
        for (name, i) in plan::chain_intervals(&loaded.deployment, &loaded.catalog, &schedule) {
            match i {
                Some(i) => outln!(
                    "chain {name}: data age {:.1}–{:.1} µs by the timeline (periods, offsets, LETs); measured end-to-end must lie in {:.1}–{:.1} µs without misses",
                    i.age_min_us, i.age_max_us, i.bound_min_us, i.bound_max_us
                ),
                None => outln!("chain {name}: no data age (it starts on another box, or a stage is external or background)"),
            }
        }
        if let Some(p) = &proposal {
            out!("{p}");
        }
    }
    match plan::admit(&loaded) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("skybus: {e}");
            ExitCode::from(1)
        }
    }
}

fn run(
    path: Option<PathBuf>,
    aircraft: Option<PathBuf>,
    duration: Option<f64>,
    out: PathBuf,
    record: Option<PathBuf>,
    json: bool,
    quiet: bool,
    external_services: bool,
    epoch_realtime_ns: Option<i64>,
    inject: Vec<skybus::config::InjectedFault>,
) -> ExitCode {
    let Some(loaded) = load_with(path.as_deref(), aircraft.as_deref()) else {
        return ExitCode::from(2);
    };
    let opts = RunOptions {
        out_dir: out.clone(),
        duration_s: duration,
        bin_dir: None,
        progress: !quiet && !json,
        record,
        external_services,
        epoch_realtime_ns,
        inject,
    };
    match launch::run(&loaded, &opts) {
        Ok(report) => {
            if json {
                outln!(
                    "{}",
                    serde_json::to_string_pretty(&report).expect("report serialises")
                );
            } else {
                out!("{}", skybus::report::print_table(&report));
                outln!("\nreport: {}", out.join("report.json").display());
            }
            ExitCode::SUCCESS
        }
        Err(e @ (launch::LaunchError::Refused(_) | launch::LaunchError::MachineOverload(_))) => {
            eprintln!("skybus: {e}");
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("skybus: {e}");
            ExitCode::from(2)
        }
    }
}

fn run_lockstep(
    path: Option<PathBuf>,
    aircraft: Option<PathBuf>,
    duration: Option<f64>,
    out: PathBuf,
    record: Option<PathBuf>,
    json: bool,
) -> ExitCode {
    let Some(loaded) = load_with(path.as_deref(), aircraft.as_deref()) else {
        return ExitCode::from(2);
    };
    if let Err(e) = std::fs::create_dir_all(&out) {
        eprintln!("skybus: {}: {e}", out.display());
        return ExitCode::from(2);
    }
    match launch::lockstep::run(&loaded, duration, &out, record.as_deref()) {
        Ok(r) => {
            if json {
                outln!("{}", serde_json::to_string_pretty(&r).expect("serialises"));
            } else {
                outln!(
                    "lockstep run `{}`: {:.1} s logical, {} releases, seed {}",
                    r.deployment,
                    r.duration_s,
                    r.releases,
                    r.seed
                );
                for text in &r.section_text {
                    out!("{text}");
                }
                outln!("records in {}", out.join("record").display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("skybus: {e}");
            ExitCode::from(2)
        }
    }
}

fn fail(msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("skybus: {msg}");
    ExitCode::from(2)
}

fn parse_list(what: &str, text: &str) -> Result<Vec<f64>, String> {
    text.split(',')
        .map(|t| {
            t.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("{what}: `{t}` is not a finite number"))
        })
        .collect()
}

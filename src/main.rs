//! The `skybus` command line: run a deployment, check its schedulability.

use clap::{Parser, Subcommand};

/// Writes to stdout; a closed pipe (`skybus … | head`) ends the program quietly instead of
/// panicking.
fn emit(text: &str) {
    use std::io::Write;
    let mut o = std::io::stdout().lock();
    if o.write_all(text.as_bytes()).and_then(|()| o.flush()).is_err() {
        std::process::exit(0);
    }
}

macro_rules! out {
    ($($t:tt)*) => { emit(&format!($($t)*)) };
}

macro_rules! outln {
    ($($t:tt)*) => {{ emit(&format!($($t)*)); emit("\n"); }};
}
use skybus::config;
use skybus::launch::{self, plan, RunOptions};
use std::path::PathBuf;
use std::process::ExitCode;

/// Zero-copy shared-memory real-time middleware for avionics.
///
/// Without a subcommand, runs the embedded default deployment (heavy-transport roll loop, four
/// service processes on two cores) and prints the deadline table.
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
        /// Fly the whole deployment in this process on a virtual clock (no real time): the
        /// streams a miss-free real run must reproduce bit for bit.
        #[arg(long)]
        lockstep: bool,
    },
    /// Validate a deployment and print its schedulability analysis.
    Check {
        /// Deployment file (default: the embedded config/default.toml).
        config: Option<PathBuf>,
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
    });
    match cmd {
        Cmd::Check { config, json } => check(config, json),
        Cmd::Run { config, duration, out, json, quiet, lockstep: true } => run_lockstep(config, duration, out, json, quiet),
        Cmd::Run { config, duration, out, json, quiet, lockstep: false } => run(config, duration, out, json, quiet),
    }
}

/// Loads a deployment (None = the embedded default), printing why it cannot be loaded.
fn load(path: Option<&std::path::Path>) -> Option<config::LoadedDeployment> {
    config::load(path).map_err(|e| eprintln!("skybus: {e}")).ok()
}

fn check(path: Option<PathBuf>, json: bool) -> ExitCode {
    let Some(loaded) = load(path.as_deref()) else { return ExitCode::from(2) };
    let schedule = match plan::schedule(&loaded.deployment) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("skybus: {}: {e}", loaded.origin);
            return ExitCode::from(2);
        }
    };
    if json {
        outln!("{}", serde_json::to_string_pretty(&schedule).expect("schedule serialises"));
    } else {
        outln!("deployment `{}` ({})", loaded.deployment.name, loaded.origin);
        out!("{schedule}");
    }
    match plan::admit(&loaded) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("skybus: {e}");
            ExitCode::from(1)
        }
    }
}

fn run(path: Option<PathBuf>, duration: Option<f64>, out: PathBuf, json: bool, quiet: bool) -> ExitCode {
    let Some(loaded) = load(path.as_deref()) else { return ExitCode::from(2) };
    let opts = RunOptions { out_dir: out.clone(), duration_s: duration, bin_dir: None, progress: !quiet && !json };
    match launch::run(&loaded, &opts) {
        Ok(report) => {
            if json {
                outln!("{}", serde_json::to_string_pretty(&report).expect("report serialises"));
            } else {
                out!("{}", skybus::report::print_table(&report));
                outln!("\nreport: {}", out.join("report.json").display());
            }
            ExitCode::SUCCESS
        }
        Err(e @ launch::LaunchError::Refused(_)) => {
            eprintln!("skybus: {e}");
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("skybus: {e}");
            ExitCode::from(2)
        }
    }
}

fn run_lockstep(path: Option<PathBuf>, duration: Option<f64>, out: PathBuf, json: bool, _quiet: bool) -> ExitCode {
    let Some(loaded) = load(path.as_deref()) else { return ExitCode::from(2) };
    if let Err(e) = std::fs::create_dir_all(&out) {
        eprintln!("skybus: {}: {e}", out.display());
        return ExitCode::from(2);
    }
    match launch::lockstep::run(&loaded, duration, &out) {
        Ok(r) => {
            if json {
                outln!("{}", serde_json::to_string_pretty(&r).expect("serialises"));
            } else {
                outln!("lockstep run `{}`: {:.1} s logical, {} releases, seed {}", r.deployment, r.duration_s, r.releases, r.seed);
                for c in &r.flight.captures {
                    outln!(
                        "bank {:.1}° → {:.1}° at {:.1} s: overshoot {:.3}°, settles (±1°) in {}, final error {:.3}°",
                        c.from_deg, c.to_deg, c.at_s, c.overshoot_deg,
                        c.settling_s.map(|v| format!("{v:.2} s")).unwrap_or_else(|| "never".into()),
                        c.final_error_deg
                    );
                }
                outln!("max |sideslip| {:.3}°; records in {}", r.flight.max_sideslip_deg, out.join("record").display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("skybus: {e}");
            ExitCode::from(2)
        }
    }
}

//! `skybus`: run a deployment, check its schedulability, replay a recording, watch a run, export
//! it, check the box. A thin main over the core library (`skybus`): this binary links no
//! bundle. Commands of a bundle (`skybus analyze …`, `skybus aircraft …`) are binaries of their
//! own, found beside this one as `skybus-<command>` (the way git finds its subcommands).

mod cmd;
mod top;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Zero-copy shared-memory real-time middleware for avionics.
///
/// Without a subcommand, runs the embedded default deployment (a heavy transport's roll loop, a
/// ship datalink, the sensing services and the identification pipeline: fourteen service
/// processes on two cores) and prints the deadline table. Any other command NAME runs
/// `skybus-NAME` beside this binary (the flight bundle's: `analyze`, `aircraft`).
#[derive(Parser)]
#[command(name = "skybus", version, about, allow_external_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Cmd>,
}

#[derive(Subcommand)]
enum Cmd {
    /// Start every service of a deployment as its own process, fly it, print and write the report.
    Run(cmd::run::RunArgs),
    /// Validate a deployment and print its schedulability analysis.
    Check(cmd::check::CheckArgs),
    /// Feed a recording's inputs back into the deployment it was flown with (or another) on the
    /// lockstep clock and check that every other recorded topic comes out bit for bit the same
    /// (exit 1 at the first difference).
    Replay(cmd::replay::ReplayArgs),
    /// Is this box fit for real time? Checks what decides whether deadlines hold, with the
    /// measured value and what to change, and probes wake-up latency on every CPU.
    Doctor(cmd::doctor::DoctorArgs),
    /// Watch a running deployment live: per task rate, response times, misses, stale reads,
    /// restarts and health; per topic rates and losses. Reads the run's status pages, so it
    /// never touches a real-time path; `q` quits.
    Top(cmd::top::TopArgs),
    /// Convert a recording for other tools, or a deployment into systemd units.
    Export {
        #[command(subcommand)]
        what: cmd::export::ExportCmd,
    },
    /// A bundle's command: runs `skybus-<NAME> ARGS…` from beside this binary.
    #[command(external_subcommand)]
    External(Vec<String>),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli
        .command
        .unwrap_or_else(|| Cmd::Run(cmd::run::RunArgs::default_run()))
    {
        Cmd::Run(a) => cmd::run::run(a),
        Cmd::Check(a) => cmd::check::check(a),
        Cmd::Replay(a) => cmd::replay::replay(a),
        Cmd::Doctor(a) => cmd::doctor::doctor(a),
        Cmd::Top(a) => cmd::top::top(a),
        Cmd::Export { what } => cmd::export::export(what),
        Cmd::External(args) => cmd::external::run(&args),
    }
}

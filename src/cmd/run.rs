//! `skybus run`: fly a deployment as processes in real time (or `--lockstep` on a virtual
//! clock), print the deadline table and write the report.

use super::{load, out, outln};
use clap::Args;
use skybus::config::{InjectedFault, Override};
use skybus::launch::{self, RunOptions};
use std::path::PathBuf;
use std::process::ExitCode;

/// `skybus run`'s arguments.
#[derive(Args)]
pub struct RunArgs {
    /// Deployment file (default: the embedded config/default.toml).
    pub config: Option<PathBuf>,
    /// Logical duration, s (default: the deployment's duration_s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Output directory for report.json, report.txt, histograms/, record/.
    #[arg(long, default_value = "skybus-out")]
    pub out: PathBuf,
    /// Print report.json to stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Fly the whole deployment on a virtual clock (no real time), its services hosted by
    /// their binaries and stepped by the launcher: the streams a miss-free real run must
    /// reproduce bit for bit.
    #[arg(long)]
    pub lockstep: bool,
    /// Write the MCAP recording here (default: DIR/record.mcap).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Replace a value of the deployment file (repeatable), checked as if the file said it:
    /// a dotted key (`exec.spin_margin_us`, `service.imu.task.imu.wcet_us`, a bundle's
    /// `roll_autopilot.bank_command_rate_deg_s` or `aircraft.file`) and a TOML value.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<Override>,
    /// Do not start the services: their units do (`export systemd`). Create the domain, wait
    /// for every service to announce itself, set the epoch, record, monitor and report.
    #[arg(long)]
    pub external_services: bool,
    /// Logical 0 at this CLOCK_REALTIME instant, ns since 1970 (or `+SECS` from now): boxes
    /// given the same instant fly one timeline (their clocks synchronised, e.g. by PTP).
    #[arg(long, value_name = "NS|+SECS", value_parser = parse_epoch)]
    pub epoch_realtime: Option<i64>,
    /// Write the run's verdicts as JUnit XML here: a test case per `[[expect]]` and per task's
    /// deadlines (own misses fail it, platform misses skip it). The run then exits 1 when one
    /// fails (an `[[expect]]` that fails always does).
    #[arg(long, value_name = "FILE.xml")]
    pub junit: Option<PathBuf>,
    /// Inject a fault at a logical time (repeatable): kill:SERVICE, stop:SERVICE:SECS,
    /// overrun:TASK:MICROS, garbage:TOPIC, slow-reader:TOPIC, corrupt:TOPIC, each @SECONDS.
    #[arg(long, value_name = "FAULT@SECONDS")]
    pub inject: Vec<InjectedFault>,
}

impl RunArgs {
    /// `skybus` without a command: the embedded default, as `skybus run` flies it.
    pub fn default_run() -> Self {
        Self {
            config: None,
            duration: None,
            out: "skybus-out".into(),
            json: false,
            quiet: false,
            lockstep: false,
            record: None,
            set: Vec::new(),
            external_services: false,
            epoch_realtime: None,
            junit: None,
            inject: Vec::new(),
        }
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

/// `skybus run`.
pub fn run(a: RunArgs) -> ExitCode {
    if a.lockstep {
        return run_lockstep(a);
    }
    let Some(loaded) = load(a.config.as_deref(), &a.set) else {
        return ExitCode::from(2);
    };
    let opts = RunOptions {
        out_dir: a.out.clone(),
        duration_s: a.duration,
        bin_dir: None,
        progress: !a.quiet && !a.json,
        record: a.record,
        external_services: a.external_services,
        epoch_realtime_ns: a.epoch_realtime,
        inject: a.inject,
    };
    match launch::run(&loaded, &opts) {
        Ok(report) => {
            if a.json {
                outln!(
                    "{}",
                    serde_json::to_string_pretty(&report).expect("report serialises")
                );
            } else {
                out!("{}", skybus::report::print_table(&report));
                outln!("\nreport: {}", a.out.join("report.json").display());
            }
            let cases = launch::expect::test_cases(&report);
            verdict(
                &report.deployment,
                report.duration_s,
                &cases,
                a.junit.as_deref(),
            )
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

fn run_lockstep(a: RunArgs) -> ExitCode {
    let Some(loaded) = load(a.config.as_deref(), &a.set) else {
        return ExitCode::from(2);
    };
    match launch::lockstep::run(&loaded, a.duration, &a.out, a.record.as_deref()) {
        Ok(r) => {
            if a.json {
                outln!("{}", serde_json::to_string_pretty(&r).expect("serialises"));
            } else {
                outln!(
                    "lockstep run `{}`: {:.1} s logical, {} releases, seed {}, {} host process(es)",
                    r.deployment,
                    r.duration_s,
                    r.releases,
                    r.seed,
                    r.hosts
                );
                for text in &r.section_text {
                    out!("{text}");
                }
                for e in &r.expectations {
                    outln!(
                        "{} {}: {}",
                        if e.passed { "ok  " } else { "FAIL" },
                        e.name,
                        e.detail
                    );
                }
                outln!("records in {}", a.out.join("record").display());
            }
            let cases: Vec<_> = r
                .expectations
                .iter()
                .map(|e| launch::expect::TestCase {
                    class: format!("skybus.{}.expect", r.deployment),
                    name: e.name.clone(),
                    failure: (!e.passed).then(|| e.detail.clone()),
                    skipped: None,
                })
                .collect();
            verdict(&r.deployment, r.duration_s, &cases, a.junit.as_deref())
        }
        Err(e) => {
            eprintln!("skybus: {e}");
            ExitCode::from(2)
        }
    }
}

/// Writes the JUnit file when asked; exit 1 when an expectation failed, or, with `--junit`,
/// when any test case did.
fn verdict(
    suite: &str,
    seconds: f64,
    cases: &[launch::expect::TestCase],
    junit: Option<&std::path::Path>,
) -> ExitCode {
    if let Some(path) = junit {
        let xml = launch::expect::junit_xml(&format!("skybus.{suite}"), seconds, cases);
        if let Err(e) = std::fs::write(path, xml) {
            eprintln!("skybus: {}: {e}", path.display());
            return ExitCode::from(2);
        }
    }
    let expectation_failed = cases
        .iter()
        .any(|c| c.failure.is_some() && c.class.ends_with(".expect"));
    let any_failed = cases.iter().any(|c| c.failure.is_some());
    if expectation_failed || (junit.is_some() && any_failed) {
        let n = cases.iter().filter(|c| c.failure.is_some()).count();
        eprintln!("skybus: {n} of {} test cases failed", cases.len());
        return ExitCode::from(1);
    }
    ExitCode::SUCCESS
}

//! `skybus export`: a recording as CSV, or a deployment as systemd units.

use super::{load, outln};
use clap::Subcommand;
use skybus::launch;
use std::path::PathBuf;
use std::process::ExitCode;

/// What `skybus export` writes.
#[derive(Subcommand)]
pub enum ExportCmd {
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

/// `skybus export …`.
pub fn export(what: ExportCmd) -> ExitCode {
    match what {
        ExportCmd::Systemd {
            config,
            dir,
            run_dir,
            bin_dir,
        } => export_systemd(config, dir, run_dir, bin_dir),
        ExportCmd::Csv {
            recording,
            topics,
            out,
        } => export_csv(recording, topics, out),
    }
}

fn export_systemd(
    config: PathBuf,
    dir: PathBuf,
    run_dir: Option<PathBuf>,
    bin_dir: Option<PathBuf>,
) -> ExitCode {
    use launch::systemd;
    let Some(loaded) = load(Some(&config), &[]) else {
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

//! `skybus replay`: a recording's inputs fed back into the deployment it was flown with (carried
//! in the recording) or into another one, every other recorded topic compared bit for bit.

use super::{load, outln};
use clap::Args;
use skybus::config::Override;
use skybus::launch;
use std::path::PathBuf;
use std::process::ExitCode;

/// `skybus replay`'s arguments.
#[derive(Args)]
pub struct ReplayArgs {
    /// The recording (`run --out DIR` writes DIR/record.mcap).
    pub recording: PathBuf,
    /// Deployment file to replay into (default: the one the recording was flown with); its
    /// differences from the recorded one are listed first.
    pub config: Option<PathBuf>,
    /// Topics to feed from the recording, comma-separated (default: the first topic of every
    /// [[chain]], the outputs of tasks that read nothing, of gateways and of external
    /// participants).
    #[arg(long, value_delimiter = ',')]
    pub inputs: Option<Vec<String>>,
    /// Replace a value of the deployment given (repeatable; see `run --set`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<Override>,
    /// Output directory for replay.json and the recomputed topics.
    #[arg(long, default_value = "skybus-replay")]
    pub out: PathBuf,
    #[arg(long)]
    pub json: bool,
}

/// `skybus replay`.
pub fn replay(a: ReplayArgs) -> ExitCode {
    let flown = match launch::recording::flown_with(&a.recording) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("skybus: {e}");
            return ExitCode::from(2);
        }
    };
    let loaded = match (&a.config, flown) {
        (Some(p), flown) => {
            let Some(given) = load(Some(p), &a.set) else {
                return ExitCode::from(2);
            };
            if let Some(f) = &flown {
                for d in launch::recording::differences(&f.deployment, &given.deployment) {
                    eprintln!(
                        "skybus: note: {} differs from the recorded deployment: {d}",
                        given.origin
                    );
                }
            }
            given
        }
        (None, Some(f)) => f.into_loaded(),
        (None, None) => {
            eprintln!(
                "skybus: {} does not carry the deployment it was flown with (recorded before skybus kept it); name the deployment file",
                a.recording.display()
            );
            return ExitCode::from(2);
        }
    };
    match launch::replay::replay(&loaded, &a.recording, a.inputs, &a.out) {
        Ok(r) => {
            if a.json {
                outln!("{}", serde_json::to_string_pretty(&r).expect("serialises"));
            } else {
                print_text(&r);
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

fn print_text(r: &launch::replay::ReplayReport) {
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
            d.topic,
            d.logical_s,
            d.index,
            d.field,
            d.recorded,
            d.replayed
        ),
    }
}

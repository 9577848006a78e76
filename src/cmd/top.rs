//! `skybus top`: the live view of a running deployment, from its status pages.

use super::{out, outln};
use crate::top;
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;

/// `skybus top`'s arguments.
#[derive(Args)]
pub struct TopArgs {
    /// The run's output directory (`run --out DIR`; default: the only deployment running).
    pub dir: Option<PathBuf>,
    /// Print one snapshot as text and exit (for scripts; no terminal needed).
    #[arg(long)]
    pub once: bool,
}

/// `skybus top`.
pub fn top(a: TopArgs) -> ExitCode {
    let (dir, once) = (a.dir, a.once);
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

//! The commands of `skybus`, one module each; what they share is here.

pub mod check;
pub mod doctor;
pub mod export;
pub mod external;
pub mod replay;
pub mod run;
pub mod top;

use skybus::config::{self, LoadOptions, LoadedDeployment, Override};
use std::path::Path;

/// The deployment `cargo run --release` flies: the distribution's default, embedded. It names
/// its aircraft relative to `config/`, which the flight bundle embeds too.
pub const DEFAULT_DEPLOYMENT: &str = include_str!("../../config/default.toml");
/// What errors call the embedded default deployment.
pub const DEFAULT_ORIGIN: &str = "<embedded>/config/default.toml";

/// Writes to stdout; a closed pipe (`skybus … | head`) ends the program quietly instead of
/// panicking.
pub fn emit(text: &str) {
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
    ($($t:tt)*) => { $crate::cmd::emit(&format!($($t)*)) };
}

macro_rules! outln {
    ($($t:tt)*) => {{ $crate::cmd::emit(&format!($($t)*)); $crate::cmd::emit("\n"); }};
}
pub(crate) use {out, outln};

/// Loads a deployment (None = the embedded default) with `--set` overrides, printing why it
/// cannot be loaded.
pub fn load(path: Option<&Path>, overrides: &[Override]) -> Option<LoadedDeployment> {
    let opts = LoadOptions {
        overrides: overrides.to_vec(),
    };
    match path {
        None => config::load_text(DEFAULT_DEPLOYMENT, DEFAULT_ORIGIN, None, &opts),
        Some(p) => config::load_file(p, &opts),
    }
    .map_err(|e| eprintln!("skybus: {e}"))
    .ok()
}

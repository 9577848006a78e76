//! The flight bundle's commands, run by the `skybus` command as `skybus-<command>` found beside
//! it (the way git finds its subcommands): `skybus analyze …` runs `skybus-analyze …`, and
//! `skybus aircraft from-jsbsim …` runs the aircraft service binary's `from-jsbsim` command.
//! The `skybus` binary itself links none of this.

pub mod aircraft;
pub mod analyze;

use std::process::ExitCode;

/// Writes to stdout; a closed pipe (`… | head`) ends the program quietly instead of panicking.
pub(crate) fn emit(text: &str) {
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
    ($($t:tt)*) => { $crate::cli::emit(&format!($($t)*)) };
}

macro_rules! outln {
    ($($t:tt)*) => {{ $crate::cli::emit(&format!($($t)*)); $crate::cli::emit("\n"); }};
}
pub(crate) use {out, outln};

/// A refusal of the command's input: the message on stderr, exit 2.
pub(crate) fn fail(msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("skybus: {msg}");
    ExitCode::from(2)
}

/// A comma-separated list of finite numbers, or an error naming the flag.
pub(crate) fn parse_list(what: &str, text: &str) -> Result<Vec<f64>, String> {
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

//! `skybus NAME ARGS…` for a command this binary does not have: runs `skybus-NAME ARGS…` from
//! beside it (or `SKYBUS_BIN_DIR`), the way git runs `git-NAME`. The flight bundle's `analyze`
//! and `aircraft` commands are found so; a user's bundle adds commands the same way.

use std::process::ExitCode;

/// Replaces this process with `skybus-<args[0]>`, or says why it cannot.
pub fn run(args: &[String]) -> ExitCode {
    use std::os::unix::process::CommandExt;
    let Some((name, rest)) = args.split_first() else {
        return ExitCode::from(2);
    };
    let dir = skybus::config::catalog::default_bin_dir();
    let binary = dir.join(format!("skybus-{name}"));
    if !binary.is_file() {
        eprintln!(
            "skybus: no command `{name}`: neither a command of skybus nor a `skybus-{name}` in {} (see `skybus --help`)",
            dir.display()
        );
        return ExitCode::from(2);
    }
    let e = std::process::Command::new(&binary).args(rest).exec();
    eprintln!("skybus: cannot run `{}`: {e}", binary.display());
    ExitCode::from(2)
}

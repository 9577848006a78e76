//! What the benchmarks share: building and finding the workspace's other binaries.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// The repository root.
pub const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Where this benchmark's profile puts binaries (`target/release`, or whatever
/// `CARGO_TARGET_DIR` says): the bench runs from its `deps/` directory.
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the bench's own path");
    let deps = exe.parent().expect("deps/");
    deps.parent().unwrap_or(deps).to_path_buf()
}

/// Builds binary `bin` of workspace package `package` (release, in the shared target
/// directory: nothing is built twice) and returns its path.
pub fn workspace_binary(package: &str, bin: &str) -> Result<PathBuf, String> {
    let out = Command::new(env!("CARGO"))
        .args(["build", "--release", "--quiet", "-p", package, "--bin", bin])
        .current_dir(ROOT)
        .output()
        .map_err(|e| format!("cargo: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "building {package}: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let path = bin_dir().join(bin);
    if !Path::new(&path).exists() {
        return Err(format!("{} was not built", path.display()));
    }
    Ok(path)
}

/// Makes sure `command` exists: installed with apt-get (`package`) when it is missing and this
/// is root, else said once with how (`who` names the bench in the message).
pub fn ensure_installed(command: &str, package: &str, who: &str) {
    use std::process::{Command, Stdio};
    let present = || {
        Command::new(command)
            .arg("--help")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok()
    };
    if present() {
        return;
    }
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("{who}: no {command}: install {package} (sudo apt-get install {package})");
        return;
    }
    eprintln!("{who}: no {command}; installing {package} with apt-get");
    let apt = |args: &[&str]| {
        Command::new("apt-get")
            .args(args)
            .stdout(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    };
    if !(apt(&["update", "-qq"]) && apt(&["install", "-y", "-qq", package]) && present()) {
        eprintln!("{who}: apt-get install {package} failed");
    }
}

//! An isolated iceoryx2 domain per deployment run: its own file prefix, cleaned when the run ends
//! and, if the run was killed, on the next start.
//!
//! Every user's domains live under a root directory of their own ([`user_root`]): iceoryx2's
//! default `/tmp/iceoryx2/` is created owner-only by whoever runs first, after which every other
//! user's node creation fails. The shared-memory files themselves (`/dev/shm/<prefix>…`) are
//! owner-only and carry the run's prefix, so two users' runs never meet.

use iceoryx2::config::Config;
use iceoryx2::prelude::{FileName, SemanticString};
use std::path::{Path, PathBuf};

/// The iceoryx2 settings skybus ships (`bus/iceoryx2.toml`), embedded so a binary works from
/// any directory and never depends on a user's global iceoryx2 config.
pub const ICEORYX2_TOML: &str = include_str!("iceoryx2.toml");

/// Every skybus domain prefix starts with this, followed by the launcher's pid.
const PREFIX_HEAD: &str = "skybus";

/// Why a [`Domain`] could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum DomainError {
    /// The embedded iceoryx2 config does not parse, or a config file cannot be written or loaded.
    #[error("the embedded iceoryx2.toml is invalid: {0}")]
    Config(String),
    /// The domain prefix is not a valid iceoryx2 file name.
    #[error("domain prefix `{0}` is not a valid iceoryx2 file name")]
    Prefix(String),
    /// The user's iceoryx2 root directory cannot be created, is not ours, or is not a valid path.
    #[error("iceoryx2 root directory {path}: {reason}")]
    Root {
        /// The root directory.
        path: String,
        /// What is wrong with it.
        reason: String,
    },
}

/// The directory this user's skybus domains keep their iceoryx2 node and service files in:
/// `$XDG_RUNTIME_DIR/skybus/` when that is a directory of ours, else `/tmp/skybus-<uid>/`.
/// `SKYBUS_IPC_ROOT` overrides both (tests, or a box that mounts a dedicated tmpfs).
pub fn user_root() -> PathBuf {
    if let Ok(p) = std::env::var("SKYBUS_IPC_ROOT") {
        return PathBuf::from(p);
    }
    // SAFETY: getuid cannot fail.
    let uid = unsafe { libc::getuid() };
    if let Ok(xdg) = std::env::var("XDG_RUNTIME_DIR") {
        use std::os::unix::fs::MetadataExt;
        let xdg = PathBuf::from(xdg);
        // A runtime dir inherited from another user (`runuser` keeps the environment) is not ours.
        if std::fs::metadata(&xdg).is_ok_and(|m| m.is_dir() && m.uid() == uid) {
            return xdg.join("skybus");
        }
    }
    PathBuf::from(format!("/tmp/skybus-{uid}"))
}

/// Creates `dir` owner-only (0700) if needed and checks that it is ours and nobody else's to
/// write: a directory planted by another user in /tmp must not receive our shared-memory bookkeeping.
fn ensure_private_dir(dir: &Path) -> Result<(), DomainError> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
    let err = |reason: String| DomainError::Root {
        path: dir.display().to_string(),
        reason,
    };
    if !dir.exists() {
        std::fs::DirBuilder::new()
            .recursive(true)
            .mode(0o700)
            .create(dir)
            .map_err(|e| err(format!("cannot create it: {e}")))?;
    }
    let meta = std::fs::symlink_metadata(dir).map_err(|e| err(e.to_string()))?;
    // SAFETY: getuid cannot fail.
    let uid = unsafe { libc::getuid() };
    if !meta.is_dir() {
        return Err(err("exists and is not a directory".into()));
    }
    if meta.uid() != uid {
        return Err(err(format!(
            "belongs to uid {}, not to us (uid {uid}); remove it or set SKYBUS_IPC_ROOT",
            meta.uid()
        )));
    }
    if meta.mode() & 0o022 != 0 {
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700))
            .map_err(|e| err(format!("is writable by others and cannot be fixed: {e}")))?;
    }
    Ok(())
}

/// One isolated iceoryx2 domain.
#[derive(Clone)]
pub struct Domain {
    prefix: String,
    config: Config,
}

/// iceoryx2 logs at `Info` by default, and warns (two lines on stderr) whenever a peer vanishes
/// mid-connection, which every process of a run sees when one service fails to start or is
/// killed: the launcher reports those events itself, once. So a skybus process logs iceoryx2's
/// errors only, unless `IOX2_LOG_LEVEL` (iceoryx2's own variable) asks for more.
fn quiet_iceoryx2() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error)
    });
}

impl Domain {
    /// A fresh domain owned by the current process (its pid is part of the prefix, so a later
    /// start can tell whether the owner is still alive).
    pub fn new_for_this_process() -> Result<Self, DomainError> {
        use std::sync::atomic::{AtomicU32, Ordering};
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let nonce = (crate::time::monotonic_ns() / 1000) % 0xFFFF_FF;
        Self::with_prefix(&format!(
            "{PREFIX_HEAD}{}x{nonce:x}{n}_",
            std::process::id()
        ))
    }

    /// Joins the domain with the given prefix (a service process joining its launcher's run).
    pub fn with_prefix(prefix: &str) -> Result<Self, DomainError> {
        quiet_iceoryx2();
        let mut config: Config =
            toml::from_str(ICEORYX2_TOML).map_err(|e| DomainError::Config(e.to_string()))?;
        config.global.prefix = FileName::new(prefix.as_bytes())
            .map_err(|_| DomainError::Prefix(prefix.to_string()))?;
        let root = user_root();
        ensure_private_dir(&root)?;
        // iceoryx2 joins the root path and its subdirectories by string concatenation.
        let root_text = format!("{}/", root.display().to_string().trim_end_matches('/'));
        let root_path =
            iceoryx2::prelude::Path::new(root_text.as_bytes()).map_err(|_| DomainError::Root {
                path: root_text.clone(),
                reason: "not a valid iceoryx2 path".into(),
            })?;
        config.global.set_root_path(&root_path);
        Ok(Self {
            prefix: prefix.to_string(),
            config,
        })
    }

    /// Writes this domain's iceoryx2 config to `path` and makes it the process's global iceoryx2
    /// config (first call per process wins). iceoryx2 falls back to the global config when it
    /// cleans up a dead node whose details it cannot read; without this it would look in the
    /// default domain, and warn.
    pub fn install_global(&self, path: &Path) -> Result<(), DomainError> {
        let text = toml::to_string(&self.config).map_err(|e| DomainError::Config(e.to_string()))?;
        std::fs::write(path, text)
            .map_err(|e| DomainError::Config(format!("{}: {e}", path.display())))?;
        Self::use_global(path)
    }

    /// Makes the config file at `path` (written by [`Domain::install_global`]) the process's
    /// global iceoryx2 config.
    pub fn use_global(path: &Path) -> Result<(), DomainError> {
        let fp = iceoryx2::prelude::FilePath::new(path.display().to_string().as_bytes())
            .map_err(|_| DomainError::Config(format!("{} is not a valid path", path.display())))?;
        Config::setup_global_config_from_file(&fp)
            .map_err(|e| DomainError::Config(format!("{e:?}")))?;
        Ok(())
    }

    /// The domain's iceoryx2 file prefix (passed to service processes so they join this domain).
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// The domain's iceoryx2 config: the embedded settings with this prefix and the user's root.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The directories where iceoryx2 puts this domain's files.
    fn resource_dirs(&self) -> Vec<PathBuf> {
        vec![PathBuf::from("/dev/shm"), self.root()]
    }

    /// Every file or directory of this domain that still exists.
    pub fn leftovers(&self) -> Vec<PathBuf> {
        let mut found = Vec::new();
        for dir in self.resource_dirs() {
            collect_with_prefix(&dir, &self.prefix, &mut found);
        }
        found
    }

    /// Removes every resource of this domain. Only call when no process of the domain runs.
    /// Also removes the empty per-node directories iceoryx2 leaves behind under the root.
    pub fn remove_all(&self) -> usize {
        let leftovers = self.leftovers();
        let nodes = self.root().join("nodes");
        // A node's directory (`nodes/<node id>/`) holds files with our prefix; once they are gone
        // the directory is ours to remove.
        let parents: Vec<PathBuf> = leftovers
            .iter()
            .filter_map(|p| p.parent())
            .filter(|d| d.parent() == Some(nodes.as_path()))
            .map(Path::to_path_buf)
            .collect();
        let n = remove_paths(leftovers);
        for d in parents {
            let _ = std::fs::remove_dir(d);
        }
        self.remove_empty_node_dirs();
        n
    }

    /// iceoryx2 keeps one directory per node under `<root>/nodes/`, named by the node's id, and
    /// does not always remove it when the node goes. An empty one older than a few seconds
    /// belongs to no live node (a node being created fills its directory at once).
    fn remove_empty_node_dirs(&self) {
        let root = PathBuf::from(self.config.global.root_path().to_string());
        let Ok(entries) = std::fs::read_dir(root.join("nodes")) else {
            return;
        };
        for e in entries.flatten() {
            let old = e
                .metadata()
                .and_then(|m| m.modified())
                .ok()
                .and_then(|t| t.elapsed().ok())
                .is_some_and(|age| age.as_secs() >= 5);
            if old && e.file_type().is_ok_and(|t| t.is_dir()) {
                // Fails, harmlessly, when the directory is not empty.
                let _ = std::fs::remove_dir(e.path());
            }
        }
    }

    /// The iceoryx2 root directory of this domain.
    pub fn root(&self) -> PathBuf {
        PathBuf::from(self.config.global.root_path().to_string())
    }

    /// Removes the resources of every skybus domain whose owning launcher is dead (a run that was
    /// killed before it could clean up). Returns how many files were removed.
    pub fn remove_leftovers(&self) -> usize {
        let mut dead = Vec::new();
        for dir in self.resource_dirs() {
            let mut all = Vec::new();
            collect_with_prefix(&dir, PREFIX_HEAD, &mut all);
            for p in all {
                let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
                if let Some(pid) = owner_pid(name) {
                    if pid != std::process::id() && !process_alive(pid) {
                        dead.push(p);
                    }
                }
            }
        }
        let n = remove_paths(dead);
        self.remove_empty_node_dirs();
        n
    }
}

fn owner_pid(name: &str) -> Option<u32> {
    let rest = name.strip_prefix(PREFIX_HEAD)?;
    let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
    if rest[digits.len()..].starts_with('x') {
        digits.parse().ok()
    } else {
        None
    }
}

fn process_alive(pid: u32) -> bool {
    // kill(pid, 0) fails with ESRCH when no such process exists.
    let r = unsafe { libc::kill(pid as libc::pid_t, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH)
}

fn collect_with_prefix(dir: &Path, prefix: &str, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        let name = e.file_name();
        let name = name.to_string_lossy();
        if name.starts_with(prefix) {
            out.push(path);
        } else if e.file_type().map(|t| t.is_dir()).unwrap_or(false) {
            collect_with_prefix(&path, prefix, out);
        }
    }
}

fn remove_paths(paths: Vec<PathBuf>) -> usize {
    let mut n = 0;
    for p in paths {
        let ok = if p.is_dir() {
            std::fs::remove_dir_all(&p).is_ok()
        } else {
            std::fs::remove_file(&p).is_ok()
        };
        n += ok as usize;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn owner_pid_parses_only_skybus_prefixes() {
        assert_eq!(owner_pid("skybus123xabc0_foo.service"), Some(123));
        assert_eq!(owner_pid("skybusxyz"), None);
        assert_eq!(owner_pid("iox2_foo"), None);
    }

    #[test]
    fn each_domain_has_its_own_prefix() {
        let a = Domain::new_for_this_process().unwrap();
        let b = Domain::new_for_this_process().unwrap();
        assert_ne!(a.prefix(), b.prefix());
        assert!(a
            .prefix()
            .starts_with(&format!("skybus{}x", std::process::id())));
    }
}

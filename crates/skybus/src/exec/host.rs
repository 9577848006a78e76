//! What decides whether deadlines can hold on this box, read from `/proc` and `/sys`: the
//! kernel's preemption model, RT throttling, the memory-lock limit and capabilities, isolated
//! CPUs and IRQ affinity, the frequency governor, transparent huge pages, the timer frequency and
//! hypervisor steal — plus a wake-up-latency probe. `skybus doctor` prints them with advice;
//! every `report.json` carries them (`platform.host`), so a report says what it was measured on.

use crate::metrics::{LatencyHistogram, Percentiles};
use serde::{Deserialize, Serialize};
use std::io::Read;

/// The facts, as read.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct HostFacts {
    /// `/proc/sys/kernel/osrelease`.
    pub kernel: String,
    /// The preemption model in effect: "none", "voluntary", "full", "lazy" or "rt" (or
    /// "unknown"), and where it was read.
    pub preemption: String,
    /// Where the preemption model was read (a file, or "not exposed").
    pub preemption_source: String,
    /// The kernel can switch model at boot (`preempt=` on the command line).
    pub preempt_dynamic: bool,
    /// `sched_rt_runtime_us` / `sched_rt_period_us`: real-time tasks may use at most this share
    /// of each period (-1 = no throttling).
    pub rt_runtime_us: i64,
    /// `sched_rt_period_us`, µs.
    pub rt_period_us: i64,
    /// RLIMIT_MEMLOCK of this process, bytes (None = unlimited).
    pub memlock_limit_bytes: Option<u64>,
    /// This process holds CAP_SYS_NICE (may set real-time priorities).
    pub cap_sys_nice: bool,
    /// This process holds CAP_IPC_LOCK (may lock memory beyond RLIMIT_MEMLOCK).
    pub cap_ipc_lock: bool,
    /// `/sys/devices/system/cpu/isolated` and `nohz_full` (empty = none).
    pub isolated_cpus: String,
    /// `/sys/devices/system/cpu/nohz_full` (empty = none).
    pub nohz_full: String,
    /// `/proc/irq/default_smp_affinity` (hex CPU mask).
    pub irq_default_affinity: String,
    /// Each CPU's `scaling_governor`, when the box exposes cpufreq (VMs often do not).
    pub governors: Vec<(usize, String)>,
    /// The bracketed choice of `/sys/kernel/mm/transparent_hugepage/enabled`.
    pub transparent_hugepages: String,
    /// CONFIG_HZ from `/proc/config.gz`, when the kernel exposes its config.
    pub timer_hz: Option<u32>,
    /// CPUs available to this process.
    pub online_cpus: usize,
}

fn read(path: &str) -> Option<String> {
    std::fs::read_to_string(path)
        .ok()
        .map(|s| s.trim().to_string())
}

/// The kernel's build config (`/proc/config.gz`), if exposed.
fn kernel_config() -> Option<String> {
    let bytes = std::fs::read("/proc/config.gz").ok()?;
    let mut text = String::new();
    flate2::read::GzDecoder::new(&bytes[..])
        .read_to_string(&mut text)
        .ok()?;
    Some(text)
}

fn config_value<'a>(config: &'a str, key: &str) -> Option<&'a str> {
    config
        .lines()
        .find_map(|l| l.strip_prefix(key)?.strip_prefix('='))
}

/// The active preemption model and where it was found.
fn preemption(config: Option<&str>) -> (String, String, bool) {
    let version = read("/proc/sys/kernel/version").unwrap_or_default();
    let dynamic = version.contains("PREEMPT_DYNAMIC")
        || config.is_some_and(|c| config_value(c, "CONFIG_PREEMPT_DYNAMIC") == Some("y"));
    if version.contains("PREEMPT_RT") {
        return ("rt".into(), "/proc/sys/kernel/version".into(), dynamic);
    }
    // The debugfs file names the active one in parentheses: "none voluntary (full) lazy".
    if let Some(s) = read("/sys/kernel/debug/sched/preempt") {
        if let Some(m) = s.split_whitespace().find(|w| w.starts_with('(')) {
            return (
                m.trim_matches(|c| c == '(' || c == ')').to_string(),
                "/sys/kernel/debug/sched/preempt".into(),
                dynamic,
            );
        }
    }
    if dynamic {
        if let Some(arg) = read("/proc/cmdline")
            .unwrap_or_default()
            .split_whitespace()
            .find_map(|a| a.strip_prefix("preempt=").map(str::to_string))
        {
            return (arg, "/proc/cmdline preempt=".into(), dynamic);
        }
    }
    if let Some(c) = config {
        for (key, name) in [
            ("CONFIG_PREEMPT_RT", "rt"),
            ("CONFIG_PREEMPT_NONE", "none"),
            ("CONFIG_PREEMPT_VOLUNTARY", "voluntary"),
            ("CONFIG_PREEMPT_LAZY", "lazy"),
            ("CONFIG_PREEMPT", "full"),
        ] {
            if config_value(c, key) == Some("y") {
                return (name.into(), format!("/proc/config.gz {key}=y"), dynamic);
            }
        }
    }
    ("unknown".into(), "not exposed".into(), dynamic)
}

impl HostFacts {
    /// Reads every fact from `/proc`, `/sys` and this process's limits (no wake-up probe).
    pub fn probe() -> Self {
        let config = kernel_config();
        let (preemption, preemption_source, preempt_dynamic) = preemption(config.as_deref());
        let online = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1);
        let governors = (0..online)
            .filter_map(|c| {
                read(&format!(
                    "/sys/devices/system/cpu/cpu{c}/cpufreq/scaling_governor"
                ))
                .map(|g| (c, g))
            })
            .collect();
        let thp = read("/sys/kernel/mm/transparent_hugepage/enabled").unwrap_or_default();
        let thp = thp
            .split_whitespace()
            .find(|w| w.starts_with('['))
            .map(|w| w.trim_matches(|c| c == '[' || c == ']').to_string())
            .unwrap_or(thp);
        Self {
            kernel: read("/proc/sys/kernel/osrelease").unwrap_or_default(),
            preemption,
            preemption_source,
            preempt_dynamic,
            rt_runtime_us: read("/proc/sys/kernel/sched_rt_runtime_us")
                .and_then(|s| s.parse().ok())
                .unwrap_or(0),
            rt_period_us: read("/proc/sys/kernel/sched_rt_period_us")
                .and_then(|s| s.parse().ok())
                .unwrap_or(0),
            memlock_limit_bytes: super::rt::memlock_limit(),
            cap_sys_nice: super::rt::has_capability(23),
            cap_ipc_lock: super::rt::has_capability(14),
            isolated_cpus: read("/sys/devices/system/cpu/isolated").unwrap_or_default(),
            nohz_full: read("/sys/devices/system/cpu/nohz_full").unwrap_or_default(),
            irq_default_affinity: read("/proc/irq/default_smp_affinity").unwrap_or_default(),
            governors,
            transparent_hugepages: thp,
            timer_hz: config
                .as_deref()
                .and_then(|c| config_value(c, "CONFIG_HZ"))
                .and_then(|v| v.parse().ok()),
            online_cpus: online,
        }
    }

    /// Each fact with its verdict and what to change: (check, value, ok, advice).
    pub fn advice(&self) -> Vec<(String, String, bool, String)> {
        let mut v = Vec::new();
        self.kernel_advice(&mut v);
        self.privilege_advice(&mut v);
        self.cpu_advice(&mut v);
        self.memory_and_timer_advice(&mut v);
        v
    }

    /// Preemption and real-time throttling.
    fn kernel_advice(&self, v: &mut Vec<(String, String, bool, String)>) {
        let preempt_ok = matches!(self.preemption.as_str(), "full" | "rt" | "lazy");
        v.push((
            "preemption".into(),
            format!("{} ({}{})", self.preemption, self.preemption_source, if self.preempt_dynamic { ", PREEMPT_DYNAMIC" } else { "" }),
            preempt_ok,
            if preempt_ok {
                "a preemptible kernel: a woken real-time task preempts kernel code".into()
            } else if self.preempt_dynamic {
                "boot with preempt=full (this kernel can switch at boot), or use a PREEMPT_RT kernel: a non-preemptible kernel delays wake-ups by whatever kernel code is running".into()
            } else {
                "use a kernel built with CONFIG_PREEMPT or PREEMPT_RT".into()
            },
        ));
        let throttled = self.rt_runtime_us >= 0 && self.rt_runtime_us < self.rt_period_us;
        v.push((
            "rt throttling".into(),
            format!("{} of {} µs", self.rt_runtime_us, self.rt_period_us),
            true,
            if throttled {
                format!("real-time tasks get at most {:.0} % of each period; fine while utilisation stays below it (`check` shows it), sysctl kernel.sched_rt_runtime_us=-1 removes the cap", 100.0 * self.rt_runtime_us as f64 / self.rt_period_us.max(1) as f64)
            } else {
                "no cap on real-time tasks".into()
            },
        ));
    }

    /// Memory locking and CAP_SYS_NICE.
    fn privilege_advice(&self, v: &mut Vec<(String, String, bool, String)>) {
        let memlock_ok = self.memlock_limit_bytes.is_none() || self.cap_ipc_lock;
        v.push((
            "memory lock".into(),
            match self.memlock_limit_bytes {
                None => "RLIMIT_MEMLOCK unlimited".into(),
                Some(b) => format!("RLIMIT_MEMLOCK {} KiB{}", b / 1024, if self.cap_ipc_lock { ", CAP_IPC_LOCK" } else { "" }),
            },
            memlock_ok,
            if memlock_ok {
                "services can lock all their memory (no page faults on the hot path)".into()
            } else {
                "raise it (LimitMEMLOCK=infinity in a unit, `ulimit -l unlimited`, or /etc/security/limits.conf): services lock only what fits".into()
            },
        ));
        v.push((
            "CAP_SYS_NICE".into(),
            self.cap_sys_nice.to_string(),
            self.cap_sys_nice,
            if self.cap_sys_nice {
                "SCHED_FIFO and core affinity are available".into()
            } else {
                "run as root or grant CAP_SYS_NICE (AmbientCapabilities=CAP_SYS_NICE in a unit): without it tasks run at normal priority and the report says realtime: false".into()
            },
        ));
    }

    /// Isolated CPUs, interrupts and the frequency governor.
    fn cpu_advice(&self, v: &mut Vec<(String, String, bool, String)>) {
        let isolated = !self.isolated_cpus.is_empty();
        v.push((
            "isolated CPUs".into(),
            if isolated { self.isolated_cpus.clone() } else { "none".into() },
            true,
            if isolated {
                format!("put the deployment's cores here; nohz_full {}", if self.nohz_full.is_empty() { "none" } else { &self.nohz_full })
            } else {
                "optional: isolcpus=/nohz_full= on the kernel command line keep other work off the deployment's cores".into()
            },
        ));
        v.push((
            "IRQ affinity".into(),
            format!("default mask {}", self.irq_default_affinity),
            true,
            "optional: steer interrupts off the deployment's cores (/proc/irq/*/smp_affinity)"
                .into(),
        ));
        let gov_ok = self.governors.iter().all(|(_, g)| g == "performance");
        v.push((
            "frequency governor".into(),
            if self.governors.is_empty() {
                "not exposed (no cpufreq)".into()
            } else {
                let mut gs: Vec<&str> = self.governors.iter().map(|(_, g)| g.as_str()).collect();
                gs.dedup();
                gs.join(",")
            },
            gov_ok,
            if gov_ok {
                "no frequency ramp on wake-up".into()
            } else {
                "set the governor to performance (cpupower frequency-set -g performance)".into()
            },
        ));
    }

    /// Transparent huge pages and the timer frequency.
    fn memory_and_timer_advice(&self, v: &mut Vec<(String, String, bool, String)>) {
        let thp_ok = self.transparent_hugepages != "always";
        v.push((
            "transparent huge pages".into(),
            self.transparent_hugepages.clone(),
            thp_ok,
            if thp_ok {
                "no compaction stalls from khugepaged on the services' memory".into()
            } else {
                "set it to madvise or never (/sys/kernel/mm/transparent_hugepage/enabled): compaction can stall a release".into()
            },
        ));
        v.push((
            "timer frequency".into(),
            self.timer_hz.map(|h| format!("{h} Hz")).unwrap_or_else(|| "not exposed".into()),
            true,
            "high-resolution timers wake tasks independently of HZ; HZ matters for the kernel's own tick work".into(),
        ));
    }
}

/// Hypervisor steal per CPU over `ms` milliseconds, as a share of the time (0…1).
pub fn steal_share(ms: u64) -> Vec<(usize, f64)> {
    let ticks = || -> Vec<(usize, u64)> {
        std::fs::read_to_string("/proc/stat")
            .unwrap_or_default()
            .lines()
            .filter_map(|l| {
                let mut f = l.split_whitespace();
                let cpu = f.next()?.strip_prefix("cpu")?.parse().ok()?;
                Some((cpu, f.nth(7)?.parse().ok()?))
            })
            .collect()
    };
    let a = ticks();
    std::thread::sleep(std::time::Duration::from_millis(ms));
    let b = ticks();
    // SAFETY: sysconf is always safe to call.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    a.iter()
        .zip(&b)
        .map(|((c, x), (_, y))| {
            (
                *c,
                (y.saturating_sub(*x)) as f64 / hz / (ms as f64 / 1000.0),
            )
        })
        .collect()
}

/// Wake-up latency of a 1 kHz absolute-time sleep on each CPU for `secs`, at SCHED_FIFO 90 when
/// permitted: per CPU, whether it ran real-time and the lateness percentiles, µs.
pub fn wakeup_probe(cpus: &[usize], secs: f64) -> Vec<(usize, bool, Percentiles)> {
    let handles: Vec<_> = cpus
        .iter()
        .map(|&cpu| {
            std::thread::spawn(move || {
                let pinned = super::rt::pin_to_core(cpu);
                let fifo = super::rt::set_fifo(90).is_ok();
                let mut h = LatencyHistogram::new();
                let period = 1_000_000u64;
                let n = (secs * 1000.0) as u64;
                let start = crate::time::monotonic_ns() + period;
                for k in 0..n {
                    let due = start + k * period;
                    crate::time::sleep_until(due);
                    h.record(crate::time::monotonic_ns().saturating_sub(due));
                }
                super::rt::set_normal();
                (cpu, fifo && pinned, h.summary_us())
            })
        })
        .collect();
    handles.into_iter().filter_map(|h| h.join().ok()).collect()
}

/// What the deadline policy and per-service limits need, each as (check, value, ok, advice):
/// SCHED_DEADLINE (probed on a short-lived thread), writable cpusets, and whether runtime is
/// charged at a high-resolution timer (`HRTICK_DL`). The memory and pids controllers are
/// `launch::limits::controller_checks`'.
pub fn partitioning_checks() -> Vec<(String, String, bool, String)> {
    let mut v = Vec::new();
    let probe = super::deadline::probe();
    v.push((
        "sched_deadline".into(),
        match &probe {
            Ok(()) => "a 100 µs / 10 ms reservation was admitted".into(),
            Err(e) => format!("refused: {e}"),
        },
        probe.is_ok(),
        if probe.is_ok() {
            "policy = \"deadline\" can reserve budgets".into()
        } else {
            "needs root or CAP_SYS_NICE; without it policy = \"deadline\" runs the tasks at SCHED_FIFO".into()
        },
    ));
    let cpusets = super::cpuset::support();
    v.push((
        "cpusets".into(),
        format!("{cpusets:?}"),
        cpusets == super::cpuset::CpusetSupport::V1,
        match cpusets {
            super::cpuset::CpusetSupport::V1 => "per-core partitions for the deadline policy can be made".into(),
            super::cpuset::CpusetSupport::V2Only => "only cgroup v2: per-core partitions are not supported yet (the deadline policy falls back to SCHED_FIFO)".into(),
            super::cpuset::CpusetSupport::None => "no writable cpuset hierarchy (needs root and cgroup v1 cpuset)".into(),
        },
    ));
    let hrtick = super::deadline::hrtick_dl();
    v.push((
        "HRTICK_DL".into(),
        match hrtick {
            Some(true) => "on".into(),
            Some(false) => "off".into(),
            None => "unknown (/sys/kernel/debug/sched/features not readable)".into(),
        },
        hrtick == Some(true),
        match hrtick {
            Some(true) => "a reservation's runtime is enforced at a high-resolution timer".into(),
            Some(false) => "runtime is charged at the tick: a runaway gets up to one tick past its budget; echo HRTICK_DL > /sys/kernel/debug/sched/features".into(),
            None => "mount debugfs (mount -t debugfs none /sys/kernel/debug) to read it; without HRTICK_DL a runaway gets up to one tick past its budget".into(),
        },
    ));
    v
}

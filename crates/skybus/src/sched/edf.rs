//! Partitioned EDF, as SCHED_DEADLINE runs it: each core's reservations (runtime C = the WCET
//! budget, relative deadline D ≤ period T) are schedulable exactly when the processor-demand
//! criterion holds (Baruah, Rosier & Howell 1990):
//!
//! h(t) = Σᵢ max(0, ⌊(t − Dᵢ)/Tᵢ⌋ + 1)·Cᵢ ≤ t   for every absolute deadline t ≤ L,
//!
//! with U = Σ Cᵢ/Tᵢ < 1 and L = max(D_max, Σ (Tᵢ − Dᵢ)·Uᵢ / (1 − U)) (the bound of Zhang & Burns
//! 2009 §3; for D = T the test reduces to U ≤ 1). The kernel admits a reservation by
//! bandwidth alone, against [`KernelLimit`]; `check` asks both.

use serde::Serialize;

/// One reservation as the test sees it. Times in nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Reservation {
    /// Runtime C (the WCET budget).
    pub runtime_ns: u64,
    /// Relative deadline D (0 < C ≤ D ≤ T).
    pub deadline_ns: u64,
    /// Period T.
    pub period_ns: u64,
}

/// Why a core's reservations are not schedulable.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum EdfFailure {
    /// Σ C/T exceeds what the kernel admits on one core.
    Bandwidth {
        /// Σ C/T.
        utilisation: f64,
        /// The kernel's limit per core.
        limit: f64,
    },
    /// The demand of the jobs with deadlines up to `at_ns` exceeds `at_ns`.
    Demand {
        /// The absolute deadline (from a synchronous release) where demand first exceeds time.
        at_ns: u64,
        /// h(at).
        demand_ns: u64,
    },
}

impl std::fmt::Display for EdfFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EdfFailure::Bandwidth { utilisation, limit } => write!(
                f,
                "reserved bandwidth {utilisation:.4} exceeds the kernel's {limit:.4} per core"
            ),
            EdfFailure::Demand { at_ns, demand_ns } => write!(
                f,
                "the jobs due by {:.1} µs need {:.1} µs of it (processor-demand test)",
                *at_ns as f64 / 1000.0,
                *demand_ns as f64 / 1000.0
            ),
        }
    }
}

/// What the kernel lets SCHED_DEADLINE reserve on one core of a root domain.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct KernelLimit {
    /// `sched_rt_runtime_us / sched_rt_period_us` (1.0 when the runtime is -1, unlimited).
    pub rt_share: f64,
    /// The fair server's reservation per core (kernels ≥ 6.12 reserve it for SCHED_OTHER out
    /// of the same bandwidth; 0 before).
    pub fair_server_share: f64,
}

impl KernelLimit {
    /// Bandwidth left for reservations on one core.
    pub fn per_core(&self) -> f64 {
        (self.rt_share - self.fair_server_share).max(0.0)
    }

    /// This kernel's limit, read from `/proc/sys/kernel` and, where debugfs is mounted, the
    /// fair server's own parameters (else its default of 50 ms per second on ≥ 6.12).
    pub fn of_this_kernel() -> Self {
        let read =
            |p: &str| -> Option<i64> { std::fs::read_to_string(p).ok()?.trim().parse().ok() };
        let rt_share = match (
            read("/proc/sys/kernel/sched_rt_runtime_us"),
            read("/proc/sys/kernel/sched_rt_period_us"),
        ) {
            (Some(r), _) if r < 0 => 1.0,
            (Some(r), Some(p)) if p > 0 => r as f64 / p as f64,
            _ => 0.95,
        };
        let debugfs = (
            read("/sys/kernel/debug/sched/fair_server/cpu0/runtime"),
            read("/sys/kernel/debug/sched/fair_server/cpu0/period"),
        );
        let fair_server_share = match debugfs {
            (Some(r), Some(p)) if p > 0 => r as f64 / p as f64,
            _ if kernel_at_least(6, 12) => 0.05,
            _ => 0.0,
        };
        Self {
            rt_share,
            fair_server_share,
        }
    }
}

/// The running kernel's release is at least `major.minor`.
pub fn kernel_at_least(major: u32, minor: u32) -> bool {
    let Ok(r) = std::fs::read_to_string("/proc/sys/kernel/osrelease") else {
        return false;
    };
    let mut parts = r.trim().split(|c: char| !c.is_ascii_digit());
    let maj: u32 = parts.next().and_then(|p| p.parse().ok()).unwrap_or(0);
    let min: u32 = parts.next().and_then(|p| p.parse().ok()).unwrap_or(0);
    (maj, min) >= (major, minor)
}

/// Σ C/T.
pub fn utilisation(set: &[Reservation]) -> f64 {
    set.iter()
        .map(|r| r.runtime_ns as f64 / r.period_ns as f64)
        .sum()
}

/// h(t): the execution demanded by jobs released at 0 or later with deadlines at or before t.
pub fn demand(set: &[Reservation], t: u64) -> u64 {
    set.iter()
        .filter(|r| t >= r.deadline_ns)
        .map(|r| ((t - r.deadline_ns) / r.period_ns + 1) * r.runtime_ns)
        .sum()
}

/// Checks one core's reservations: the kernel's bandwidth limit first, then the exact
/// processor-demand test over every absolute deadline up to the bound L.
pub fn check_core(set: &[Reservation], limit: f64) -> Result<(), EdfFailure> {
    let u = utilisation(set);
    if u > limit {
        return Err(EdfFailure::Bandwidth {
            utilisation: u,
            limit,
        });
    }
    if set.iter().all(|r| r.deadline_ns == r.period_ns) || set.is_empty() {
        // D = T: U ≤ 1 is exact, and the kernel's limit is below 1.
        return Ok(());
    }
    let d_max = set.iter().map(|r| r.deadline_ns).max().unwrap_or(0) as f64;
    let spread: f64 = set
        .iter()
        .map(|r| (r.period_ns - r.deadline_ns) as f64 * r.runtime_ns as f64 / r.period_ns as f64)
        .sum();
    let l = if u < 1.0 {
        d_max.max(spread / (1.0 - u))
    } else {
        // U = 1 exactly: the hyperperiod bounds the test.
        super::hyperperiod(set.iter().map(|r| r.period_ns)).unwrap_or(u64::MAX) as f64
    };
    let l = l.min(u64::MAX as f64) as u64;
    // Every absolute deadline k·T + D ≤ L, in increasing order, each checked once.
    let mut points: Vec<u64> = Vec::new();
    for r in set {
        let mut t = r.deadline_ns;
        while t <= l {
            points.push(t);
            t = match t.checked_add(r.period_ns) {
                Some(n) => n,
                None => break,
            };
            if points.len() > 10_000_000 {
                break;
            }
        }
    }
    points.sort_unstable();
    points.dedup();
    for t in points {
        let h = demand(set, t);
        if h > t {
            return Err(EdfFailure::Demand {
                at_ns: t,
                demand_ns: h,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(c: u64, d: u64, t: u64) -> Reservation {
        Reservation {
            runtime_ns: c,
            deadline_ns: d,
            period_ns: t,
        }
    }

    #[test]
    fn implicit_deadlines_need_only_the_bandwidth() {
        assert!(check_core(&[r(45, 100, 100), r(44, 100, 100)], 0.9).is_ok());
        assert!(matches!(
            check_core(&[r(46, 100, 100), r(45, 100, 100)], 0.9),
            Err(EdfFailure::Bandwidth { .. })
        ));
    }

    #[test]
    fn constrained_deadlines_are_tested_by_demand() {
        // U = 0.6, but both jobs due by 3 need 4: the demand test refuses what the bandwidth
        // admits.
        let set = [r(2, 3, 10), r(2, 3, 5)];
        assert!(utilisation(&set) <= 0.9);
        assert_eq!(
            check_core(&set, 0.9),
            Err(EdfFailure::Demand {
                at_ns: 3,
                demand_ns: 4
            })
        );
        // Deadlines apart: the same work fits.
        assert!(check_core(&[r(2, 3, 10), r(2, 5, 5)], 0.9).is_ok());
    }

    #[test]
    fn demand_counts_every_job_due() {
        let set = [r(1, 2, 4)];
        assert_eq!(demand(&set, 1), 0);
        assert_eq!(demand(&set, 2), 1);
        assert_eq!(demand(&set, 5), 1);
        assert_eq!(demand(&set, 6), 2);
    }
}

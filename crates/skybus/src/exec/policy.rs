//! The scheduling policy of a deployment's periodic task threads.

/// How a task thread is scheduled (the deployment's `[exec] policy`, or a service's own).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Policy {
    /// Rate-monotonic SCHED_FIFO priorities, analysed by response-time analysis.
    #[default]
    Fifo,
    /// SCHED_DEADLINE reservations, partitioned per core and analysed by the processor-demand
    /// test of EDF; a task that runs past its budget is throttled by the kernel until its next
    /// period, so it cannot take another task's time.
    Deadline,
}

impl std::fmt::Display for Policy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Policy::Fifo => "fifo",
            Policy::Deadline => "deadline",
        })
    }
}

pub mod tasks;

use cu29::curuntime::LoopRateLimiter;
use cu29::prelude::*;
use std::time::{Duration, Instant};

#[copper_runtime(config = "copperconfig.ron")]
struct BenchApp {}

fn main() -> CuResult<()> {
    let secs: u64 = std::env::var("BENCH_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10);

    // builder() defaults to NoopLogger/NoopSectionStorage: no unified log file, no helpers.
    // (For a real log: .with_log_path("logs/bench.copper", Some(100 * 1024 * 1024))?)
    let app = BenchApp::builder().build()?;
    let clock = app.clock();

    // Option A: fixed-duration manual loop at 1 kHz (absolute-deadline limiter).
    let mut running = app.start()?;
    let mut limiter = LoopRateLimiter::from_rate_target_hz(1000, &clock)?;
    let end = Instant::now() + Duration::from_secs(secs);
    while Instant::now() < end {
        running.run_one_iteration()?;
        limiter.limit(&clock);
    }
    let _stopped = running.stop()?; // calls each task's stop() -> sink prints stats
    Ok(())
}

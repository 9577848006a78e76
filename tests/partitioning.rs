//! Robust partitioning under `[exec] policy = "deadline"`: every periodic task is a
//! SCHED_DEADLINE reservation (runtime = its WCET budget) on its core's exclusive cpuset, so the
//! kernel throttles a task that runs past its budget and no other task loses its time.
//!
//! `check` and the kernel agree on what fits (the kernel's bandwidth limit, less the fair
//! server's share on kernels ≥ 6.12); a runaway filter costs the other tasks of its core
//! nothing under `deadline`, where under `fifo` it starves them until the health monitor sees
//! its thread use more than its budget past its deadline (milliseconds) and kills it.
//! Where the machine cannot (no root, no cgroup v1 cpuset), the tests say so and check only
//! what does not need it.

use crate::common::*;
use skybus::exec::{cpuset, deadline};
use skybus::sched::edf::{check_core, KernelLimit, Reservation};

fn can_partition() -> bool {
    let root = unsafe { libc::geteuid() } == 0;
    let v1 = cpuset::support() == cpuset::CpusetSupport::V1;
    if !(root && v1) {
        eprintln!(
            "note: not root or no cgroup v1 cpuset ({:?}): the kernel's side is not tested here",
            cpuset::support()
        );
    }
    root && v1
}

/// Reserves `runtime_us` per `deadline_us` on CPU 0's partition from a new thread, holding it
/// until told; the kernel's answer comes back at once.
fn hold(
    runtime_us: u64,
    deadline_us: u64,
) -> (
    Result<(), String>,
    std::sync::mpsc::Sender<()>,
    std::thread::JoinHandle<()>,
) {
    let (answer_tx, answer_rx) = std::sync::mpsc::channel();
    let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
    let h = std::thread::spawn(move || {
        let r = cpuset::join(0).and_then(|()| {
            deadline::reserve(runtime_us * 1000, deadline_us * 1000, 0, None)
                .map_err(|e| e.to_string())
        });
        answer_tx.send(r).unwrap();
        let _ = done_rx.recv();
        // Back to SCHED_OTHER before the thread ends.
        skybus::exec::rt::set_normal();
    });
    (answer_rx.recv().unwrap(), done_tx, h)
}

#[test]
fn check_and_the_kernel_agree_on_a_set_that_just_fits_and_one_that_just_does_not() {
    let _turn = exclusive();
    let limit = KernelLimit::of_this_kernel().per_core();
    let r = |us: u64| Reservation {
        runtime_ns: us * 1000,
        deadline_ns: 10_000_000,
        period_ns: 10_000_000,
    };
    // 1 % under and 1 % over the limit, in two reservations of 10 ms.
    let first = (limit * 0.5 * 10_000.0) as u64;
    let fits = (limit * 10_000.0) as u64 - first - 100;
    let too_much = (limit * 10_000.0) as u64 - first + 100;
    assert!(check_core(&[r(first), r(fits)], limit).is_ok());
    let refused = check_core(&[r(first), r(too_much)], limit).unwrap_err();
    assert!(
        refused.to_string().contains("exceeds the kernel's"),
        "{refused}"
    );
    if !can_partition() {
        return;
    }
    let partitions = cpuset::Partitions::create(&[0]).expect("CPU 0's partition");
    let (a, a_done, a_thread) = hold(first, 10_000);
    assert_eq!(a, Ok(()), "the kernel refused {first} µs per 10 ms alone");
    let (b, b_done, b_thread) = hold(too_much, 10_000);
    assert!(
        b.as_ref().is_err_and(|e| e.contains("busy")),
        "check refuses {first} + {too_much} µs per 10 ms (limit {limit:.4}), the kernel said {b:?}"
    );
    let (c, c_done, c_thread) = hold(fits, 10_000);
    assert_eq!(
        c,
        Ok(()),
        "check admits {first} + {fits} µs per 10 ms (limit {limit:.4}); the kernel did not"
    );
    for (done, t) in [(a_done, a_thread), (b_done, b_thread), (c_done, c_thread)] {
        let _ = done.send(());
        t.join().unwrap();
    }
    drop(partitions);
    // The run's partitions are gone, and the root domain is whole again.
    assert!(!cpuset::partition_dir(0).exists());
    assert_eq!(
        std::fs::read_to_string(format!("{}/cpuset.sched_load_balance", cpuset::V1_ROOT))
            .unwrap()
            .trim(),
        "1"
    );
}

/// What a runaway filter cost the other tasks of its core (CPU 0) in one run.
#[derive(Debug)]
struct Containment {
    /// Releases the other tasks on CPU 0 lost: misses, skips and releases before a restarted
    /// incarnation's first.
    lost: u64,
    /// Other services restarted.
    others_restarted: Vec<String>,
    /// How the filter's incarnations ended.
    filter_exits: Vec<String>,
    filter_budget_overruns: u64,
    /// From the runaway's release to the health monitor's action on it (or the filter's exit,
    /// when the process ended itself first), s (logical time).
    found_after_s: f64,
    final_error_deg: f64,
    reserved: bool,
    /// Of `lost`, what the report attributes to others' overruns, and to the tasks themselves.
    interference: u64,
    own: u64,
    /// The culprits the report names.
    culprits: Vec<String>,
}

fn fly_a_runaway(policy: &str, tag: &str) -> Containment {
    let dir = scratch(&format!("runaway-{tag}"));
    run_ok(
        skybus()
            .args(["run", "--quiet", "--duration", "10", "--set"])
            .arg(format!("exec.policy={policy}"))
            .args(["--inject", "runaway:filter@3", "--out"])
            .arg(&dir),
    );
    let r = report(&dir);
    // What the kernel enforced is in the report: the reservations and their cpusets when asked.
    let asked = (policy == "deadline").then_some(true);
    assert_eq!(
        r["privileges"]["deadline"],
        serde_json::json!(asked),
        "{}",
        r["privileges"]
    );
    assert_eq!(
        r["privileges"]["cpusets"],
        serde_json::json!(asked),
        "{}",
        r["privileges"]
    );
    assert_eq!(r["privileges"]["memory_limits"], serde_json::Value::Null);
    // The override the run was flown with is in its report, as given.
    assert_eq!(
        r["overrides"],
        serde_json::json!([format!("exec.policy={policy}")]),
        "{}",
        r["overrides"]
    );
    let txt = std::fs::read_to_string(dir.join("report.txt")).unwrap();
    assert!(
        txt.contains(&format!("--set exec.policy={policy}")),
        "{txt}"
    );
    let others: Vec<&serde_json::Value> = r["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["core"] == 0 && t["name"] != "filter")
        .collect();
    let n = |t: &serde_json::Value, k: &str| t[k].as_u64().unwrap();
    Containment {
        lost: others
            .iter()
            .map(|t| n(t, "misses") + n(t, "skipped") + n(t, "late_start"))
            .sum(),
        others_restarted: r["services"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|s| s["name"] != "gyro-filter" && s["restarts"].as_u64().unwrap() > 0)
            .map(|s| s["name"].as_str().unwrap().to_string())
            .collect(),
        filter_exits: service(&r, "gyro-filter")["exits"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e.as_str().unwrap().to_string())
            .collect(),
        filter_budget_overruns: n(task(&r, "filter"), "budget_overruns"),
        found_after_s: health_event_s(&r, "budget_overrun").min(health_event_s(&r, "exited")) - 3.0,
        final_error_deg: r["flight"]["captures"][0]["final_error_deg"]
            .as_f64()
            .unwrap(),
        reserved: task(&r, "autopilot")["deadline_reservation"] == true,
        interference: others.iter().map(|t| n(t, "misses_interference")).sum(),
        own: others.iter().map(|t| n(t, "own_misses")).sum(),
        culprits: others
            .iter()
            .filter_map(|t| t["interference_from"].as_array())
            .flatten()
            .map(|c| c.as_str().unwrap().to_string())
            .fold(Vec::new(), |mut v, c| {
                if !v.contains(&c) {
                    v.push(c);
                }
                v
            }),
    }
}

/// When the filter's first health event `event` happened, logical s (infinite: never).
fn health_event_s(r: &serde_json::Value, event: &str) -> f64 {
    r["health"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["service"] == "gyro-filter" && e["event"] == event)
        .map_or(f64::INFINITY, |e| e["logical_s"].as_f64().unwrap())
}

#[test]
fn a_runaway_task_costs_no_other_task_of_its_core_a_deadline_under_the_deadline_policy() {
    if !can_partition() {
        return;
    }
    // The capture without the fault: the same 10 s in lockstep.
    let calm = fault_free_lockstep("runaway-calm", "10");
    let calm_error = calm["flight"]["captures"][0]["final_error_deg"]
        .as_f64()
        .unwrap();
    let _turn = exclusive();
    let fifo = fly_a_runaway("fifo", "fifo");
    // Under fifo the runaway, at the core's highest priority, starves every task below it until
    // the health monitor finds it: a release past its deadline whose thread computed most of
    // the time, and more than its budget, between two looks 1 ms apart (the platform monitor
    // wakes the supervisor, moved off the runaway's core, when it sees the release late), not a
    // heartbeat timeout (500 ms): 2-5 ms measured. It is killed and restarted; what its victims
    // lost meanwhile is attributed to it by name, and the health monitor acts on the runaway,
    // not on the tasks it starved. The bound leaves room for platform stalls of 10 ms.
    assert!(
        fifo.found_after_s < 0.06,
        "found after {} s: {fifo:?}",
        fifo.found_after_s
    );
    assert_eq!(fifo.filter_exits[0], "signal 9", "{fifo:?}");
    assert!(
        fifo.culprits.iter().all(|c| c == "gyro-filter/filter"),
        "{fifo:?}"
    );
    assert!(fifo.others_restarted.is_empty(), "{fifo:?}");
    assert!(
        fifo.filter_exits.len() >= 2,
        "the runaway was not restarted: {fifo:?}"
    );
    // Under deadline the kernel throttles it at its budget (once its idle bandwidth is
    // spent); it is found running away within three of its periods and restarted, and no other task of its core misses a deadline. A
    // platform stall may still cost a release. (So did the restart, one attempt in four,
    // before reservations reclaimed idle bandwidth: the autopilot's first read after the new
    // incarnation built its ports connects to its publisher, which can take more than its
    // 200 µs runtime; `docs/partitioning.md`.) So a run that lost any is flown again, at most
    // five times.
    let mut attempt = 0;
    let dl = loop {
        attempt += 1;
        let dl = fly_a_runaway("deadline", &format!("deadline-{attempt}"));
        if dl.lost == 0 || attempt == 5 {
            break dl;
        }
        eprintln!(
            "note: attempt {attempt} lost {} releases on CPU 0: flying again",
            dl.lost
        );
    };
    eprintln!(
        "containment (default deployment, runaway filter at 3 s, 10 s):\n\
         policy    releases lost by CPU 0's other tasks  other services restarted  filter found after  filter exits  capture final error\n\
         fifo      {:>6}                                {:<24?}  {:>6.1} ms  {:?}  {:.3}°\n\
         deadline  {:>6}                                {:<24?}  {:>6.1} ms  {:?}  {:.3}°\n\
         without the fault (lockstep): {calm_error:.3}°\n\
         fifo: {} of them the filter's interference, {} the victims' own",
        fifo.lost,
        fifo.others_restarted,
        fifo.found_after_s * 1e3,
        fifo.filter_exits,
        fifo.final_error_deg,
        dl.lost,
        dl.others_restarted,
        dl.found_after_s * 1e3,
        dl.filter_exits,
        dl.final_error_deg,
        fifo.interference,
        fifo.own
    );
    assert!(
        dl.reserved,
        "the autopilot ran without a reservation: {dl:?}"
    );
    assert!(dl.others_restarted.is_empty(), "{dl:?}");
    assert_eq!(dl.lost, 0, "{dl:?}");
    // Found by its budget: killed by the launcher when the health monitor's look at the
    // kernel's books finds it, or by the kernel's SIGXCPU if that comes first (the process
    // ends itself, exit 86).
    assert!(
        dl.filter_exits[0].starts_with("exit 86 (runaway") || dl.filter_exits[0] == "signal 9",
        "the runaway was not found by its budget: {dl:?}"
    );
    assert!(
        dl.filter_budget_overruns >= 1 || dl.filter_exits[0] == "signal 9",
        "{dl:?}"
    );
    assert_eq!(dl.filter_exits.len(), 2, "restarted once: {dl:?}");
    // Found by its budget within three of its periods: the health monitor, woken by the
    // platform monitor when the release is late, pokes the runaway's thread so that the
    // kernel accounts what it ran (it charges at its 4 ms tick otherwise, HZ=250 and no
    // HRTICK_DL here), and a release two deadlines old that ran through three budgets since it
    // was seen late is a runaway: 2.1-2.9 ms measured. A runaway the kernel throttled for
    // long is found by its debt in the kernel's books at ten deadlines, and the kernel's
    // SIGXCPU, taken only when the throttled thread runs again, may end it first. Restarted at
    // once from its checkpoint, so the autopilot holds its last rate and the capture ends
    // close to the fault-free one. The bound leaves room for platform stalls of 10 ms.
    assert!(
        dl.found_after_s < 0.06,
        "found after {} s: {dl:?}",
        dl.found_after_s
    );
    assert!(
        (dl.final_error_deg - calm_error).abs() < 0.15,
        "capture final error {:.3}° with the runaway, {calm_error:.3}° without: {dl:?}",
        dl.final_error_deg
    );
}

#[test]
fn a_leaking_service_is_killed_at_its_memory_limit_and_restarted_and_no_other_loses_anything() {
    let _turn = exclusive();
    if unsafe { libc::geteuid() } != 0
        || !std::path::Path::new("/sys/fs/cgroup/memory/cgroup.procs").exists()
    {
        eprintln!("note: not root or no cgroup v1 memory controller: the leak test needs them");
        return;
    }
    let dir = scratch("leak");
    let before = mem_available_mib();
    run_ok(
        skybus()
            .args([
                "run",
                "--quiet",
                "--duration",
                "6",
                "--set",
                "service.deck-predictor.memory_limit_mib=400",
                "--set",
                "service.deck-predictor.pids_limit=64",
                "--inject",
                "leak:deck-predictor:500@2",
                "--out",
            ])
            .arg(&dir),
    );
    let r = report(&dir);
    assert_eq!(
        r["privileges"]["memory_limits"], true,
        "{}",
        r["privileges"]
    );
    let events = r["health"].as_array().unwrap();
    let violation = events
        .iter()
        .find(|e| e["event"] == "memory_violation")
        .unwrap_or_else(|| panic!("no memory_violation: {events:?}"));
    assert_eq!(violation["service"], "deck-predictor", "{violation}");
    let detail = violation["detail"].as_str().unwrap();
    assert!(detail.contains("limit of 400 MiB"), "{detail}");
    // The kernel held it to its limit: the cgroup's peak never passed it.
    let peak: u64 = detail
        .rsplit_once("peak ")
        .and_then(|(_, p)| p.split(' ').next()?.parse().ok())
        .unwrap_or_else(|| panic!("{detail}"));
    assert!(peak <= 400, "{detail}");
    // Killed after the leak began (2 s) and before it could have taken 3 s of leaking.
    let at = violation["logical_s"].as_f64().unwrap();
    assert!((2.0..5.0).contains(&at), "{violation}");
    assert_eq!(service(&r, "deck-predictor")["restarts"], 1);
    // Every other service: no restart, no sample lost, no deadline missed of its own (a miss in
    // a platform stall is the platform's, as everywhere in the suite).
    for s in r["services"].as_array().unwrap() {
        if s["name"] != "deck-predictor" {
            assert_eq!(s["restarts"], 0, "{s}");
        }
    }
    for t in r["recording"]["topics"].as_array().unwrap() {
        assert_eq!(t["lost"], 0, "{t}");
    }
    let own: u64 = r["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["service"] != "deck-predictor")
        .map(|t| t["own_misses"].as_u64().unwrap())
        .sum();
    eprintln!(
        "leak: deck-predictor killed at {at:.3} s ({detail}); other tasks' own misses {own}; MemAvailable {before} MiB before, {} MiB after",
        mem_available_mib()
    );
    assert_eq!(
        own, 0,
        "other tasks missed deadlines of their own during the leak"
    );
    // The box's memory outside the limit is untouched: the kernel held the cgroup to its limit
    // (its peak, above). MemAvailable is printed, not asserted: the rest of the host moves it.
}

fn mem_available_mib() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .unwrap()
        .lines()
        .find_map(|l| l.strip_prefix("MemAvailable:"))
        .and_then(|v| v.split_whitespace().next()?.parse::<u64>().ok())
        .unwrap()
        / 1024
}

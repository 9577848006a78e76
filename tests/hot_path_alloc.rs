//! The task hot path does not allocate: a counting global allocator watches every release of the
//! real tasks (bus reads and writes, validation, filter, autopilot, plant RK4, executor
//! bookkeeping) after warm-up.
//!
//! One allocation per *published sample* remains, and it is iceoryx2's, not ours: 0.10's
//! `Publisher::loan_uninit` wraps each loan's shared state in an `Rc` (48 bytes,
//! `ChunkMutSharedState::new`), freed when the sample is sent. glibc serves that alloc/free pair
//! from its per-thread cache (no lock, no syscall). The test pins it exactly: every allocation on
//! the watched path must be that 48-byte block, and there must be exactly one per sample sent —
//! anything skybus itself allocated would break one of the two counts.
//!
//! The same tests count the thread's voluntary context switches (`getrusage(RUSAGE_THREAD)`):
//! a lock, a blocking syscall or a sleep on the path would show up there. In lockstep there must
//! be none; under the real executor, at most the one release sleep per release.

#[path = "common/mod.rs"]
mod common;

use skybus::bus::Domain;
use skybus::exec::{run_releases, Release, Task, TaskMetrics, TaskRun, Timeline};
use skybus::launch::lockstep::{build_with, plan_for, step_one, SteppedTask};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;
/// Allocations of the size of iceoryx2 0.10's per-loan `Rc<ChunkMutInnerSharedState>`.
const ICEORYX2_LOAN_RC: usize = 48;
// Per thread, so tests running in parallel do not see each other's allocations.
thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
    static OTHER: Cell<u64> = const { Cell::new(0) };
}

fn bump(c: &'static std::thread::LocalKey<Cell<u64>>) {
    let _ = c.try_with(|c| c.set(c.get() + 1));
}

fn get(c: &'static std::thread::LocalKey<Cell<u64>>) -> u64 {
    c.with(|c| c.get())
}

fn count(l: &Layout) {
    if watched() {
        if l.size() == ICEORYX2_LOAN_RC {
            bump(&ALLOCS);
        } else {
            bump(&OTHER);
        }
    }
}
thread_local! {
    static WATCHED: Cell<bool> = const { Cell::new(false) };
}

fn watched() -> bool {
    WATCHED.try_with(|w| w.get()).unwrap_or(false)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count(&l);
        unsafe { System.alloc(l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        count(&l);
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        // A realloc is never the loan's Rc: count it as ours.
        if watched() {
            bump(&OTHER);
        }
        unsafe { System.realloc(p, l, n) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn watch(on: bool) {
    WATCHED.with(|w| w.set(on));
}

/// Voluntary context switches of the calling thread: each one is the thread blocking (a lock,
/// a sleep, blocking I/O).
fn voluntary_switches() -> i64 {
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut u) };
    u.ru_nvcsw
}

/// Steps every task released at `t`. Background tasks (the identifier's batch, the stability
/// monitor's re-analysis) are by design allowed to allocate and take long, never at SCHED_FIFO:
/// they are stepped with the watch off, so what is watched is every real-time release.
fn step_tick(tasks: &mut [SteppedTask], t: u64) -> u64 {
    let mut released = 0;
    for st in tasks.iter_mut() {
        if st.background && watched() {
            watch(false);
            released += step_one(st, t) as u64;
            watch(true);
        } else {
            released += step_one(st, t) as u64;
        }
    }
    released
}

fn default_tasks(domain: &Domain) -> Vec<SteppedTask> {
    let loaded = common::load(None);
    let plan = plan_for(&loaded, domain).unwrap();
    build_with(
        &plan,
        |_, _| true,
        |s, t| skybus_flight::build_task(&plan, t, domain, &format!("hot.{}.{}", s.name, t.name)),
    )
    .unwrap()
}

#[test]
fn lockstep_releases_of_every_task_allocate_nothing() {
    let domain = Domain::new_for_this_process().unwrap();
    let mut tasks = default_tasks(&domain);
    let tick = 100_000;
    let mut t = 0;
    let mut releases = 0;
    while t < 2_000_000_000 {
        step_tick(&mut tasks, t);
        t += tick;
    }
    let published = |tasks: &[SteppedTask]| -> u64 {
        tasks
            .iter()
            .filter(|t| !t.background)
            .flat_map(|t| t.task.ports())
            .map(|p| p.published)
            .sum()
    };
    let sent_before = published(&tasks);
    let switches_before = voluntary_switches();
    watch(true);
    let (before, other_before) = (get(&ALLOCS), get(&OTHER));
    while t < 12_000_000_000 {
        releases += step_tick(&mut tasks, t);
        t += tick;
    }
    let loans = get(&ALLOCS) - before;
    let other = get(&OTHER) - other_before;
    watch(false);
    let blocked = voluntary_switches() - switches_before;
    let sent = published(&tasks) - sent_before;
    drop(tasks);
    domain.remove_all();
    assert!(
        releases >= 31_000,
        "10 s of the default deployment: at least 3 × 10 000 + 1 000 releases"
    );
    assert_eq!(
        other, 0,
        "{other} allocations of skybus's own in {releases} releases"
    );
    assert!(
        sent >= releases,
        "every release publishes at least one sample ({sent} for {releases})"
    );
    assert_eq!(
        loans, sent,
        "one iceoryx2 loan Rc per sample sent, nothing else of that size"
    );
    // No lock, no sleep, no blocking I/O on the path: the thread never blocked in 31 000 releases.
    assert_eq!(
        blocked, 0,
        "{blocked} voluntary context switches on the release path"
    );
}

/// All tasks of the deployment stepped from inside one real executor task (so the executor's
/// own bookkeeping — clock, sleep, histograms, counters — is on the watched path too).
///
/// Every tick is stepped once, in order, whatever the host does: the ticks of releases the
/// executor skipped after a stall are caught up at the next release. The watch starts at the
/// first release from `watch_from` on, after the ticks before it, so the work watched is the same
/// in every run (a stall that skipped the stability monitor's first analysis at 1 s, or the
/// identifier's batch at 0 s, would otherwise move that allocating work into the window).
struct Everything {
    tasks: Vec<SteppedTask>,
    watch_from: u64,
    watching: bool,
    next_ns: u64,
}

impl Everything {
    fn step_until(&mut self, end_ns: u64) {
        while self.next_ns < end_ns {
            step_tick(&mut self.tasks, self.next_ns);
            self.next_ns += 100_000;
        }
    }
}

impl Task for Everything {
    fn step(&mut self, r: &Release) {
        if r.index >= self.watch_from && !self.watching {
            self.step_until(r.logical_ns);
            watch(true);
            self.watching = true;
        }
        self.step_until(r.logical_ns + r.period_ns);
    }
}

#[test]
fn executor_release_loop_allocates_nothing() {
    let domain = Domain::new_for_this_process().unwrap();
    let d2 = domain.clone();
    let n = std::thread::spawn(move || {
        // Watch from 1.1 s: after the stability monitor's first analysis (its 1 Hz release at
        // 1 s), which, like any change of the autopilot's gains, allocates by design.
        // With live status pages, as in a service: every release and every port mirrors its
        // counters into them, on the watched path.
        let launcher =
            skybus::status::LauncherStatus::create(d2.prefix(), "hot-path", &[0, 1]).unwrap();
        skybus::status::install_service(d2.prefix(), "hot-path", 0).unwrap();
        let live = skybus::status::claim_task(&skybus::status::TaskIdentity {
            name: "everything",
            period_ns: 1_000_000,
            deadline_ns: 1_000_000,
            core: 0,
            priority: 1,
            budget_ns: 1_000_000,
        })
        .expect("a task slot");
        let mut task = Everything {
            tasks: default_tasks(&d2),
            watch_from: 1_100,
            watching: false,
            next_ns: 0,
        };
        let run = TaskRun::unprivileged("everything", 1_000_000);
        let mut m = TaskMetrics::new("everything", Default::default());
        m.live = Some(live);
        let now = skybus::exec::clock::monotonic_ns();
        let tl = Timeline {
            epoch_ns: now + 50_000_000,
            end_ns: 2_300_000_000,
        };
        let other_before = get(&OTHER);
        let switches_before = voluntary_switches();
        run_releases(&mut task, &run, &tl, &mut m);
        let blocked = voluntary_switches() - switches_before;
        let other = get(&OTHER) - other_before;
        watch(false);
        // The only blocking call on the executor's path is the release sleep itself: at most one
        // voluntary switch per release.
        assert!(
            blocked as u64 <= m.releases + m.skipped + 1,
            "{blocked} blocking waits for {} releases",
            m.releases
        );
        assert_eq!(
            m.releases + m.skipped + m.late_start,
            2_300,
            "every release ran or is accounted for"
        );
        use std::sync::atomic::Ordering::Relaxed;
        assert_eq!(
            live.releases.load(Relaxed),
            m.releases,
            "the live slot mirrors releases"
        );
        let page = skybus::status::Mapped::<skybus::status::ServicePage>::open(
            &skybus::status::service_path(d2.prefix(), "hot-path", 0),
        )
        .unwrap();
        let ports = page.get().claimed_ports.load(Relaxed) as usize;
        assert!(ports > 10, "{ports} ports claimed slots");
        let published: u64 = page.get().ports[..ports]
            .iter()
            .map(|p| p.published.load(Relaxed))
            .sum();
        assert!(
            published > 2_000,
            "ports mirrored {published} samples published"
        );
        drop(launcher);
        other
    })
    .join()
    .unwrap();
    domain.remove_all();
    assert_eq!(
        n, 0,
        "{n} allocations of skybus's own on the executor's release path after warm-up"
    );
}

#[test]
fn the_counter_does_count() {
    // The two tests above would pass vacuously if the counter were broken.
    watch(true);
    let before = get(&OTHER);
    let v: Vec<u64> = Vec::with_capacity(16);
    let n = get(&OTHER) - before;
    watch(false);
    drop(v);
    assert_eq!(n, 1);
}

/// The udp-gateway's release — drain the socket with `recvmsg`, decode each datagram by its
/// declared layout, publish through a raw port, and send the consumer's output back — allocates
/// nothing of skybus's own and never blocks, with the gyro filter consuming what it publishes.
#[test]
fn udp_gateway_releases_allocate_nothing_and_never_block() {
    // The gateway binary (for the catalog's --describe) is beside the skybus binary.
    std::env::set_var(
        "SKYBUS_BIN_DIR",
        std::path::Path::new(env!("CARGO_BIN_EXE_skybus"))
            .parent()
            .unwrap(),
    );
    let port = |s: &std::net::UdpSocket| s.local_addr().unwrap().port();
    let device = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let back = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    back.set_nonblocking(true).unwrap();
    let listen = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let listen_port = port(&listen);
    drop(listen);
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/udp-gyro.toml"))
            .unwrap()
            .replace("127.0.0.1:47001", &format!("127.0.0.1:{listen_port}"))
            .replace("127.0.0.1:47002", &format!("127.0.0.1:{}", port(&back)));
    let dir = std::env::temp_dir().join(format!("skybus-hot-gw-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("udp-gyro.toml");
    std::fs::write(&cfg, text).unwrap();
    let loaded = common::load(Some(&cfg));
    let domain = Domain::new_for_this_process().unwrap();
    let plan = plan_for(&loaded, &domain).unwrap();
    let registry = skybus::component::Registry::new().kind(skybus::gateway::udp::kind());
    let (gw_spec, filter_spec) = (
        plan.deployment.find_task("io", "udp").unwrap().clone(),
        plan.deployment
            .find_task("gyro-filter", "filter")
            .unwrap()
            .clone(),
    );
    let mut gw = registry.build(&plan, &gw_spec, &domain, "hot.gw").unwrap();
    let mut filter = skybus_flight::tasks::build(
        skybus_flight::TaskKind::GyroFilter,
        &plan,
        &filter_spec,
        &domain,
        "hot.filter",
    )
    .unwrap();
    gw.connect();
    filter.connect();
    gw.warm_up();
    filter.warm_up();
    let to = ("127.0.0.1", listen_port);
    let datagram = [10.0f32.to_be_bytes(), (-2.0f32).to_be_bytes()].concat();
    let mut buf = [0u8; 64];
    let step = |k: u64, gw: &mut Box<dyn Task>, filter: &mut Box<dyn Task>| {
        let r = Release {
            index: k,
            logical_ns: k * 1_000_000,
            valid_from_ns: (k + 1) * 1_000_000,
            period_ns: 1_000_000,
        };
        gw.step(&r);
        filter.step(&r);
    };
    // Warm up: the first datagrams, the first publications, the peers' segments mapped.
    for k in 0..200 {
        device.send_to(&datagram, to).unwrap();
        step(k, &mut gw, &mut filter);
        while back.recv(&mut buf).is_ok() {}
    }
    let sent = |t: &Box<dyn Task>| t.ports().iter().map(|p| p.published).sum::<u64>();
    let (gw_before, filter_before) = (sent(&gw), sent(&filter));
    let mut returned = 0;
    let switches_before = voluntary_switches();
    let (loans_before, other_before) = (get(&ALLOCS), get(&OTHER));
    for k in 200..2_200 {
        device.send_to(&datagram, to).unwrap();
        watch(true);
        step(k, &mut gw, &mut filter);
        watch(false);
        while back.recv(&mut buf).is_ok() {
            returned += 1;
        }
    }
    let (loans, other) = (get(&ALLOCS) - loans_before, get(&OTHER) - other_before);
    let blocked = voluntary_switches() - switches_before;
    let published = (sent(&gw) - gw_before) + (sent(&filter) - filter_before);
    let counters: std::collections::BTreeMap<&str, u64> = gw.counters().into_iter().collect();
    drop((gw, filter));
    domain.remove_all();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(counters["gyro.accepted"] >= 2_150, "{counters:?}");
    assert!(returned >= 1_900, "{returned} filtered samples came back");
    assert_eq!(
        other, 0,
        "{other} allocations of skybus's own in 2 000 gateway releases"
    );
    assert_eq!(
        loans, published,
        "one iceoryx2 loan Rc per sample published, nothing else"
    );
    assert_eq!(
        blocked, 0,
        "{blocked} voluntary context switches on the gateway's path"
    );
}

/// A queuing read (`Reader::drain_at`, the identifier's `record` port) hands out many samples
/// per release: receiving, validating and queuing them allocates nothing and never blocks.
/// Only the drains are watched; the publishing side is the writer's, pinned above.
#[test]
fn a_queuing_read_allocates_nothing_and_never_blocks() {
    use skybus::bus::Bus;
    use skybus::msg::Header;
    use skybus_flight::msg::GyroSample;
    let domain = Domain::new_for_this_process().unwrap();
    let bus = Bus::open(&domain, "queue").unwrap();
    let mut w = bus.writer::<GyroSample>("queue").unwrap();
    let mut r = bus.reader::<GyroSample>("queue", 1_000, 256).unwrap();
    w.connect();
    let sample = |k: u64| GyroSample {
        header: Header {
            logical_ns: k * 1_000,
            origin_ns: skybus::exec::clock::monotonic_ns(),
            ..Default::default()
        },
        roll_rate_rad_s: k as f64 * 1e-6,
        yaw_rate_rad_s: 0.0,
    };
    let (mut k, mut drained, mut sum) = (0u64, 0usize, 0.0f64);
    let mut switches = 0;
    let (mut loans, mut other) = (0, 0);
    for round in 0..200u64 {
        for _ in 0..100 {
            k += 1;
            w.publish(sample(k)).unwrap();
        }
        // The first rounds warm up (iceoryx2 connects the ports on first use).
        let on = round >= 20;
        let (s0, a0, o0) = (voluntary_switches(), get(&ALLOCS), get(&OTHER));
        watch(on);
        drained += r.drain_at(k * 1_000 + 1_000, |s| sum += s.roll_rate_rad_s);
        watch(false);
        if on {
            switches += voluntary_switches() - s0;
            loans += get(&ALLOCS) - a0;
            other += get(&OTHER) - o0;
        }
    }
    drop((w, r));
    domain.remove_all();
    assert_eq!(drained, 20_000, "every sample handed out once");
    assert!(sum > 0.0);
    assert_eq!(
        (loans, other),
        (0, 0),
        "allocations while draining 18 000 samples"
    );
    assert_eq!(switches, 0, "voluntary context switches while draining");
}

skybus::message! {
    #[type_name("test.Tile.v1")]
    /// A 64 KiB terrain tile: an elevation scale and 64 KiB − 48 bytes of heights.
    pub struct Tile {
        pub scale_m: f64 = 1e4,
        pub heights: [[[u16; 32]; 32]; 31],
        pub more: [[u16; 32]; 31],
        pub last: [u16; 8],
    }
}

/// A large payload built in place (`Writer::publish_with`) and read where it lies
/// (`Reader::read_ref_at`): no allocation but iceoryx2's one loan `Rc` per sample sent, and
/// no voluntary context switch, with both sides watched.
#[test]
fn large_samples_are_sent_and_read_in_place_without_allocating() {
    use skybus::bus::Bus;
    assert_eq!(core::mem::size_of::<Tile>(), 64 << 10);
    let domain = Domain::new_for_this_process().unwrap();
    let bus = Bus::open(&domain, "tiles").unwrap();
    let mut w = bus.writer::<Tile>("terrain.tile").unwrap();
    let mut r = bus.reader::<Tile>("terrain.tile", u64::MAX, 32).unwrap();
    w.connect();
    let (mut switches, mut loans, mut other, mut sent, mut sum) = (0, 0, 0, 0u64, 0u64);
    for k in 1..=2_000u64 {
        let on = k > 100;
        let (s0, a0, o0) = (voluntary_switches(), get(&ALLOCS), get(&OTHER));
        watch(on);
        w.publish_with(|t| {
            t.header.logical_ns = k * 1_000;
            t.scale_m = 1.0;
            t.last[7] = k as u16;
        })
        .unwrap();
        let got = r.read_ref_at(k * 1_000);
        sum += got.value.map_or(0, |t| t.last[7] as u64);
        watch(false);
        if on {
            sent += 1;
            switches += voluntary_switches() - s0;
            loans += get(&ALLOCS) - a0;
            other += get(&OTHER) - o0;
        }
    }
    drop((w, r));
    domain.remove_all();
    assert_eq!(sum, (1..=2_000u64).map(|k| k as u16 as u64).sum::<u64>());
    assert_eq!(
        (loans, other),
        (sent, 0),
        "one loan Rc per tile sent, nothing else"
    );
    assert_eq!(
        switches, 0,
        "voluntary context switches while sending and reading tiles"
    );
}

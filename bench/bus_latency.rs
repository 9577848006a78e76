//! One-way latency of a skybus topic (validated, LET ring, stats) against raw iceoryx2
//! publish → receive, side by side in one run, between two processes on two cores.
//!
//! The publisher (this process, core 0) alternates a skybus sample and a raw iceoryx2 sample
//! every 50 µs; the subscriber (a child process, core 1) busy-polls both and records
//! `receive time − publish time` for each into its own histogram. Both paths see the same
//! machine at the same moments, so their ratio is meaningful even on a noisy host.
//!
//! `cargo bench --bench bus_latency [-- --samples N]`; writes target/bench/bus_latency.json.

use iceoryx2::prelude::*;
use skybus::bus::{qos, Bus, Domain};
use skybus::exec::clock::{monotonic_ns, sleep_until};
use skybus::exec::rt::pin_to_core;
use skybus::metrics::{LatencyHistogram, Percentiles};
use skybus::msg::Header;
use skybus_flight::msg::GyroSample;
use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};

const SKYBUS_TOPIC: &str = "bench.skybus";
const RAW_SERVICE: &str = "bench/raw";
const STOP_MARK: f64 = -1.0;

fn raw_service(
    node: &Node<ipc::Service>,
) -> iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, GyroSample, ()> {
    node.service_builder(&ServiceName::new(RAW_SERVICE).unwrap())
        .publish_subscribe::<GyroSample>()
        .subscriber_max_buffer_size(qos::TASK_BUFFER)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .expect("raw service")
}

fn child(prefix: &str, samples: u64) {
    pin_to_core(1);
    let domain = Domain::with_prefix(prefix).unwrap();
    let bus = Bus::open(&domain, "bench.sub").unwrap();
    let mut reader = bus
        .reader::<GyroSample>(SKYBUS_TOPIC, u64::MAX, qos::TASK_BUFFER)
        .unwrap();
    let node = NodeBuilder::new()
        .config(domain.config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap();
    let svc = raw_service(&node);
    let raw = svc
        .subscriber_builder()
        .buffer_size(qos::TASK_BUFFER)
        .create()
        .unwrap();
    println!("READY");
    std::io::stdout().flush().unwrap();
    let (mut hs, mut hr) = (LatencyHistogram::new(), LatencyHistogram::new());
    let mut done = false;
    while !done {
        reader.poll_with(|m| {
            if m.roll_rate_rad_s == STOP_MARK {
                done = true;
            } else {
                hs.record(monotonic_ns() - m.header.publish_ns);
            }
        });
        while let Ok(Some(s)) = raw.receive() {
            let now = monotonic_ns();
            hr.record(now - s.payload().header.publish_ns);
        }
        if hs.len() >= samples && hr.len() >= samples {
            done = true;
        }
    }
    let out = serde_json::json!({ "skybus": hs.summary_us(), "raw": hr.summary_us(), "rejected": reader.stats().rejected });
    println!("{out}");
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--child") {
        child(&args[i + 1], args[i + 2].parse().unwrap());
        return;
    }
    let samples: u64 = args
        .iter()
        .position(|a| a == "--samples")
        .map(|i| args[i + 1].parse().unwrap())
        .unwrap_or(100_000);
    pin_to_core(0);
    let domain = Domain::new_for_this_process().unwrap();
    let bus = Bus::open(&domain, "bench.pub").unwrap();
    let mut writer = bus.writer::<GyroSample>(SKYBUS_TOPIC).unwrap();
    let node = NodeBuilder::new()
        .config(domain.config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap();
    let svc = raw_service(&node);
    let raw = svc.publisher_builder().create().unwrap();
    let mut sub = Command::new(std::env::current_exe().unwrap())
        .args(["--child", domain.prefix(), &samples.to_string()])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(sub.stdout.take().unwrap()).lines();
    assert_eq!(lines.next().unwrap().unwrap(), "READY");
    use iceoryx2::port::update_connections::UpdateConnections;
    writer.connect();
    let _ = raw.update_connections();
    eprintln!(
        "bus_latency: {samples} samples per path, publisher on CPU 0, subscriber on CPU 1 ..."
    );
    let mut t = monotonic_ns() + 10_000_000;
    let mut logical = 0;
    let payload = |logical| GyroSample {
        header: Header {
            logical_ns: logical,
            ..Default::default()
        },
        roll_rate_rad_s: 0.01,
        yaw_rate_rad_s: 0.0,
    };
    for k in 0..samples + 1000 {
        logical += 1;
        sleep_until(t);
        let mut m = payload(logical);
        m.header.origin_ns = monotonic_ns();
        writer.publish(m).unwrap();
        t += 50_000;
        sleep_until(t);
        let mut m = payload(logical);
        m.header.flags = skybus::msg::flags::VALID;
        m.header.publish_ns = monotonic_ns();
        raw.send_copy(m).unwrap();
        t += 50_000;
        if k % 20_000 == 0 {
            eprint!(".");
        }
    }
    let mut stop = payload(logical + 1);
    stop.roll_rate_rad_s = STOP_MARK;
    let _ = writer.publish_unvalidated(stop);
    let result: serde_json::Value = serde_json::from_str(&lines.next().unwrap().unwrap()).unwrap();
    sub.wait().unwrap();
    drop((writer, raw, svc, node, bus));
    domain.remove_all();

    report(samples, &result);
}

/// Both paths' percentiles and their ratios, on the terminal and in target/bench/bus_latency.json.
fn report(samples: u64, result: &serde_json::Value) {
    let s: Percentiles = serde_json::from_value(result["skybus"].clone()).unwrap();
    let r: Percentiles = serde_json::from_value(result["raw"].clone()).unwrap();
    println!("\none-way latency, 56-byte sample, two processes on two cores (µs)");
    println!(
        "{:<22} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "path", "p50", "p99", "p99.9", "p99.99", "max", "n"
    );
    for (name, p) in [("raw iceoryx2", &r), ("skybus topic", &s)] {
        println!(
            "{:<22} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>9}",
            name, p.p50, p.p99, p.p999, p.p9999, p.max, p.count
        );
    }
    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { f64::NAN };
    println!(
        "{:<22} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>9.2}",
        "ratio skybus/raw",
        ratio(s.p50, r.p50),
        ratio(s.p99, r.p99),
        ratio(s.p999, r.p999),
        ratio(s.p9999, r.p9999),
        ratio(s.max, r.max)
    );
    let out = serde_json::json!({ "bench": "bus_latency", "samples": samples, "raw_us": r, "skybus_us": s,
        "ratio_p50": ratio(s.p50, r.p50), "ratio_p99": ratio(s.p99, r.p99), "rejected": result["rejected"] });
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("target")
        .join("bench");
    let _ = std::fs::create_dir_all(&dir);
    let _ = std::fs::write(
        dir.join("bus_latency.json"),
        serde_json::to_string_pretty(&out).unwrap(),
    );
}

//! The `udp-gateway` kind against a device played by this test over real UDP sockets:
//! `config/udp-gyro.toml` maps the device's big-endian f32 deg/s datagrams to `imu.gyro`, the
//! gyro filter runs on them, and the filtered rates come back as datagrams.
//!
//! Every verdict is a count or a bound that a platform stall cannot change: each malformed
//! datagram is counted under its reason exactly once, every datagram the device sent is
//! accounted for, nothing rejected is flown, and the quiet device makes the topic stale.

use crate::common::*;
use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn datagram(roll_deg_s: f32, yaw_deg_s: f32) -> Vec<u8> {
    [roll_deg_s.to_be_bytes(), yaw_deg_s.to_be_bytes()].concat()
}

#[derive(Default, Debug)]
struct Sent {
    valid: u64,
    short: u64,
    long: u64,
    non_finite: u64,
    out_of_range: u64,
}

#[test]
fn a_udp_device_feeds_the_bus_bad_datagrams_are_counted_by_reason_and_never_flown() {
    let _turn = exclusive();
    let dir = scratch("gateway-udp");
    let (device_in, device_out) = (free_port(), free_port());
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/udp-gyro.toml"))
            .unwrap()
            .replace("127.0.0.1:47001", &format!("127.0.0.1:{device_in}"))
            .replace("127.0.0.1:47002", &format!("127.0.0.1:{device_out}"))
            .replace("duration_s = 10.0", "duration_s = 4.0");
    let cfg = write_deployment(&dir, "udp-gyro.toml", &text);
    run_ok(skybus().arg("check").arg(&cfg));

    // The device's receiving side: every datagram the gateway sends back.
    let rx = UdpSocket::bind(("127.0.0.1", device_out)).unwrap();
    rx.set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let back = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut got = Vec::new();
            let mut buf = [0u8; 256];
            // Until the run has ended and the socket is drained.
            loop {
                match rx.recv(&mut buf) {
                    Ok(n) => got.push(buf[..n].to_vec()),
                    Err(_) if stop.load(Ordering::Relaxed) => break,
                    Err(_) => {}
                }
            }
            got
        })
    };

    let mut run = skybus()
        .args(["run", "--quiet", "--json", "--out"])
        .arg(&dir)
        .arg(&cfg)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait until the gateway is flying (its pid file), then play the device for 1.5 s at
    // about 500 Hz: 10 deg/s roll, and every 50th slot one datagram of each bad kind; one burst
    // of 50 in the middle. Then the device goes quiet.
    let t0 = Instant::now();
    while !dir.join("pids").join("io.0").exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the run never started"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(400));
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let to = ("127.0.0.1", device_in);
    let mut sent = Sent::default();
    let start = Instant::now();
    let mut k = 0u64;
    while start.elapsed() < Duration::from_millis(1500) {
        tx.send_to(&datagram(10.0, -2.0), to).unwrap();
        sent.valid += 1;
        if k % 50 == 25 {
            tx.send_to(&datagram(10.0, -2.0)[..6], to).unwrap();
            sent.short += 1;
            tx.send_to(&[datagram(10.0, -2.0), vec![0; 4]].concat(), to)
                .unwrap();
            sent.long += 1;
            tx.send_to(&datagram(f32::NAN, 0.0), to).unwrap();
            tx.send_to(&datagram(0.0, f32::INFINITY), to).unwrap();
            sent.non_finite += 2;
            tx.send_to(&datagram(1000.0, 0.0), to).unwrap(); // 17.5 rad/s > max 8.7
            sent.out_of_range += 1;
        }
        if k == 400 {
            for _ in 0..50 {
                tx.send_to(&datagram(10.0, -2.0), to).unwrap();
                sent.valid += 1;
            }
        }
        k += 1;
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(run.wait().unwrap().success());
    stop.store(true, Ordering::Relaxed);
    let back = back.join().unwrap();

    let r = report(&dir);
    let gw = task(&r, "udp");
    let c = &gw["counters"];
    let n = |k: &str| {
        c[k].as_u64()
            .unwrap_or_else(|| panic!("counter {k} missing: {c}"))
    };
    // Each bad datagram under its reason, exactly.
    assert_eq!(n("gyro.short"), sent.short, "{c}");
    assert_eq!(n("gyro.long"), sent.long, "{c}");
    assert_eq!(n("gyro.non_finite"), sent.non_finite, "{c}");
    assert_eq!(n("gyro.out_of_range"), sent.out_of_range, "{c}");
    // Every datagram is accounted for: published, superseded within a release, or a flood —
    // and the burst was one.
    let bad = sent.short + sent.long + sent.non_finite + sent.out_of_range;
    assert_eq!(
        n("gyro.accepted") + n("gyro.superseded") + n("gyro.flood") + bad,
        sent.valid + bad,
        "{c} {sent:?}"
    );
    assert!(
        n("gyro.flood") > 0,
        "a burst of 50 beyond 8 per release: {c}"
    );
    assert!(n("gyro.accepted") > 300, "{c}");
    assert_eq!(
        n("gyro.receive_errors") + n("gyro.publish_errors"),
        0,
        "{c}"
    );
    // What was published is what the topic carried, and the latency of each is in the report.
    let t = topic(&r, "imu.gyro");
    assert_eq!(t["published"].as_u64(), Some(n("gyro.accepted")), "{t}");
    assert_eq!(t["rejected"], 0, "nothing bad reached the bus: {t}");
    let lat = &gw["histograms"]["gyro.receive_to_publish"];
    assert_eq!(lat["count"].as_u64(), Some(n("gyro.accepted")), "{lat}");
    assert!(lat["p50"].as_f64().unwrap() > 0.0, "{lat}");
    // The recorded stream never saw a rejected value: every sample is 10 deg/s roll.
    for row in record(&dir, "imu.gyro") {
        let roll: f64 = row.2[0].parse().unwrap();
        assert!(
            (roll - 10f64.to_radians()).abs() < 1e-6,
            "flown roll rate {roll} rad/s"
        );
    }
    // The quiet device made the topic stale; the filter held.
    let f = task(&r, "filter");
    assert!(f["stale_releases"].as_u64().unwrap() > 100, "{f}");
    // Outbound: the filtered rates came back as datagrams in the message's layout (2 × f64).
    assert!(n("filtered.sent") > 300, "{c}");
    assert_eq!(
        back.len() as u64,
        n("filtered.sent"),
        "every datagram sent arrived"
    );
    for d in &back {
        assert_eq!(d.len(), 16);
        let roll = f64::from_ne_bytes(d[..8].try_into().unwrap());
        assert!(roll.is_finite() && roll.abs() < 0.5, "filtered roll {roll}");
    }
}

#[test]
fn a_gateway_port_without_a_message_type_is_refused_by_check_naming_the_key() {
    let _turn = shared();
    let dir = scratch("gateway-bad");
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/udp-gyro.toml"))
            .unwrap()
            .replace("type = \"skybus.GyroSample.v1\"\n", "");
    let cfg = write_deployment(&dir, "no-type.toml", &text);
    let out = skybus().arg("check").arg(&cfg).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("params.ports.gyro.type") && err.contains("no-type.toml"),
        "{err}"
    );
}

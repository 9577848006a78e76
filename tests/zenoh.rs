//! Two boxes over Eclipse Zenoh: two network namespaces joined by a veth pair, the ship and its
//! datalink flying in one (config/zenoh-ship.toml), the deck predictor in the other
//! (config/zenoh-deck.toml), one timeline by a shared `--epoch-realtime`. The prediction made
//! across the link is scored as a one-box run's is; the bridged topics keep their logical
//! times; the gateway's hop histogram and the cross-box chain are in the report; and an
//! independent client — the `eclipse-zenoh` Python package — decodes a bridged sample.
//!
//! The gateway is a crate of its own (gateways/zenoh) on the core's public API, a workspace member.

use crate::common::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn build_gateway() -> PathBuf {
    workspace_bin("skybus-zenoh-gateway")
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| e.to_string())?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// Two namespaces and a veth pair between them; removed on drop.
struct Boxes {
    a: String,
    b: String,
    addr_a: String,
    addr_b: String,
}

impl Boxes {
    fn create() -> Result<Self, String> {
        let n = std::process::id() % 200 + 20;
        let (a, b) = (format!("skyA{n}"), format!("skyB{n}"));
        let boxes = Self {
            a: a.clone(),
            b: b.clone(),
            addr_a: format!("10.77.{n}.1"),
            addr_b: format!("10.77.{n}.2"),
        };
        let _ = ip(&["netns", "del", &a]);
        let _ = ip(&["netns", "del", &b]);
        ip(&["netns", "add", &a])?;
        ip(&["netns", "add", &b])?;
        let (va, vb) = (format!("va{n}"), format!("vb{n}"));
        ip(&["link", "add", &va, "type", "veth", "peer", "name", &vb])?;
        ip(&["link", "set", &va, "netns", &a])?;
        ip(&["link", "set", &vb, "netns", &b])?;
        for (ns, dev, addr) in [(&a, &va, &boxes.addr_a), (&b, &vb, &boxes.addr_b)] {
            ip(&["-n", ns, "addr", "add", &format!("{addr}/24"), "dev", dev])?;
            ip(&["-n", ns, "link", "set", dev, "up"])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        Ok(boxes)
    }

    fn exec(&self, ns: &str, program: &Path) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns]).arg(program);
        c
    }
}

impl Drop for Boxes {
    fn drop(&mut self) {
        let _ = ip(&["netns", "del", &self.a]);
        let _ = ip(&["netns", "del", &self.b]);
    }
}

fn deployment(dir: &Path, name: &str, gateway: &Path, boxes: &Boxes) -> PathBuf {
    let text = std::fs::read_to_string(Path::new(ROOT).join("config").join(name))
        .unwrap()
        .replace(
            "binary = \"../target/release/skybus-zenoh-gateway\"",
            &format!("binary = \"{}\"", gateway.display()),
        )
        .replace("10.77.0.1", &boxes.addr_a)
        .replace("10.77.0.2", &boxes.addr_b)
        .replace("duration_s = 10.0", "duration_s = 8.0")
        // Restarted at once, the killed gateway can be back inside the 100 ms stale limit; kept
        // down 300 ms, the other box sees the quiet remote.
        .replace(
            "restart = \"on-failure\"",
            "restart = \"on-failure\"\nbackoff_ms = 300",
        );
    write_deployment(dir, name, &text)
}

fn counter(r: &serde_json::Value, task_name: &str, name: &str) -> u64 {
    task(r, task_name)["counters"][name]
        .as_u64()
        .unwrap_or_else(|| panic!("counter {name}: {}", task(r, task_name)["counters"]))
}

#[test]
fn the_deck_predictor_flies_on_another_box() {
    let _g = exclusive();
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("SKIPPED: network namespaces need root (CI runs as root)");
        return;
    }
    let gateway = build_gateway();
    let boxes = Boxes::create().expect("two network namespaces and a veth pair");
    let dir = scratch("zenoh-boxes");
    let ship = deployment(&dir, "zenoh-ship.toml", &gateway, &boxes);
    let deck = deployment(&dir, "zenoh-deck.toml", &gateway, &boxes);
    let (out_a, out_b) = (dir.join("ship-run"), dir.join("deck-run"));
    // One timeline: both boxes' logical 0 at the same CLOCK_REALTIME instant.
    let skybus = Path::new(env!("CARGO_BIN_EXE_skybus"));
    let epoch = (std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos()
        + 6_000_000_000)
        .to_string();
    let run = |ns: &str, config: &Path, out: &Path| {
        boxes
            .exec(ns, skybus)
            .args(["run", "--quiet", "--epoch-realtime", &epoch, "--out"])
            .arg(out)
            .arg(config)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let a = run(&boxes.a, &ship, &out_a);
    let b = run(&boxes.b, &deck, &out_b);
    // Box A's gateway dies 3.5 s into the flight (6 s to the epoch); its restart must be taken
    // as the same writer, and the gap seen as stale on box B.
    let killer = {
        let out_a = out_a.clone();
        std::thread::spawn(move || kill_after(&out_a, "net", 0, Duration::from_millis(9_500)))
    };

    // The independent client, in box B's namespace, on box A's endpoint.
    let connect = out_a.join("connect.json");
    while !connect.exists() {
        std::thread::sleep(Duration::from_millis(50));
    }
    let client = boxes
        .exec(&boxes.b, &python())
        .arg(Path::new(ROOT).join("tests/python/zenoh_sample.py"))
        .arg(format!("tcp/{}:7447", boxes.addr_a))
        .arg("skybus/ship.link")
        .arg(&connect)
        .arg("ship.link")
        .arg("20")
        .output()
        .unwrap();
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    killer.join().unwrap();
    assert!(
        a.status.success(),
        "box A: {}",
        String::from_utf8_lossy(&a.stderr)
    );
    assert!(
        b.status.success(),
        "box B: {}",
        String::from_utf8_lossy(&b.stderr)
    );
    assert!(
        client.status.success(),
        "zenoh client: {}{}",
        String::from_utf8_lossy(&client.stdout),
        String::from_utf8_lossy(&client.stderr)
    );
    let sample: serde_json::Value = serde_json::from_slice(&client.stdout).unwrap();
    assert_eq!(sample["magic"], "SKYBUSZ1", "{sample}");
    assert_eq!(
        sample["message_bytes"], sample["expected_bytes"],
        "{sample}"
    );
    let measured = sample["fields"]["measured_t_s"].as_f64().unwrap();
    assert!(
        measured.is_finite() && measured >= 0.0 && measured < 8.0,
        "{sample}"
    );

    let (ra, rb) = (report(&out_a), report(&out_b));
    // Box A's gateway was restarted once and sent the link updates it saw.
    let net = service(&ra, "net");
    assert_eq!(net["restarts"], 1, "{net}");
    let links = topic(&ra, "ship.link")["published"].as_u64().unwrap();
    assert!(links >= 10, "{links} link updates on box A");
    // (The report has the restarted incarnation's gateway counters; the killed one's went with it.)
    assert!(counter(&ra, "zenoh", "link.sent") > 0);
    // Box B accepted every update but those the gap swallowed (at most one 0.6 s update or
    // two), refused nothing, and took the restart as the same writer.
    let accepted = counter(&rb, "zenoh", "link.accepted");
    assert!(
        accepted + 2 >= links && accepted <= links,
        "{accepted} of {links} arrived"
    );
    let states = counter(&rb, "zenoh", "state.accepted");
    assert!(states > 250, "{states} ship states arrived");
    // The gap: releases at which the ship's state was older than its 100 ms stale limit.
    assert!(
        counter(&rb, "zenoh", "state.stale_releases") >= 1,
        "the quiet remote was not seen"
    );
    assert_eq!(counter(&rb, "zenoh", "state.second_writer"), 0);
    for bad in [
        "bad_frame",
        "bad_layout",
        "second_writer",
        "backwards",
        "before_epoch",
    ] {
        assert_eq!(counter(&rb, "zenoh", &format!("link.{bad}")), 0, "{bad}");
    }
    // The restarted sender may re-send the one sample its history held: dropped as a duplicate.
    assert!(counter(&rb, "zenoh", "link.duplicates") <= 1);
    // Logical times crossed unchanged: the same instants on both boxes' recordings.
    let times = |dir: &Path| -> Vec<u64> { record(dir, "ship.link").iter().map(|r| r.0).collect() };
    let (ta, tb) = (times(&out_a), times(&out_b));
    assert!(
        tb.len() as u64 == accepted,
        "{} link samples recorded on box B",
        tb.len()
    );
    assert!(
        tb.iter().all(|t| ta.contains(t)),
        "box B's link times {tb:?} are not box A's {ta:?}"
    );
    // The gateway hop's histogram, and the cross-box chain (datalink origin on A → deck on B).
    let hop = &task(&rb, "zenoh")["histograms"]["link.hop"];
    assert!(hop["count"].as_u64().unwrap() >= accepted, "{hop}");
    assert!(hop["p50"].as_f64().unwrap() < 50_000.0, "hop p50 {hop} µs");
    let chain = rb["chains"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "ship-to-deck")
        .unwrap();
    let p50 = chain["e2e_us"]["p50"].as_f64().unwrap();
    // At least the channel's 100 ms transport delay (the datalink's LET); well under a second.
    assert!(
        (100_000.0..1_000_000.0).contains(&p50),
        "cross-box chain p50 {p50} µs: {chain}"
    );
    // Scored as on one box: the maneuver-aware predictor within centimetres of the truth.
    let score = &rb["flight"]["datalink"];
    assert!(score["predictions"].as_u64().unwrap() > 300, "{score}");
    let ma = score["maneuver_aware"]["rms_m"].as_f64().unwrap();
    assert!(ma < 0.1, "maneuver-aware RMS {ma} m across boxes: {score}");
}

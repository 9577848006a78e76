//! Replay and export of MCAP recordings (`config/determinism.toml`, whose 50–100 ms LETs a
//! platform stall rarely reaches): a recording's inputs fed back recompute every other recorded
//! topic bit for bit; a recording changed in one input sample is caught at the first output
//! that depends on it, named by topic, logical time and field; `export csv` gives back the
//! recorder's own CSV files byte for byte.

use crate::common::*;
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::Path;

const CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/determinism.toml");

fn replay(mcap: &Path, out: &Path) -> (i32, serde_json::Value) {
    let o = skybus()
        .args(["replay", "--json", "--out"])
        .arg(out)
        .arg(mcap)
        .arg(CONFIG)
        .output()
        .unwrap();
    let code = o.status.code().unwrap_or(-1);
    assert!(
        code == 0 || code == 1,
        "replay failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    (code, serde_json::from_slice(&o.stdout).unwrap())
}

/// Copies an MCAP file, changing one message of `topic` (the `index`-th) by `edit`.
fn rewrite(
    from: &Path,
    to: &Path,
    topic: &str,
    index: usize,
    edit: impl Fn(&mut serde_json::Value),
) -> u64 {
    let data = std::fs::read(from).unwrap();
    let mut w =
        mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(to).unwrap())).unwrap();
    let mut channels: BTreeMap<u16, u16> = BTreeMap::new();
    let mut seen = 0;
    let mut logical = 0;
    for m in mcap::MessageStream::new(&data).unwrap() {
        let m = m.unwrap();
        let ch = *channels.entry(m.channel.id).or_insert_with(|| {
            let s = m.channel.schema.as_ref().unwrap();
            let sid = w.add_schema(&s.name, &s.encoding, &s.data).unwrap();
            w.add_channel(
                sid,
                &m.channel.topic,
                &m.channel.message_encoding,
                &m.channel.metadata,
            )
            .unwrap()
        });
        let mut body: Cow<[u8]> = m.data.clone();
        if m.channel.topic == topic {
            if seen == index {
                let mut v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                edit(&mut v);
                logical = v["header"]["logical_ns"].as_u64().unwrap();
                body = Cow::Owned(serde_json::to_vec(&v).unwrap());
            }
            seen += 1;
        }
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
            },
            &body,
        )
        .unwrap();
    }
    w.finish().unwrap();
    logical
}

#[test]
fn a_lockstep_recording_replays_bit_for_bit_and_a_changed_input_is_caught_where_it_acts() {
    let _turn = shared();
    let dir = scratch("replay-lockstep");
    let rec = dir.join("run");
    run_ok(
        skybus()
            .args(["run", "--lockstep", "--duration", "4", "--out"])
            .arg(&rec)
            .arg(CONFIG),
    );
    let mcap = rec.join("record.mcap");
    let (code, r) = replay(&mcap, &dir.join("same"));
    assert_eq!(code, 0, "{r}");
    assert_eq!(r["identical"], true);
    assert_eq!(
        r["inputs"],
        serde_json::json!(["imu.gyro"]),
        "the chain's sensor end"
    );
    let compared: BTreeMap<String, u64> =
        serde_json::from_value::<Vec<(String, u64)>>(r["compared"].clone())
            .unwrap()
            .into_iter()
            .collect();
    assert_eq!(
        compared.keys().collect::<Vec<_>>(),
        ["aircraft.state", "gyro.filtered", "surface.cmd"]
    );
    assert!(compared["gyro.filtered"] >= 70, "{compared:?}");

    // One gyro sample, 1 mrad/s off: the filter's output of the release that reads it (one LET,
    // 50 ms, later) is the first difference, in its roll rate.
    let bad = dir.join("changed.mcap");
    let at = rewrite(&mcap, &bad, "imu.gyro", 40, |v| {
        let x = v["roll_rate_rad_s"].as_f64().unwrap();
        v["roll_rate_rad_s"] = serde_json::json!(x + 1e-3);
    });
    let (code, r) = replay(&bad, &dir.join("changed"));
    assert_eq!(code, 1, "{r}");
    let d = &r["first_difference"];
    assert_eq!(d["topic"], "gyro.filtered", "{d}");
    assert_eq!(d["field"], "roll_rate_rad_s", "{d}");
    let expected = (at + 50_000_000) as f64 * 1e-9;
    assert!(
        (d["logical_s"].as_f64().unwrap() - expected).abs() < 1e-9,
        "{d}, changed input valid at {at} ns"
    );

    // Replayed into a deployment that differs from the one flown (a filter gain, by --set):
    // the difference is named, by key and both values, before the replay finds what it changed.
    let o = skybus()
        .args(["replay", "--json", "--out"])
        .arg(dir.join("other-gain"))
        .arg(&mcap)
        .arg(CONFIG)
        .args(["--set", "gyro_filter.compensation_k=0.9"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("differs from the recorded deployment")
            && err.contains("gyro_filter.compensation_k")
            && err.contains("0.9"),
        "{err}"
    );
    assert_eq!(o.status.code(), Some(1), "{err}");
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["first_difference"]["topic"], "gyro.filtered", "{r}");
}

#[test]
fn a_real_run_replays_identically_up_to_its_first_miss_and_exports_its_own_csv() {
    let _turn = exclusive();
    let dir = scratch("replay-real");
    let rec = dir.join("run");
    run_ok(
        skybus()
            .args(["run", "--quiet", "--duration", "4", "--out"])
            .arg(&rec)
            .arg(CONFIG),
    );
    let (code, r) = replay(&rec.join("record.mcap"), &dir.join("replay"));
    // A miss changes what the run flew; the replay must agree with the run at least up to the
    // first one (misses: a stall longer than a LET, which this deployment rarely sees).
    let report = report(&rec);
    let first_miss = report["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|t| t["first_miss_s"].as_f64())
        .fold(f64::INFINITY, f64::min);
    if first_miss.is_infinite() {
        assert_eq!(code, 0, "a miss-free run replays bit for bit: {r}");
    } else if code == 1 {
        let at = r["first_difference"]["logical_s"].as_f64().unwrap();
        assert!(
            at >= first_miss,
            "difference at {at} s before the first miss at {first_miss} s: {r}"
        );
    }
    // export csv gives back the recorder's CSV, byte for byte.
    let csv = dir.join("csv");
    run_ok(
        skybus()
            .args(["export", "csv"])
            .arg(rec.join("record.mcap"))
            .args(["imu.gyro", "surface.cmd", "--out"])
            .arg(&csv),
    );
    for t in ["imu.gyro", "surface.cmd"] {
        let a = std::fs::read(csv.join(format!("{t}.csv"))).unwrap();
        let b = std::fs::read(rec.join("record").join(format!("{t}.csv"))).unwrap();
        assert!(a.len() > 100);
        assert!(a == b, "{t}: exported CSV differs from the recorder's");
    }
    assert!(
        !csv.join("aircraft.state.csv").exists(),
        "only the topics asked for"
    );
    // A file that is not MCAP is refused clearly.
    std::fs::write(dir.join("junk.mcap"), b"not an mcap file").unwrap();
    let o = skybus()
        .args(["export", "csv"])
        .arg(dir.join("junk.mcap"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("junk.mcap"));
}

//! The relay binary describes its three kinds (source, relay, sink) and their 64-byte message,
//! what the scale and peers benchmarks wire. (A test of a user's crate; it also makes cargo
//! build the binary the benchmarks and system tests fly.)

#[test]
fn the_relay_binary_describes_its_three_kinds() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_relay"))
        .arg("--describe")
        .output()
        .unwrap();
    assert!(out.status.success());
    let m: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let names: Vec<&str> = m["kinds"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| k["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["relay-source", "relay", "relay-sink"]);
    for k in m["kinds"].as_array().unwrap() {
        for p in k["ports"].as_array().unwrap() {
            assert_eq!(p["size"], 64, "{p}");
        }
    }
    assert!(
        m.get("bundle").is_none(),
        "the relay belongs to no bundle: {m}"
    );
}

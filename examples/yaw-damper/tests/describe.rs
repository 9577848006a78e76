//! The yaw damper's binary describes itself, as every skybus service binary must: its kind,
//! its ports with their message layouts, and the bundle it belongs to with its section. (A test
//! of a user's crate, run by `cargo test` in the workspace; it also makes cargo build the
//! binary that the workspace's system tests fly.)

#[test]
fn a_binary_from_another_crate_describes_itself() {
    let bin = env!("CARGO_BIN_EXE_yaw-damper");
    let out = std::process::Command::new(&bin)
        .arg("--describe")
        .output()
        .unwrap();
    assert!(out.status.success());
    let m: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(m["bundle"]["name"], "yaw-damper");
    assert_eq!(m["bundle"]["sections"][0]["name"], "yaw_damper");
    assert_eq!(m["bundle"]["evaluates"], true);
    let kinds = m["kinds"].as_array().unwrap();
    assert_eq!(kinds.len(), 1);
    assert_eq!(kinds[0]["name"], "yaw-damper");
    let ports = kinds[0]["ports"].as_array().unwrap();
    let state = ports.iter().find(|p| p["name"] == "state").unwrap();
    assert_eq!(state["dir"], "in");
    assert_eq!(state["type_name"], "skybus.AircraftState.v1");
    let cmd = ports.iter().find(|p| p["name"] == "command").unwrap();
    assert_eq!(cmd["dir"], "out");
    assert_eq!(cmd["type_name"], "example.YawDamperCommand.v1");
    // Header (40 bytes) then two f64: what a C or Python reader would lay out by hand.
    assert_eq!(
        (cmd["size"].as_u64(), cmd["align"].as_u64()),
        (Some(56), Some(8))
    );
    let fields: Vec<(String, u64, String)> = cmd["fields"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            (
                f["name"].as_str().unwrap().to_string(),
                f["offset"].as_u64().unwrap(),
                f["type"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    assert_eq!(fields[0], ("header.seq".into(), 0, "u64".into()));
    assert_eq!(fields[4], ("header.flags".into(), 32, "u32".into()));
    assert_eq!(fields[6], ("rudder_rad".into(), 40, "f64".into()));
    assert_eq!(
        fields[7],
        ("washed_yaw_rate_rad_s".into(), 48, "f64".into())
    );
}

//! The stale reader describes the yaw damper's type name with a layout of its own (one field,
//! where the damper has two): what `check` must refuse when the two are wired together. (It
//! also makes cargo build the binary the system tests check.)

#[test]
fn the_stale_reader_describes_a_layout_of_its_own() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_bad-yaw-reader"))
        .arg("--describe")
        .output()
        .unwrap();
    assert!(out.status.success());
    let m: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let port = &m["kinds"][0]["ports"][0];
    assert_eq!(port["type_name"], "example.YawDamperCommand.v1");
    assert_eq!(port["size"], 48, "header and one f64: {port}");
}

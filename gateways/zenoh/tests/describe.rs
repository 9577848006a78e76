//! The Zenoh gateway describes its kind: ports declared by each task (it carries any message
//! type), and a boundary (its outputs come from another box, so recordings keep them and replay
//! feeds them). (It also makes cargo build the binary the two-box test flies.)

#[test]
fn the_gateway_describes_a_boundary_kind_with_declared_ports() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_skybus-zenoh-gateway"))
        .arg("--describe")
        .output()
        .unwrap();
    assert!(out.status.success());
    let m: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let k = &m["kinds"][0];
    assert_eq!(k["name"], "zenoh-gateway");
    assert_eq!(k["declared_ports"], true);
    assert_eq!(k["boundary"], true);
}

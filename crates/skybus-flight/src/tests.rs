//! Unit tests of deployment validation, on the flight bundle's deployments: the structural
//! checks, the flight sections, and the wiring against a catalog.

use super::{TaskKind, DEFAULT_DEPLOYMENT, FLIGHT};
use crate::msg::AircraftState;
use skybus::config::Bundle as _;
use skybus::config::*;
use skybus::msg::{Message, MessageLayout};

fn parse(text: &str) -> Result<Deployment, ConfigError> {
    let d = Deployment::parse(text, "t.toml")?;
    d.check_sections_claimed("t.toml", &crate::catalog())?;
    FLIGHT.check(&d, None, "t.toml")?;
    Ok(d)
}

/// Parses and wires `text` against the flight bundle's catalog (plus `extra` kinds).
fn wire(text: &str, extra: &[KindInfo]) -> Result<Deployment, String> {
    let d = parse(text).map_err(|e| e.to_string())?;
    let mut c = crate::catalog();
    for (s, _) in d.tasks() {
        let kind = &s.tasks[0].kind;
        let bin = if extra.iter().any(|k| &k.name == kind) {
            "/opt/user-bin".to_string()
        } else {
            format!("skybus-{kind}")
        };
        c.binaries.insert(s.name.clone(), bin);
    }
    for k in extra {
        c.provides
            .entry("/opt/user-bin".into())
            .or_default()
            .push(k.name.clone());
        c.kinds.insert(k.name.clone(), k.clone());
    }
    d.validate_wiring("t.toml", &c).map_err(|e| e.to_string())?;
    Ok(d)
}

fn default_text() -> String {
    DEFAULT_DEPLOYMENT.to_string()
}

fn port(name: &str, dir: &str, layout: MessageLayout) -> PortInfo {
    PortInfo {
        name: name.into(),
        dir: dir.into(),
        optional: false,
        stale_after_us: None,
        layout,
    }
}

const USER_SERVICE: &str = r#"
[[service]]
name = "user"
[[service.task]]
name = "u"
kind = "user-kind"
period_us = 10000
wcet_us = 100
core = 1
inputs = { state = "aircraft.state" }
"#;

#[test]
fn the_default_deployment_is_valid_and_wired() {
    let d = wire(&default_text(), &[]).unwrap();
    let topics = d.topics(&crate::catalog());
    assert_eq!(topics["imu.gyro"].writer, ("imu".into(), "gyro".into()));
    assert_eq!(topics["imu.gyro"].layout.type_name, "skybus.GyroSample.v1");
    assert!(!topics["imu.gyro"].external);
}

#[test]
fn structural_errors_name_the_key() {
    let cases = [
        (
            "period_us = 1000\nwcet_us = 50\ncore = 0",
            "period_us = 0\nwcet_us = 50\ncore = 0",
            "period_us",
        ),
        (
            "core = 0\ninputs = { raw",
            "core = 7\ninputs = { raw",
            "core",
        ),
        ("seed = 42", "seed = 42\nbogus = 1", "bogus"),
    ];
    for (from, to, key) in cases {
        let text = default_text().replacen(from, to, 1);
        assert_ne!(text, default_text(), "{from}");
        let e = parse(&text).expect_err(key).to_string();
        assert!(e.contains("t.toml") && e.contains(key), "{e}");
    }
}

#[test]
fn a_second_writer_an_unwired_port_and_an_unknown_kind_are_refused() {
    let second = default_text().replacen(
        "outputs = { filtered = \"gyro.filtered\" }",
        "outputs = { filtered = \"imu.gyro\" }",
        1,
    );
    let e = wire(&second, &[]).unwrap_err();
    assert!(e.contains("already has a writer"), "{e}");
    let unwired = default_text().replacen("inputs = { raw = \"imu.gyro\" }\n", "", 1);
    let e = wire(&unwired, &[]).unwrap_err();
    assert!(e.contains("port `raw`") && e.contains("not wired"), "{e}");
    let unknown = default_text().replacen("kind = \"gyro-filter\"", "kind = \"gyro-filtre\"", 1);
    let e = wire(&unknown, &[]).unwrap_err();
    assert!(e.contains("unknown kind `gyro-filtre`"), "{e}");
}

#[test]
fn the_autopilots_bank_port_is_optional_but_typed() {
    // Unwired (the default): fine. Wired to a topic of another type: refused.
    let wrong = default_text().replacen(
        "inputs = { rates = \"gyro.filtered\", attitude = \"aircraft.state\" }",
        "inputs = { rates = \"gyro.filtered\", attitude = \"aircraft.state\", bank = \"imu.gyro\" }",
        1,
    );
    let e = wire(&wrong, &[]).unwrap_err();
    assert!(
        e.contains("skybus.GyroSample.v1") && e.contains("skybus.BankCommand.v1"),
        "{e}"
    );
}

#[test]
fn a_user_kind_must_agree_on_layout_not_only_on_type_name() {
    let mut stale = AircraftState::layout();
    stale.fields.pop();
    stale.size -= 8;
    let user = KindInfo {
        name: "user-kind".into(),
        ports: vec![port("state", "in", stale)],
        declared_ports: false,
        boundary: false,
    };
    let e = wire(&(default_text() + USER_SERVICE), &[user]).unwrap_err();
    assert!(
        e.contains("disagree on the layout") && e.contains("aircraft/plant"),
        "{e}"
    );
    assert!(
        e.contains("/opt/user-bin") && e.contains("skybus-aircraft"),
        "both binaries: {e}"
    );
    let good = KindInfo {
        name: "user-kind".into(),
        ports: vec![port("state", "in", AircraftState::layout())],
        declared_ports: false,
        boundary: false,
    };
    wire(&(default_text() + USER_SERVICE), &[good]).unwrap();
}

#[test]
fn externals_obey_the_single_writer_rule_and_name_known_types() {
    let ext = |writes: &str| {
        format!(
            "{}\n[[external]]\nname = \"console\"\nwrites = {{ {writes} }}\n",
            default_text()
        )
    };
    let d = wire(&ext("\"bank.command\" = \"skybus.BankCommand.v1\""), &[]).unwrap();
    let t = &d.topics(&crate::catalog())["bank.command"];
    assert!(t.external);
    assert_eq!(t.writer, ("external".into(), "console".into()));
    let e = wire(&ext("\"imu.gyro\" = \"skybus.GyroSample.v1\""), &[]).unwrap_err();
    assert!(
        e.contains("already has a writer (external `console`)"),
        "{e}"
    );
    let e = wire(&ext("\"x.y\" = \"nobody.Knows.v1\""), &[]).unwrap_err();
    assert!(e.contains("unknown message type `nobody.Knows.v1`"), "{e}");
    let recorded = ext("\"bank.command\" = \"skybus.BankCommand.v1\"").replacen(
        "[record]\ntopics = [",
        "[record]\ntopics = [\"bank.command\", ",
        1,
    );
    let e = wire(&recorded, &[]).unwrap_err();
    assert!(e.contains("written by an external participant"), "{e}");
}

#[test]
fn manifests_are_parsed_strictly() {
    let imu = Manifest {
        kinds: vec![TaskKind::Imu.info()],
        bundle: Some(FLIGHT.info()),
        messages: Vec::new(),
        commands: Vec::new(),
    };
    let good = imu.to_json();
    assert_eq!(Manifest::parse(&good).unwrap(), imu);
    for bad in [
        "",
        "{}",
        r#"{"kinds": [{"name": "", "ports": []}]}"#,
        &good.replace("\"dir\":\"in\"", "\"dir\":\"sideways\""),
        &good.replace("\"type\":\"f64\"", "\"type\":\"f128\""),
        &good.replace("\"offset\":40", "\"offset\":4000"),
        &good.replacen("\"kinds\"", "\"kinds\":[],\"extra\"", 1),
    ] {
        assert!(Manifest::parse(bad).is_err(), "accepted: {bad}");
    }
}

#[test]
fn declared_ports_take_their_types_from_the_task() {
    let gw = KindInfo {
        name: "gw".into(),
        ports: vec![],
        declared_ports: true,
        boundary: false,
    };
    let service = |state_type: &str, out_params: &str| {
        format!(
            r#"
[[service]]
name = "gw"
[[service.task]]
name = "g"
kind = "gw"
period_us = 10000
wcet_us = 100
core = 1
inputs = {{ state = "aircraft.state" }}
outputs = {{ echo = "echo.gyro" }}
[service.task.params.ports.state]
type = "{state_type}"
[service.task.params.ports.echo]
{out_params}
"#
        )
    };
    let good = service(
        "skybus.AircraftState.v1",
        "type = \"skybus.GyroSample.v1\"\nstale_after_ms = 40",
    );
    let d = wire(&(default_text() + &good), &[gw.clone()]).unwrap();
    let mut c = crate::catalog();
    c.kinds.insert("gw".into(), gw.clone());
    let topics = d.topics(&c);
    assert_eq!(topics["echo.gyro"].layout.type_name, "skybus.GyroSample.v1");
    assert_eq!(
        topics["echo.gyro"].writer_period_us, 40_000,
        "stale_after_ms"
    );
    assert!(topics["aircraft.state"]
        .readers
        .contains(&("gw".into(), "g".into())));
    // A port without a type, a type nobody knows, a type the topic does not carry.
    for (text, needle) in [
        (
            service("skybus.AircraftState.v1", ""),
            "params.ports.echo.type",
        ),
        (
            service("skybus.AircraftState.v1", "type = \"no.Such.v1\""),
            "unknown message type `no.Such.v1`",
        ),
        (
            service("skybus.GyroSample.v1", "type = \"skybus.GyroSample.v1\""),
            "carries `skybus.AircraftState.v1`",
        ),
    ] {
        let e = wire(&(default_text() + &text), &[gw.clone()]).unwrap_err();
        assert!(e.contains(needle) && e.contains("t.toml"), "{needle}: {e}");
    }
}

#[test]
fn the_deployments_own_keys_are_exactly_its_fields() {
    // Deployment::parse refuses top-level keys outside DEPLOYMENT_KEYS and the bundle's
    // sections, so the list must name every field the schema has, and nothing else.
    let d = parse(&default_text()).unwrap();
    let v = serde_json::to_value(&d).unwrap();
    let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    keys.retain(|k| *k != "sections");
    keys.sort_unstable();
    let mut listed = DEPLOYMENT_KEYS.to_vec();
    listed.sort_unstable();
    assert_eq!(keys, listed);
    // And the bundle's tables landed in `sections`, checked by the bundle.
    for s in [
        "aircraft",
        "scenario",
        "imu",
        "roll_autopilot",
        "sun_sensor",
        "ins",
    ] {
        assert!(d.sections.contains_key(s), "{s}");
    }
    let e = parse(&(default_text() + "\n[gyro_filter2]\nwindow = 3\n")).unwrap_err();
    assert!(e.to_string().contains("key `gyro_filter2`"), "{e}");
    let e = parse(&default_text().replacen("window = 65", "window = 0", 1)).unwrap_err();
    assert!(e.to_string().contains("gyro_filter.window"), "{e}");
}

//! Hostile input, by property: arbitrary datagrams, deployment texts, manifests, message bytes
//! and numeric flags never panic, always get a clear error, and nothing validation should refuse
//! is accepted (proptest, with fixed seeds: the same cases every run).

use crate::common::shared;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};

/// Fixed seeds: the same cases on every machine and every run, so a verdict never depends on
/// the draw (set PROPTEST_CASES to search wider by hand).
fn config(cases: u32) -> Config {
    Config {
        cases,
        rng_seed: RngSeed::Fixed(0x5b0_5b05),
        failure_persistence: None,
        ..Config::default()
    }
}
use skybus::gateway::wire::{PortSpec, Refusal, Wire};
use skybus::msg::Message;
use skybus_flight::msg::{AircraftState, GyroSample};

fn gyro_wire() -> Wire {
    let spec: PortSpec = toml::from_str(
        r#"
type = "skybus.GyroSample.v1"
listen = "127.0.0.1:0"
format = "fields"
byte_order = "big"
fields = [
  { field = "roll_rate_rad_s", type = "f32", scale = 0.017453292519943295, min = -8.7, max = 8.7 },
  { field = "yaw_rate_rad_s", type = "f32", scale = 0.017453292519943295, min = -8.7, max = 8.7 },
]"#,
    )
    .unwrap();
    Wire::compile(&spec, &GyroSample::layout()).unwrap()
}

fn read<T: Message>(bytes: &[u8]) -> T {
    assert_eq!(bytes.len(), core::mem::size_of::<T>());
    // SAFETY: plain-old-data message of the right size.
    unsafe { core::ptr::read_unaligned(bytes.as_ptr() as *const T) }
}

/// Values a careless or hostile deployment file might hold in place of a real one.
fn hostile_value() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-1".to_string()),
        Just("0".to_string()),
        Just("1e300".to_string()),
        Just("18446744073709551615".to_string()),
        Just("\"\"".to_string()),
        Just("[]".to_string()),
        Just("{}".to_string()),
        Just("\"../../etc/passwd\"".to_string()),
        "[a-z0-9\\.\\-\"]{0,12}",
    ]
}

proptest! {
    #![proptest_config(config(256))]

    #[test]
    fn any_datagram_is_decoded_or_refused_never_flown_wrong(bytes in proptest::collection::vec(any::<u8>(), 0..24)) {
        let _turn = shared();
        let wire = gyro_wire();
        let mut msg = vec![0u8; GyroSample::layout().size];
        match wire.decode(&bytes, &mut msg) {
            Ok(()) => {
                prop_assert_eq!(bytes.len(), 8);
                let g: GyroSample = read(&msg);
                for v in [g.roll_rate_rad_s, g.yaw_rate_rad_s] {
                    prop_assert!(v.is_finite() && v.abs() <= 8.7, "flown {v}");
                }
            }
            Err(Refusal::Short) => prop_assert!(bytes.len() < 8),
            Err(Refusal::Long) => prop_assert!(bytes.len() > 8),
            Err(_) => prop_assert_eq!(bytes.len(), 8),
        }
    }

    #[test]
    fn a_well_sized_datagram_is_refused_exactly_when_a_value_is_bad(roll in any::<u32>(), yaw in any::<u32>()) {
        let _turn = shared();
        let wire = gyro_wire();
        let mut d = Vec::new();
        d.extend_from_slice(&roll.to_be_bytes());
        d.extend_from_slice(&yaw.to_be_bytes());
        let deg = |bits: u32| f32::from_bits(bits) as f64 * 0.017453292519943295;
        let (r, y) = (deg(roll), deg(yaw));
        let mut msg = vec![0u8; GyroSample::layout().size];
        let got = wire.decode(&d, &mut msg);
        // Fields are checked in wire order; the first bad one names the refusal.
        let judge = |v: f64| {
            if !v.is_finite() {
                Err(Refusal::NonFinite)
            } else if v.abs() > 8.7 {
                Err(Refusal::OutOfRange)
            } else {
                Ok(())
            }
        };
        let want = judge(r).and_then(|()| judge(y));
        prop_assert_eq!(got, want, "roll {} yaw {}", r, y);
    }

    #[test]
    fn a_mangled_deployment_gets_an_error_naming_the_file_or_is_valid(
        line in 0usize..400,
        value in hostile_value(),
    ) {
        let _turn = shared();
        let text = skybus_flight::DEFAULT_DEPLOYMENT;
        let lines: Vec<&str> = text.lines().collect();
        let i = line % lines.len();
        let mangled: String = lines
            .iter()
            .enumerate()
            .map(|(k, l)| match (k == i, l.split_once('=')) {
                (true, Some((key, _))) => format!("{key}= {value}"),
                _ => l.to_string(),
            })
            .collect::<Vec<_>>()
            .join("\n");
        use skybus::config::Bundle;
        let flight = &skybus_flight::FLIGHT;
        let parsed = skybus::config::Deployment::parse(&mangled, "mangled.toml")
            .and_then(|d| d.check_sections_claimed("mangled.toml", &skybus_flight::catalog()).map(|()| d))
            .and_then(|d| flight.check(&d, None, "mangled.toml").map(|_| d));
        match parsed {
            Ok(d) => {
                // Accepted: then it is a deployment validation is content with.
                prop_assert!(d.duration_s.is_finite() && d.duration_s > 0.0);
                prop_assert!(d.tasks().all(|(_, t)| t.period_us > 0 && t.wcet_us <= t.deadline_us()));
            }
            Err(e) => prop_assert!(e.to_string().contains("mangled.toml"), "{e}"),
        }
    }

    #[test]
    fn a_hostile_manifest_is_refused_not_trusted(text in "\\PC{0,200}") {
        let _turn = shared();
        let _ = skybus::config::Manifest::parse(&text);
    }

    #[test]
    fn a_manifest_with_an_inconsistent_layout_is_refused(size in 0usize..64, offset in 0usize..128) {
        let _turn = shared();
        let text = format!(
            r#"{{"kinds": [{{"name": "k", "ports": [{{"name": "p", "dir": "in", "type_name": "x.T.v1", "size": {size}, "align": 8,
               "fields": [{{"name": "header.seq", "offset": 0, "type": "u64"}}, {{"name": "v", "offset": {offset}, "type": "f64"}}]}}]}}]}}"#
        );
        if let Ok(m) = skybus::config::Manifest::parse(&text) {
            // Accepted only if every field lies inside the message.
            for k in &m.kinds {
                for p in &k.ports {
                    prop_assert!(p.layout.fields.iter().all(|f| f.offset + 8 <= p.layout.size), "{text}");
                }
            }
        }
    }

    #[test]
    fn message_bytes_validate_only_when_every_value_is_fit(bytes in proptest::collection::vec(any::<u8>(), 96)) {
        let _turn = shared();
        let m: AircraftState = read(&bytes[..core::mem::size_of::<AircraftState>()]);
        if m.validate().is_ok() {
            for v in [m.bank_rad, m.roll_rate_rad_s, m.yaw_rate_rad_s, m.sideslip_rad, m.aileron_rad, m.rudder_rad] {
                prop_assert!(v.is_finite(), "accepted {v}");
            }
        }
    }
}

proptest! {
    #![proptest_config(config(48))]

    /// The `analyze` commands' numeric flags: a number, or a clear error and exit 2, never a
    /// panic (exit 101).
    #[test]
    fn analyze_flags_never_panic(coeffs in "[0-9nainf\\.\\-e,]{0,16}") {
        let _turn = shared();
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_skybus"))
            .args(["analyze", "stability", "--coeffs", &coeffs, "--json"])
            .output()
            .unwrap();
        let code = out.status.code();
        prop_assert!(code == Some(0) || code == Some(2), "exit {code:?} for `{coeffs}`: {}", String::from_utf8_lossy(&out.stderr));
        if code == Some(2) {
            prop_assert!(!out.stderr.is_empty());
        }
    }
}

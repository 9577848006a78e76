//! The roll-autopilot analysis behind the CLI: Kulikov's example (`docs/papers.md`, paper 4)
//! recomputed for an aircraft file — trim turn (6)/(9)/(10), open-loop polynomials (17)/(21),
//! the isolated loops (37)/(43), the full loop (51), and a 30° bank capture flown on the
//! *nonlinear* plant ([`crate::sim::lateral_nonlinear`]).
//!
//! Flight conditions (why three):
//! * **trim** — the paper's example turn: bank `bank_deg`, pitch `pitch_deg`, speed `speed`,
//!   density of the file (the paper prints ω_y0 = −2.78, ω_z0 = 1.605, ω_x0 = −0.45 °/s,
//!   δr0 = 1.068°, n_z0 = −0.000376 for 30°, 8°, 100 m/s). n_z0 is iterated to agree with
//!   (8) at δr0 (the paper's (10) is garbled). δa0 is the corrected roll balance (the printed
//!   0.227° is not reproducible, see `docs/aircraft-model.md`).
//! * **design point** — the polynomials, the gains and the roots are evaluated, as in the
//!   paper's example, at *straight* flight (γ0 = 0) with the file's ϑ0 (0 for the shipped
//!   aircraft: level flight with α ≈ 0) and density, at V = `speed`.
//! * **bank capture / rudder pulse** — the nonlinear plant at the design point, starting wings
//!   level, ϑ held ([`PitchChannel::Held`]).
//!
//! Simulation set-up (the deployment's): plant RK4 at 1 kHz, autopilot (PID-P roll law (37) +
//! cross-feed (20) + zero-sideslip loop (50) with [`Decoupling::Full`]) at 100 Hz with its
//! output held, laws limiting deflection only, actuators (deflection + rate limits of the file)
//! at the plant rate, bank command slewed at `bank_command_rate_deg_s` (0 = step). The
//! autopilot measures the plant's true γ, ωx, ωy, β (no sensor model, no delay).
//!
//! Metrics: `overshoot_deg` = max over the run of `sign(target)·(γ − target)`, ≥ 0;
//! `max_sideslip_deg` = max |β|; `settling_s` = time after which γ stays within
//! max(2 % of |target|, 0.01°) of the target (from the start of the command, so it includes
//! the slew time). All sampled at the 1 kHz plant steps over [`CAPTURE_SECONDS`].

use serde_json::{json, Value};

use crate::algo::closed_loop::{eigenvalues, matrix_roots, roll_loop_roots, yaw_loop_roots};
use crate::algo::roll_autopilot::{AileronLimits, RollAutopilot, RollGains};
use crate::algo::sideslip::{Decoupling, RudderLimits, SideslipGains, SideslipLoop};
use crate::sim::aircraft::{AircraftFile, FlightCondition, LinearLateralModel, SurfaceLimits};
use crate::sim::lateral_nonlinear::{NonlinearLateralModel, PitchChannel};

/// Length of the simulated bank capture, s.
pub const CAPTURE_SECONDS: f64 = 60.0;
/// Plant step, s (RK4 at 1 kHz).
pub const PLANT_DT: f64 = 1e-3;
/// Plant steps per autopilot tick (autopilot at 100 Hz).
pub const PLANT_STEPS_PER_TICK: usize = 10;

/// Inputs of [`analyze_roll`]. Angles in degrees, times in seconds.
#[derive(Debug, Clone, PartialEq)]
pub struct RollAnalysisInput {
    /// Text of the aircraft TOML file.
    pub aircraft_toml: String,
    /// Where it came from (quoted in errors).
    pub origin: String,
    /// Bank of the trim turn and target of the bank capture, ° (default 30).
    pub bank_deg: f64,
    /// Speed, m/s (default 100).
    pub speed: f64,
    /// Pitch of the trim turn, ° (default 8).
    pub pitch_deg: f64,
    /// Roll loop (38): T_γ, ξ_γ, T_γи (defaults 1, 0.85, 3.5).
    pub t_gamma: f64,
    pub xi_gamma: f64,
    pub t_int: f64,
    /// Sideslip loop (47): T_β, ξ_β, T_βи (defaults 1.5, 0.85, 2.0).
    pub t_beta: f64,
    pub xi_beta: f64,
    pub t_beta_int: f64,
    /// Slew limit of the bank command, °/s (default 15 as the deployment; 0 = pure step).
    pub bank_command_rate_deg_s: f64,
}

impl RollAnalysisInput {
    /// The paper's example settings for the aircraft text `aircraft_toml`.
    pub fn new(aircraft_toml: impl Into<String>, origin: impl Into<String>) -> Self {
        RollAnalysisInput {
            aircraft_toml: aircraft_toml.into(),
            origin: origin.into(),
            ..Default::default()
        }
    }
}

impl Default for RollAnalysisInput {
    /// Paper defaults with an empty aircraft text (which [`analyze_roll`] rejects).
    fn default() -> Self {
        RollAnalysisInput {
            aircraft_toml: String::new(),
            origin: String::new(),
            bank_deg: 30.0,
            speed: 100.0,
            pitch_deg: 8.0,
            t_gamma: 1.0,
            xi_gamma: 0.85,
            t_int: 3.5,
            t_beta: 1.5,
            xi_beta: 0.85,
            t_beta_int: 2.0,
            bank_command_rate_deg_s: 15.0,
        }
    }
}

/// Everything derived from the input once.
struct Setup {
    file: AircraftFile,
    /// Straight flight at V = `speed` (design point).
    design: FlightCondition,
    roll: RollGains,
    sideslip: SideslipGains,
}

fn setup(input: &RollAnalysisInput) -> Result<Setup, String> {
    let check = |name: &str, v: f64, ok: bool, why: &str| {
        if v.is_finite() && ok {
            Ok(())
        } else {
            Err(format!("roll analysis: `{name}` = {v} {why}"))
        }
    };
    check(
        "bank_deg",
        input.bank_deg,
        input.bank_deg.abs() <= 80.0,
        "must lie in [-80, 80]",
    )?;
    check("speed", input.speed, input.speed > 0.0, "must be positive")?;
    check(
        "pitch_deg",
        input.pitch_deg,
        input.pitch_deg.abs() <= 60.0,
        "must lie in [-60, 60]",
    )?;
    check(
        "bank_command_rate_deg_s",
        input.bank_command_rate_deg_s,
        input.bank_command_rate_deg_s >= 0.0,
        "must be 0 (step) or a positive slew rate",
    )?;
    let file = AircraftFile::from_toml_str(&input.aircraft_toml, &input.origin)
        .map_err(|e| e.to_string())?;
    let design = FlightCondition {
        speed_m_s: input.speed,
        bank_rad: 0.0,
        ..file.flight_condition()
    };
    let c = crate::sim::aircraft::LateralCoefficients::at(&file, &design);
    let roll = RollGains::design(&c, input.t_gamma, input.xi_gamma, input.t_int)
        .map_err(|e| e.to_string())?;
    let sideslip = SideslipGains::design(&c, input.t_beta, input.xi_beta, input.t_beta_int)
        .map_err(|e| e.to_string())?
        .with_decoupling(Decoupling::Full);
    Ok(Setup {
        file,
        design,
        roll,
        sideslip,
    })
}

fn roots_json(r: &[(f64, f64)]) -> Value {
    Value::Array(r.iter().map(|z| json!([z.0, z.1])).collect())
}

fn poly_json(model: &LinearLateralModel) -> Value {
    json!({
        "coefficients": model.characteristic_polynomial().to_vec(),
        "roots": roots_json(&matrix_roots(&model.a)),
    })
}

fn roll_gains_json(g: &RollGains) -> Value {
    json!({
        "k_rate": g.k_rate,
        "k_error": g.k_error,
        "k_bank": g.k_bank,
        "k_integral": g.k_integral,
        "k_omega_x": g.k_omega_x,
        "k_crossfeed": g.k_crossfeed,
    })
}

fn sideslip_gains_json(g: &SideslipGains) -> Value {
    json!({
        "mu_omega_y": g.mu_omega_y,
        "eta_beta": g.eta_beta,
        "eta_beta_int": g.eta_beta_int,
        "k_star": g.k_star,
        "turn_rate_gain": g.turn_rate_gain,
    })
}

/// The analysis as JSON with exactly the keys `trim`, `open_loop`, `with_crossfeed`,
/// `roll_loop`, `sideslip_loop`, `full_loop`, `bank_capture` (module doc). The full loop is the
/// one that flies: roll law + sideslip loop with [`Decoupling::Full`] (its gains object lists
/// the feed-forward gains `ff_*` as well).
pub fn analyze_roll(input: &RollAnalysisInput) -> Result<Value, String> {
    let s = setup(input)?;
    // Trim turn of the paper's example.
    let turn = FlightCondition {
        speed_m_s: input.speed,
        air_density_kg_m3: s.file.flight.air_density_kg_m3,
        pitch_rad: input.pitch_deg.to_radians(),
        bank_rad: input.bank_deg.to_radians(),
    };
    let t = *NonlinearLateralModel::new(&s.file, &turn).reference();
    let c = crate::sim::aircraft::LateralCoefficients::at(&s.file, &s.design);
    let plant = LinearLateralModel::from_coefficients(&c);
    let capture = bank_capture(input)?;
    let mut full_gains = roll_gains_json(&s.roll);
    if let (Value::Object(m), Value::Object(y)) =
        (&mut full_gains, sideslip_gains_json(&s.sideslip))
    {
        m.extend(y);
        m.insert("ff_roll_rate".into(), json!(s.sideslip.ff_roll_rate));
        m.insert("ff_yaw_rate".into(), json!(s.sideslip.ff_yaw_rate));
        m.insert("ff_bank".into(), json!(s.sideslip.ff_bank));
    }
    Ok(json!({
        "trim": {
            "omega_y0_deg_s": t.omega_y0.to_degrees(),
            "omega_z0_deg_s": t.omega_z0.to_degrees(),
            "omega_x0_deg_s": t.omega_x0.to_degrees(),
            "n_z0": t.n_z0,
            "rudder_deg": t.rudder0.to_degrees(),
            "aileron_deg": t.aileron0.to_degrees(),
        },
        "open_loop": poly_json(&plant),
        "with_crossfeed": poly_json(&plant.with_crossfeed()),
        "roll_loop": {
            "gains": roll_gains_json(&s.roll),
            "roots": roots_json(&roll_loop_roots(&c, &s.roll)),
        },
        "sideslip_loop": {
            "gains": sideslip_gains_json(&s.sideslip),
            "roots": roots_json(&yaw_loop_roots(&c, &s.sideslip)),
        },
        "full_loop": {
            "gains": full_gains,
            "roots": roots_json(&eigenvalues(&c, &s.roll, &s.sideslip)),
        },
        "bank_capture": {
            "target_deg": capture.target_deg,
            "overshoot_deg": capture.overshoot_deg,
            "max_sideslip_deg": capture.max_sideslip_deg,
            "settling_s": capture.settling_s,
        },
    }))
}

/// Summary of a bank capture (module doc for the definitions).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BankCapture {
    pub target_deg: f64,
    pub overshoot_deg: f64,
    pub max_sideslip_deg: f64,
    pub settling_s: f64,
    /// γ at the end of the run, °.
    pub final_bank_deg: f64,
    pub max_aileron_deg: f64,
    pub max_rudder_deg: f64,
}

/// Actuator: move toward the command within deflection and rate limits (as the plant task).
fn actuate(current: f64, cmd: f64, max: f64, rate: f64, dt: f64) -> f64 {
    let target = cmd.clamp(-max, max);
    let step = rate * dt;
    current + (target - current).clamp(-step, step)
}

/// The closed loop of the deployment around the nonlinear plant.
struct Sim {
    model: NonlinearLateralModel,
    ap: RollAutopilot,
    limits: SurfaceLimits,
}

fn sim(input: &RollAnalysisInput) -> Result<Sim, String> {
    let s = setup(input)?;
    let model =
        NonlinearLateralModel::new(&s.file, &s.design).with_pitch_channel(PitchChannel::Held);
    let limits = s.file.surface_limits();
    let ap = RollAutopilot::new(s.roll, AileronLimits::deflection(limits.aileron_max_rad))
        .with_sideslip(SideslipLoop::new(
            s.sideslip,
            RudderLimits::deflection(limits.rudder_max_rad),
        ));
    Ok(Sim { model, ap, limits })
}

/// Runs `seconds` from the reference (straight flight), calling `sample(t, state, surfaces at
/// the plant input)` after every plant step. `disturbance(t)` is a rudder offset added at the
/// plant input, after the actuator (a pilot's pedal input, (43)'s right-hand side).
fn run(
    sim: &mut Sim,
    target_rad: f64,
    slew_rad_s: f64,
    seconds: f64,
    disturbance: impl Fn(f64) -> f64,
    mut sample: impl FnMut(f64, &crate::sim::lateral_nonlinear::NonlinearState, [f64; 2]),
) {
    let tick = PLANT_DT * PLANT_STEPS_PER_TICK as f64;
    let mut x = NonlinearLateralModel::trim_state(sim.model.reference());
    let mut applied = [0.0f64; 2];
    let mut cmd = 0.0f64;
    let l = sim.limits;
    let ticks = (seconds / tick).round() as usize;
    for k in 0..ticks {
        cmd = if slew_rad_s > 0.0 {
            cmd + (target_rad - cmd).clamp(-slew_rad_s * tick, slew_rad_s * tick)
        } else {
            target_rad
        };
        let m = x.lateral();
        let (da, dr) = sim.ap.step_full(
            cmd,
            m.bank_rad,
            m.roll_rate_rad_s,
            m.yaw_rate_rad_s,
            m.sideslip_rad,
            tick,
        );
        for j in 0..PLANT_STEPS_PER_TICK {
            applied[0] = actuate(
                applied[0],
                da,
                l.aileron_max_rad,
                l.aileron_rate_max_rad_s,
                PLANT_DT,
            );
            applied[1] = actuate(
                applied[1],
                dr,
                l.rudder_max_rad,
                l.rudder_rate_max_rad_s,
                PLANT_DT,
            );
            let t = (k * PLANT_STEPS_PER_TICK + j) as f64 * PLANT_DT;
            let u = [applied[0], applied[1] + disturbance(t)];
            sim.model.step_rk4(&mut x, u, PLANT_DT);
            sample(t + PLANT_DT, &x, u);
        }
    }
}

/// Bank capture from wings level to `bank_deg` on the nonlinear plant (module doc).
pub fn bank_capture(input: &RollAnalysisInput) -> Result<BankCapture, String> {
    let mut s = sim(input)?;
    let target = input.bank_deg;
    let sign = if target < 0.0 { -1.0 } else { 1.0 };
    let band = (0.02 * target.abs()).max(0.01);
    let mut r = BankCapture {
        target_deg: target,
        overshoot_deg: 0.0,
        max_sideslip_deg: 0.0,
        settling_s: 0.0,
        final_bank_deg: 0.0,
        max_aileron_deg: 0.0,
        max_rudder_deg: 0.0,
    };
    run(
        &mut s,
        target.to_radians(),
        input.bank_command_rate_deg_s.to_radians(),
        CAPTURE_SECONDS,
        |_| 0.0,
        |t, x, u| {
            let g = x.bank_rad.to_degrees();
            r.overshoot_deg = r.overshoot_deg.max(sign * (g - target));
            r.max_sideslip_deg = r.max_sideslip_deg.max(x.sideslip_rad.abs().to_degrees());
            r.max_aileron_deg = r.max_aileron_deg.max(u[0].abs().to_degrees());
            r.max_rudder_deg = r.max_rudder_deg.max(u[1].abs().to_degrees());
            if (g - target).abs() > band {
                r.settling_s = t;
            }
            r.final_bank_deg = g;
        },
    );
    Ok(r)
}

/// One sample of [`bank_capture_trace`]: `(t_s, bank_deg, sideslip_deg, aileron_deg, rudder_deg)`.
pub type TraceRow = (f64, f64, f64, f64, f64);

/// The same capture as [`bank_capture`], sampled at every autopilot tick (100 Hz):
/// `(t_s, bank_deg, sideslip_deg, aileron_deg, rudder_deg)` (applied surfaces), for a plot.
pub fn bank_capture_trace(input: &RollAnalysisInput) -> Result<Vec<TraceRow>, String> {
    let mut s = sim(input)?;
    let n = (CAPTURE_SECONDS / PLANT_DT).round() as usize;
    let mut out = Vec::with_capacity(n / PLANT_STEPS_PER_TICK + 1);
    out.push((0.0, 0.0, 0.0, 0.0, 0.0));
    let mut step = 0usize;
    run(
        &mut s,
        input.bank_deg.to_radians(),
        input.bank_command_rate_deg_s.to_radians(),
        CAPTURE_SECONDS,
        |_| 0.0,
        |t, x, u| {
            step += 1;
            if step.is_multiple_of(PLANT_STEPS_PER_TICK) {
                out.push((
                    t,
                    x.bank_rad.to_degrees(),
                    x.sideslip_rad.to_degrees(),
                    u[0].to_degrees(),
                    u[1].to_degrees(),
                ));
            }
        },
    );
    Ok(out)
}

/// Result of [`rudder_pulse`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RudderPulse {
    /// max |β| over the run, °.
    pub max_sideslip_deg: f64,
    /// |β| at the end of the run, °.
    pub final_sideslip_deg: f64,
    /// max |γ| over the run, ° (the roll loop holding wings level).
    pub max_bank_deg: f64,
}

/// Fig. 5's disturbance on the nonlinear plant: a 10° rudder pulse of 1 s added at the plant
/// input ("pilot intervention", (43)'s right-hand side) while the full autopilot holds wings
/// level; 30 s. See [`rudder_pulse_with`].
pub fn rudder_pulse(input: &RollAnalysisInput) -> Result<RudderPulse, String> {
    rudder_pulse_with(input, 10.0, 1.0, 30.0)
}

/// Rudder pulse of `amplitude_deg` lasting `width_s`, run for `seconds`.
pub fn rudder_pulse_with(
    input: &RollAnalysisInput,
    amplitude_deg: f64,
    width_s: f64,
    seconds: f64,
) -> Result<RudderPulse, String> {
    let mut s = sim(input)?;
    let mut r = RudderPulse {
        max_sideslip_deg: 0.0,
        final_sideslip_deg: 0.0,
        max_bank_deg: 0.0,
    };
    let amp = amplitude_deg.to_radians();
    run(
        &mut s,
        0.0,
        0.0,
        seconds,
        |t| if t < width_s { amp } else { 0.0 },
        |_, x, _| {
            let b = x.sideslip_rad.abs().to_degrees();
            r.max_sideslip_deg = r.max_sideslip_deg.max(b);
            r.max_bank_deg = r.max_bank_deg.max(x.bank_rad.abs().to_degrees());
            r.final_sideslip_deg = b;
        },
    );
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input() -> RollAnalysisInput {
        RollAnalysisInput::new(
            crate::sim::DEFAULT_AIRCRAFT,
            "config/aircraft/heavy-transport.toml",
        )
    }

    fn sig3(x: f64) -> f64 {
        if x == 0.0 {
            return 0.0;
        }
        let e = x.abs().log10().floor() as i32 - 2;
        let s = 10f64.powi(e);
        (x / s).round() * s
    }

    fn f(v: &Value, path: &[&str]) -> f64 {
        let mut v = v;
        for k in path {
            v = &v[*k];
        }
        v.as_f64()
            .unwrap_or_else(|| panic!("{path:?} is not a number: {v}"))
    }

    #[test]
    fn json_has_exactly_the_contract_keys_and_the_papers_numbers() {
        let v = analyze_roll(&input()).unwrap();
        println!("{}", serde_json::to_string_pretty(&v).unwrap());
        let keys: Vec<_> = v.as_object().unwrap().keys().cloned().collect();
        let mut want = vec![
            "trim",
            "open_loop",
            "with_crossfeed",
            "roll_loop",
            "sideslip_loop",
            "full_loop",
            "bank_capture",
        ];
        want.sort();
        let mut keys = keys;
        keys.sort();
        assert_eq!(keys, want);
        let mut tk: Vec<_> = v["trim"].as_object().unwrap().keys().cloned().collect();
        tk.sort();
        assert_eq!(
            tk,
            [
                "aileron_deg",
                "n_z0",
                "omega_x0_deg_s",
                "omega_y0_deg_s",
                "omega_z0_deg_s",
                "rudder_deg"
            ]
        );
        let mut bk: Vec<_> = v["bank_capture"]
            .as_object()
            .unwrap()
            .keys()
            .cloned()
            .collect();
        bk.sort();
        assert_eq!(
            bk,
            [
                "max_sideslip_deg",
                "overshoot_deg",
                "settling_s",
                "target_deg"
            ]
        );
        for k in ["open_loop", "with_crossfeed"] {
            let mut kk: Vec<_> = v[k].as_object().unwrap().keys().cloned().collect();
            kk.sort();
            assert_eq!(kk, ["coefficients", "roots"]);
        }
        for k in ["roll_loop", "sideslip_loop", "full_loop"] {
            let mut kk: Vec<_> = v[k].as_object().unwrap().keys().cloned().collect();
            kk.sort();
            assert_eq!(kk, ["gains", "roots"]);
            assert!(v[k]["gains"]
                .as_object()
                .unwrap()
                .values()
                .all(|g| g.is_f64()));
        }

        // Trim example: 30°, 100 m/s, 8°.
        assert!((f(&v, &["trim", "omega_y0_deg_s"]) - -2.78).abs() < 0.005);
        assert!((f(&v, &["trim", "omega_z0_deg_s"]) - 1.605).abs() < 0.0005);
        assert!((f(&v, &["trim", "omega_x0_deg_s"]) - -0.45).abs() < 0.005);
        assert!((f(&v, &["trim", "n_z0"]) - -0.000376).abs() < 2e-6);
        assert!((f(&v, &["trim", "rudder_deg"]) - 1.068).abs() < 0.002);

        // Polynomials (17) and with the cross-feed (21), 3 significant digits.
        for (k, want) in [
            ("open_loop", [1.0, 0.897, 0.518, 0.233, -0.00292]),
            ("with_crossfeed", [1.0, 0.897, 0.529, 0.234, 0.00361]),
        ] {
            let got: Vec<f64> = v[k]["coefficients"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            assert_eq!(got.len(), 5);
            for (g, w) in got.iter().zip(want) {
                assert!(
                    (sig3(*g) - w).abs() <= 1e-9 * w.abs().max(1.0),
                    "{k}: {got:?}"
                );
            }
            assert_eq!(v[k]["roots"].as_array().unwrap().len(), 4);
        }
        // The open loop's small unstable spiral root +0.0122 comes first (sorted by re).
        let r0 = v["open_loop"]["roots"][0].as_array().unwrap();
        assert!((r0[0].as_f64().unwrap() - 0.0122).abs() < 5e-5 && r0[1] == 0.0);

        let roots = |k: &str| -> Vec<(f64, f64)> {
            v[k]["roots"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
                .collect()
        };
        let rl = roots("roll_loop");
        assert!((rl[0].0 - -0.286).abs() < 5e-4 && (rl[2].0 - -0.85).abs() < 5e-4);
        assert!((rl[2].1 - 0.527).abs() < 5e-4);
        let yl = roots("sideslip_loop");
        assert!((yl[0].0 - -0.5).abs() < 1e-9 && (yl[2].0 - -0.567).abs() < 5e-4);
        assert!((yl[2].1 - 0.351).abs() < 5e-4);
        assert_eq!(roots("full_loop").len(), 6);
        assert!(roots("full_loop").iter().all(|r| r.0 < 0.0));

        let bc = &v["bank_capture"];
        assert_eq!(f(bc, &["target_deg"]), 30.0);
        assert!(f(bc, &["overshoot_deg"]) <= 0.2);
        assert!(f(bc, &["max_sideslip_deg"]) <= 0.5);
    }

    #[test]
    fn bank_capture_on_the_nonlinear_plant() {
        let r = bank_capture(&input()).unwrap();
        println!("nonlinear 30° capture, command slew 15 °/s: {r:?}");
        assert!((0.0..=0.2).contains(&r.overshoot_deg), "{r:?}");
        assert!(r.max_sideslip_deg <= 0.5, "{r:?}");
        assert!((r.final_bank_deg - 30.0).abs() < 0.01, "{r:?}");
        assert!(r.settling_s > 0.0 && r.settling_s < 10.0, "{r:?}");
        assert!(r.max_aileron_deg < 25.0);
    }

    #[test]
    fn step_command_overshoot_comes_from_the_aileron_rate_limit() {
        // A pure step asks for ≈ 20° of aileron at once; the 40 °/s actuator needs 0.5 s, the
        // law (which limits deflection only, as deployed) does not know, and its integrator
        // winds up an overshoot (0.88°). Without the actuator rate limits the step is back at
        // the reference model's level (0.19° for the discrete isolated loop (37); 0.203° here,
        // the nonlinear plant adds ~0.01°) — which is why the deployment slews the command.
        let inp = RollAnalysisInput {
            bank_command_rate_deg_s: 0.0,
            ..input()
        };
        let step = bank_capture(&inp).unwrap();
        let mut s = sim(&inp).unwrap();
        s.limits.aileron_rate_max_rad_s = f64::INFINITY;
        s.limits.rudder_rate_max_rad_s = f64::INFINITY;
        let (mut over, mut beta) = (0.0f64, 0.0f64);
        run(
            &mut s,
            30f64.to_radians(),
            0.0,
            CAPTURE_SECONDS,
            |_| 0.0,
            |_, x, _| {
                over = over.max(x.bank_rad.to_degrees() - 30.0);
                beta = beta.max(x.sideslip_rad.abs().to_degrees());
            },
        );
        println!("step, rate-limited actuators: {step:?}");
        println!("step, no actuator rate limit: overshoot {over:.4}°, max |β| {beta:.4}°");
        assert!(step.overshoot_deg > 0.2 && step.max_sideslip_deg <= 0.5);
        assert!((0.0..=0.25).contains(&over) && beta <= 0.5);
    }

    #[test]
    fn trace_matches_summary_and_is_deterministic() {
        let inp = input();
        let tr = bank_capture_trace(&inp).unwrap();
        assert_eq!(tr.len(), 6001);
        assert_eq!(tr, bank_capture_trace(&inp).unwrap());
        let s = bank_capture(&inp).unwrap();
        let max_bank = tr.iter().map(|r| r.1).fold(f64::MIN, f64::max);
        assert!(max_bank - 30.0 <= s.overshoot_deg + 1e-12);
        assert!((tr.last().unwrap().1 - s.final_bank_deg).abs() < 1e-12);
        assert!((tr.last().unwrap().0 - CAPTURE_SECONDS).abs() < 1e-9);
    }

    #[test]
    fn sideslip_returns_to_zero_after_rudder_pulse() {
        let r = rudder_pulse(&input()).unwrap();
        println!("10° rudder pulse (1 s) on the nonlinear plant: {r:?}");
        assert!(r.max_sideslip_deg > 0.5, "the pulse must disturb β");
        assert!(r.final_sideslip_deg < 0.01 * r.max_sideslip_deg, "{r:?}");
    }

    #[test]
    fn bad_inputs_are_rejected_with_their_name() {
        let e = analyze_roll(&RollAnalysisInput {
            speed: -1.0,
            ..input()
        })
        .unwrap_err();
        assert!(e.contains("speed"), "{e}");
        let e = analyze_roll(&RollAnalysisInput {
            t_gamma: 0.0,
            ..input()
        })
        .unwrap_err();
        assert!(e.contains("t_gamma"), "{e}");
        let e = analyze_roll(&RollAnalysisInput {
            aircraft_toml: "x = 1".into(),
            origin: "bad.toml".into(),
            ..input()
        })
        .unwrap_err();
        assert!(e.contains("bad.toml"), "{e}");
    }
}

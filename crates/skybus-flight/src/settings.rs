//! The flight bundle's sections of a deployment file (`[aircraft]`, `[scenario]`, `[imu]`,
//! `[gyro_filter]`, `[roll_autopilot]`, `[ship]`, `[datalink]`, `[sun_sensor]`, `[ins]`,
//! `[identification]`): the generic schema keeps them as tables (`Deployment::sections`), and
//! this module parses and checks them.

use serde::{Deserialize, Serialize};
use skybus::config::{ConfigError, Deployment};

/// `aircraft.file` value that selects the aircraft compiled into the binary.
pub const EMBEDDED_AIRCRAFT: &str = "embedded:heavy-transport";

/// Every section the flight bundle owns, as in the deployment file.
pub const SECTIONS: &[&str] = &[
    "aircraft",
    "scenario",
    "imu",
    "gyro_filter",
    "roll_autopilot",
    "ship",
    "datalink",
    "sun_sensor",
    "ins",
    "identification",
];

/// Every section with its schema (from the settings' types: keys, types, defaults and the doc
/// comments), as the bundle's binaries describe it.
pub fn section_infos() -> Vec<skybus::config::SectionInfo> {
    fn info<T: schemars::JsonSchema>(name: &str, doc: &str) -> skybus::config::SectionInfo {
        skybus::config::SectionInfo {
            name: name.into(),
            doc: doc.into(),
            schema: serde_json::to_value(schemars::schema_for!(T)).expect("a schema serialises"),
        }
    }
    vec![
        info::<AircraftRef>("aircraft", "the aircraft file and the flight condition"),
        info::<Scenario>("scenario", "bank commands and injected sensor faults"),
        info::<ImuSettings>("imu", "the MEMS gyro model"),
        info::<GyroFilterSettings>("gyro_filter", "the gyro filter (MEMS paper)"),
        info::<RollAutopilotSettings>(
            "roll_autopilot",
            "the roll autopilot's desired dynamics and command model (roll paper)",
        ),
        info::<ShipSettings>(
            "ship",
            "the maneuvering ship and its sea state (datalink paper)",
        ),
        info::<DatalinkSettings>("datalink", "the RSBN/MLS channel and its faults"),
        info::<SunSensorSettings>(
            "sun_sensor",
            "the pyro-detector sun sensor (sun-sensor paper)",
        ),
        info::<InsSettings>("ins", "the INS's astro-correction sessions (INS paper)"),
        info::<IdentificationSettings>(
            "identification",
            "the longitudinal identification (identification paper)",
        ),
    ]
}

/// The flight bundle's settings of one deployment.
#[derive(Debug, Clone, Default, Serialize, Deserialize, schemars::JsonSchema)]
pub struct FlightSettings {
    /// The aircraft the flight bundle's kinds fly (default: the embedded heavy transport).
    pub aircraft: AircraftRef,
    pub scenario: Scenario,
    pub imu: ImuSettings,
    pub gyro_filter: GyroFilterSettings,
    pub roll_autopilot: RollAutopilotSettings,
    pub ship: ShipSettings,
    pub datalink: DatalinkSettings,
    pub sun_sensor: SunSensorSettings,
    pub ins: InsSettings,
    pub identification: IdentificationSettings,
}

/// Section `key` of `sections`, its defaults when absent.
fn section<T: serde::de::DeserializeOwned + Default>(
    sections: &toml::Table,
    key: &str,
    file: &str,
) -> Result<T, ConfigError> {
    match sections.get(key) {
        None => Ok(T::default()),
        Some(v) => v
            .clone()
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::Invalid {
                file: file.into(),
                key: key.into(),
                problem: e.message().trim().to_string(),
                fix: "see the section's keys in the README (Deployment files)".into(),
            }),
    }
}

/// A maker of the `ConfigError::Invalid` of a value in `file`: key, problem, fix.
fn invalid_in(file: &str) -> impl Fn(String, String, &str) -> ConfigError + '_ {
    move |key: String, problem: String, fix: &str| ConfigError::Invalid {
        file: file.into(),
        key,
        problem,
        fix: fix.into(),
    }
}

impl FlightSettings {
    /// The settings of `d` (its file named `file` in errors), checked.
    pub fn parse(d: &Deployment, file: &str) -> Result<Self, ConfigError> {
        let t = &d.sections;
        let s = Self {
            aircraft: section(t, "aircraft", file)?,
            scenario: section(t, "scenario", file)?,
            imu: section(t, "imu", file)?,
            gyro_filter: section(t, "gyro_filter", file)?,
            roll_autopilot: section(t, "roll_autopilot", file)?,
            ship: section(t, "ship", file)?,
            datalink: section(t, "datalink", file)?,
            sun_sensor: section(t, "sun_sensor", file)?,
            ins: section(t, "ins", file)?,
            identification: section(t, "identification", file)?,
        };
        s.validate(d, file)?;
        Ok(s)
    }

    /// The settings of a planned deployment (checked when it was loaded).
    pub fn of(d: &Deployment) -> Result<Self, String> {
        Self::parse(d, "plan").map_err(|e| e.to_string())
    }

    /// The deployment's flight condition: straight flight at its speed and pitch, the aircraft
    /// file's air density.
    pub fn flight_condition(
        &self,
        file: &crate::sim::aircraft::AircraftFile,
    ) -> crate::sim::aircraft::FlightCondition {
        let mut cond = file.flight_condition();
        if let Some(v) = self.aircraft.speed_m_s {
            cond.speed_m_s = v;
        }
        if let Some(p) = self.aircraft.pitch_deg {
            cond.pitch_rad = p.to_radians();
        }
        cond.bank_rad = 0.0;
        cond
    }

    /// Checks every value against what the simulators and algorithms accept, section by
    /// section in the file's order (the first problem found is the one reported).
    fn validate(&self, d: &Deployment, file: &str) -> Result<(), ConfigError> {
        self.validate_aircraft(file)?;
        self.validate_scenario(file)?;
        self.validate_imu(file)?;
        self.validate_gyro_filter(file)?;
        self.validate_roll_autopilot(file)?;
        self.validate_ship(file)?;
        self.validate_datalink(file)?;
        self.validate_sun_sensor(file)?;
        self.validate_ins(file)?;
        self.validate_identification(file)?;
        self.validate_task_wiring(d, file)
    }

    /// Checks the flight condition `[aircraft]`: speed and pitch.
    fn validate_aircraft(&self, file: &str) -> Result<(), ConfigError> {
        let bad = invalid_in(file);
        let ac = &self.aircraft;
        let speed = ac.speed_m_s.unwrap_or(100.0);
        if !(speed.is_finite() && speed > 30.0 && speed < 400.0) {
            return Err(bad(
                "aircraft.speed_m_s".into(),
                format!("{speed} m/s is not a flight speed"),
                "use 30..400 m/s",
            ));
        }
        let pitch = ac.pitch_deg.unwrap_or(0.0);
        if !(pitch.is_finite() && pitch.abs() < 30.0) {
            return Err(bad(
                "aircraft.pitch_deg".into(),
                format!("{pitch}"),
                "use |pitch| < 30°",
            ));
        }
        Ok(())
    }

    /// Checks `[scenario]`: bank steps (in time order, within ±60°) and injected faults.
    fn validate_scenario(&self, file: &str) -> Result<(), ConfigError> {
        let bad = invalid_in(file);
        for (i, b) in self.scenario.bank_steps.iter().enumerate() {
            if !(b.at_s.is_finite() && b.at_s >= 0.0) {
                return Err(bad(
                    format!("scenario.bank_step[{i}].at_s"),
                    format!("{}", b.at_s),
                    "use a time ≥ 0 s",
                ));
            }
            if !(b.bank_deg.is_finite() && b.bank_deg.abs() <= 60.0) {
                return Err(bad(
                    format!("scenario.bank_step[{i}].bank_deg"),
                    format!("{}° is beyond ±60°", b.bank_deg),
                    "command |bank| ≤ 60°",
                ));
            }
            if i > 0 && b.at_s < self.scenario.bank_steps[i - 1].at_s {
                return Err(bad(
                    format!("scenario.bank_step[{i}].at_s"),
                    "steps are not in time order".into(),
                    "sort the bank steps by at_s",
                ));
            }
        }
        for (i, f) in self.scenario.faults.iter().enumerate() {
            if !(f.at_s.is_finite() && f.at_s >= 0.0) || f.count == 0 {
                return Err(bad(
                    format!("scenario.fault[{i}]"),
                    "at_s must be ≥ 0 and count ≥ 1".into(),
                    "fix at_s/count",
                ));
            }
        }
        Ok(())
    }

    /// Checks `[imu]`: the gyro model's noise σs and bias.
    fn validate_imu(&self, file: &str) -> Result<(), ConfigError> {
        let bad = invalid_in(file);
        let imu = &self.imu;
        for (k, v) in [
            ("imu.white_sigma_deg_s", imu.white_sigma_deg_s),
            ("imu.flicker_sigma_deg_s", imu.flicker_sigma_deg_s),
        ] {
            if !(v.is_finite() && (0.0..=50.0).contains(&v)) {
                return Err(bad(
                    k.into(),
                    format!("{v}"),
                    "use a σ between 0 and 50 °/s",
                ));
            }
        }
        if !(imu.bias_deg_s.is_finite() && imu.bias_deg_s.abs() <= 50.0) {
            return Err(bad(
                "imu.bias_deg_s".into(),
                format!("{}", imu.bias_deg_s),
                "use |bias| ≤ 50 °/s",
            ));
        }
        Ok(())
    }

    /// Checks `[gyro_filter]`: window, compensation and first-order time constant.
    fn validate_gyro_filter(&self, file: &str) -> Result<(), ConfigError> {
        let bad = invalid_in(file);
        let gf = &self.gyro_filter;
        if gf.window == 0 || gf.window > 1024 {
            return Err(bad(
                "gyro_filter.window".into(),
                format!("{}", gf.window),
                "use a window of 1..1024 samples",
            ));
        }
        if !(gf.compensation_k.is_finite()
            && gf.compensation_k >= 0.0
            && gf.sigma_deg_s.is_finite()
            && gf.sigma_deg_s >= 0.0)
        {
            return Err(bad(
                "gyro_filter.compensation_k".into(),
                "k and σ must be finite and ≥ 0".into(),
                "e.g. compensation_k = 1.0, sigma_deg_s = 0.46",
            ));
        }
        if !(gf.first_order_time_constant_s.is_finite()
            && gf.first_order_time_constant_s > 0.0
            && gf.first_order_time_constant_s < 10.0)
        {
            return Err(bad(
                "gyro_filter.first_order_time_constant_s".into(),
                format!("{}", gf.first_order_time_constant_s),
                "use 0 < T < 10 s",
            ));
        }
        Ok(())
    }

    /// Checks `[roll_autopilot]`: desired dynamics, command slew and disengage delay.
    fn validate_roll_autopilot(&self, file: &str) -> Result<(), ConfigError> {
        let bad = invalid_in(file);
        let ra = &self.roll_autopilot;
        for (k, v) in [
            ("roll_autopilot.t_gamma_s", ra.t_gamma_s),
            ("roll_autopilot.xi_gamma", ra.xi_gamma),
            ("roll_autopilot.t_integral_s", ra.t_integral_s),
            ("roll_autopilot.t_beta_s", ra.t_beta_s),
            ("roll_autopilot.xi_beta", ra.xi_beta),
            ("roll_autopilot.t_beta_integral_s", ra.t_beta_integral_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(
                    k.into(),
                    format!("{v} is not positive"),
                    "desired dynamics need positive time constants and damping",
                ));
            }
        }

        if !(ra.bank_command_rate_deg_s.is_finite() && ra.bank_command_rate_deg_s >= 0.0) {
            return Err(bad(
                "roll_autopilot.bank_command_rate_deg_s".into(),
                format!("{}", ra.bank_command_rate_deg_s),
                "use 0 (steps) or a positive slew rate in °/s",
            ));
        }
        if !(ra.disengage_after_ms.is_finite() && (0.0..=60_000.0).contains(&ra.disengage_after_ms))
        {
            return Err(bad(
                "roll_autopilot.disengage_after_ms".into(),
                format!("{}", ra.disengage_after_ms),
                "how long stale inputs are held before the autopilot disengages: 0 to 60000 ms",
            ));
        }
        Ok(())
    }

    /// Checks `[ship]`: speed, course and maneuvers (in time order).
    fn validate_ship(&self, file: &str) -> Result<(), ConfigError> {
        let bad = invalid_in(file);
        let sh = &self.ship;
        if !(sh.speed_m_s.is_finite() && (0.0..=30.0).contains(&sh.speed_m_s))
            || !sh.course_deg.is_finite()
        {
            return Err(bad(
                "ship.speed_m_s".into(),
                format!("{} m/s", sh.speed_m_s),
                "use 0..30 m/s and a finite course",
            ));
        }
        for (i, m) in sh.maneuvers.iter().enumerate() {
            if !(m.at_s.is_finite()
                && m.at_s >= 0.0
                && m.accel_m_s2.abs() <= 1.0
                && m.turn_rate_deg_s.abs() <= 5.0)
            {
                return Err(bad(
                    format!("ship.maneuver[{i}]"),
                    format!("{m:?}"),
                    "at_s ≥ 0, |accel| ≤ 1 m/s², |turn rate| ≤ 5 °/s",
                ));
            }
            if i > 0 && m.at_s < sh.maneuvers[i - 1].at_s {
                return Err(bad(
                    format!("ship.maneuver[{i}].at_s"),
                    "not in time order".into(),
                    "sort the maneuvers by at_s",
                ));
            }
        }
        Ok(())
    }

    /// Checks `[datalink]`: the message LSBs and the drop probability.
    fn validate_datalink(&self, file: &str) -> Result<(), ConfigError> {
        let bad = invalid_in(file);
        let dl = &self.datalink;
        for (k, v) in [
            ("datalink.position_lsb_m", dl.position_lsb_m),
            ("datalink.speed_lsb_m_s", dl.speed_lsb_m_s),
            ("datalink.course_lsb_deg", dl.course_lsb_deg),
            ("datalink.heave_lsb_m", dl.heave_lsb_m),
        ] {
            if !(v.is_finite() && v > 0.0 && v < 100.0) {
                return Err(bad(
                    k.into(),
                    format!("{v}"),
                    "use a positive least significant bit",
                ));
            }
        }
        if !(0.0..1.0).contains(&dl.drop_probability) {
            return Err(bad(
                "datalink.drop_probability".into(),
                format!("{}", dl.drop_probability),
                "use 0 ≤ p < 1",
            ));
        }
        Ok(())
    }

    /// Checks `[sun_sensor]`: noise, sun direction and detector failures.
    fn validate_sun_sensor(&self, file: &str) -> Result<(), ConfigError> {
        let bad = invalid_in(file);
        let ss = &self.sun_sensor;
        if !(ss.noise.is_finite() && ss.noise > 0.0 && ss.noise < 0.1)
            || !ss.rotation_deg_s.is_finite()
        {
            return Err(bad(
                "sun_sensor.noise".into(),
                format!("{}", ss.noise),
                "use 0 < σ/u_m < 0.1 and a finite rotation",
            ));
        }
        let norm = ss.sun.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(norm.is_finite() && norm > 1e-9) {
            return Err(bad(
                "sun_sensor.sun".into(),
                format!("{:?} is not a direction", ss.sun),
                "give a non-zero x, y, z",
            ));
        }
        for (i, f) in ss.failures.iter().enumerate() {
            if !(f.at_s.is_finite() && f.at_s >= 0.0) || f.detector == 0 || f.detector > 64 {
                return Err(bad(
                    format!("sun_sensor.failure[{i}]"),
                    format!("{f:?}"),
                    "at_s ≥ 0 and a detector number of the layout (1-based)",
                ));
            }
        }
        Ok(())
    }

    /// Checks `[ins]`: session size, sampling, baseline and measurement noise.
    fn validate_ins(&self, file: &str) -> Result<(), ConfigError> {
        let bad = invalid_in(file);
        let ins = &self.ins;
        if !(3..=64).contains(&ins.n)
            || !(ins.dt_s.is_finite() && ins.dt_s > 0.0)
            || !(ins.d_km.is_finite() && ins.d_km > 0.0)
        {
            return Err(bad(
                "ins".into(),
                format!("n = {}, dt_s = {}, d_km = {}", ins.n, ins.dt_s, ins.d_km),
                "use 3 ≤ n ≤ 64 and positive dt_s, d_km",
            ));
        }
        if !(ins.noise_rad.is_finite() && ins.noise_rad > 0.0)
            || !(0.0..1.0).contains(&ins.outlier_probability)
        {
            return Err(bad(
                "ins.noise_rad".into(),
                format!("{} / {}", ins.noise_rad, ins.outlier_probability),
                "positive noise and 0 ≤ outlier_probability < 1",
            ));
        }
        Ok(())
    }

    /// Checks `[identification]`: noise scale and samples per frame.
    fn validate_identification(&self, file: &str) -> Result<(), ConfigError> {
        let bad = invalid_in(file);
        if let Some(s) = self.identification.noise_scale {
            if !(s.is_finite() && s >= 0.0) {
                return Err(bad(
                    "identification.noise_scale".into(),
                    format!("{s}"),
                    "use a scale ≥ 0",
                ));
            }
        }
        if let Some(n) = self.identification.samples_per_frame {
            if !(1..=super::msg::FRAME_SAMPLES as u32).contains(&n) {
                return Err(bad(
                    "identification.samples_per_frame".into(),
                    format!("{n}"),
                    "a frame holds 1 to 32 samples",
                ));
            }
        }
        Ok(())
    }

    /// Checks the tasks of `d` against these settings: a datalink task runs at its channel's
    /// period, an identifier has a record to identify from.
    fn validate_task_wiring(&self, d: &Deployment, file: &str) -> Result<(), ConfigError> {
        let bad = invalid_in(file);
        for (si, s) in d.services.iter().enumerate() {
            for (ti, t) in s.tasks.iter().enumerate() {
                let tk = format!("service[{si}] ({}).task[{ti}] ({})", s.name, t.name);
                if t.kind == "ship-datalink" && t.period_us != self.datalink.channel.period_us() {
                    return Err(bad(
                        format!("{tk}.period_us"),
                        format!(
                            "{} µs, but the {:?} channel updates every {} µs",
                            t.period_us,
                            self.datalink.channel,
                            self.datalink.channel.period_us()
                        ),
                        "set the datalink task's period to its channel's update period",
                    ));
                }
                if t.kind == "identifier"
                    && !t.inputs.contains_key("record")
                    && self.identification.input.is_none()
                {
                    return Err(bad(
                        format!("{tk}.inputs"),
                        "no flight record to identify from".into(),
                        "wire `inputs = { record = \"longitudinal.record\" }` (a longitudinal-plant, a playback or a HIL source) or set [identification] input = \"FILE.csv\"",
                    ));
                }
            }
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AircraftRef {
    /// Aircraft file relative to the deployment file, or "embedded:heavy-transport".
    pub file: String,
    /// True airspeed of the flight condition, m/s (default: the aircraft file's own).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_m_s: Option<f64>,
    /// Pitch angle of the flight condition, deg (default: the aircraft file's own).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pitch_deg: Option<f64>,
}

impl Default for AircraftRef {
    fn default() -> Self {
        Self {
            file: EMBEDDED_AIRCRAFT.into(),
            speed_m_s: None,
            pitch_deg: None,
        }
    }
}

/// What the simulated flight does.
#[derive(Debug, Clone, Default, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Bank-angle commands: from `at_s` on, fly `bank_deg`.
    #[serde(default, rename = "bank_step")]
    pub bank_steps: Vec<BankStep>,
    /// Injected sensor faults (for robustness tests and demonstrations).
    #[serde(default, rename = "fault")]
    pub faults: Vec<FaultSpec>,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BankStep {
    pub at_s: f64,
    pub bank_deg: f64,
}

/// Replace `count` consecutive gyro samples from `at_s` on with a corrupted value.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    pub at_s: f64,
    pub kind: FaultKind,
    #[serde(default = "one")]
    pub count: u32,
}

fn one() -> u32 {
    1
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    Nan,
    PosInf,
    NegInf,
    OutOfRange,
}

/// MEMS gyro model (σ ≈ 0.46 °/s as in the MEMS paper).
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ImuSettings {
    #[serde(default = "default_white")]
    pub white_sigma_deg_s: f64,
    #[serde(default = "default_flicker")]
    pub flicker_sigma_deg_s: f64,
    #[serde(default)]
    pub bias_deg_s: f64,
}

fn default_white() -> f64 {
    0.46
}
fn default_flicker() -> f64 {
    0.05
}

impl Default for ImuSettings {
    fn default() -> Self {
        Self {
            white_sigma_deg_s: default_white(),
            flicker_sigma_deg_s: default_flicker(),
            bias_deg_s: 0.0,
        }
    }
}

/// The gyro filter: the MEMS paper's fixed-compensation filter (window N, Δσ = k·σ) or the
/// classical first-order ("two-link") filter it is compared with — interchangeable behind one
/// trait (`algo::mems_filter::RateFilter`).
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GyroFilterSettings {
    #[serde(default)]
    pub filter: FilterKind,
    /// Time constant of the first-order filter, s.
    #[serde(default = "default_fo_t")]
    pub first_order_time_constant_s: f64,
    #[serde(default = "default_window")]
    pub window: usize,
    /// k in Δσ = k·σ(N).
    #[serde(default = "default_k")]
    pub compensation_k: f64,
    /// σ of the input noise the compensation is scaled by, °/s.
    #[serde(default = "default_white")]
    pub sigma_deg_s: f64,
}

fn default_window() -> usize {
    65
}
fn default_fo_t() -> f64 {
    0.0028
}

#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum FilterKind {
    #[default]
    FixedCompensation,
    FirstOrder,
}
fn default_k() -> f64 {
    1.0
}

impl Default for GyroFilterSettings {
    fn default() -> Self {
        Self {
            filter: FilterKind::FixedCompensation,
            first_order_time_constant_s: default_fo_t(),
            window: default_window(),
            compensation_k: default_k(),
            sigma_deg_s: default_white(),
        }
    }
}

/// Desired roll dynamics of the PID-P law (eq. 27, 38 of the roll paper) and of the astatic
/// zero-sideslip rudder loop (eq. 41, 47).
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RollAutopilotSettings {
    #[serde(default = "default_tg")]
    pub t_gamma_s: f64,
    #[serde(default = "default_xi")]
    pub xi_gamma: f64,
    #[serde(default = "default_ti")]
    pub t_integral_s: f64,
    /// Fly the zero-sideslip rudder loop (false = rudder held at 0, roll law only).
    #[serde(default = "skybus::config::yes")]
    pub sideslip_loop: bool,
    #[serde(default = "default_tb")]
    pub t_beta_s: f64,
    #[serde(default = "default_xi")]
    pub xi_beta: f64,
    #[serde(default = "default_tbi")]
    pub t_beta_integral_s: f64,
    /// Slew limit of the bank command, °/s (0 = fly the scenario's steps as steps). A command
    /// model keeps a large step from driving the ailerons into their rate limit, where the
    /// astatic loop's integrator winds a slow tail into the capture.
    #[serde(default)]
    pub bank_command_rate_deg_s: f64,
    /// How the rudder law stays out of a coordinated turn: "none" (law 42), "turn-rate" (law 50,
    /// sign of 49 corrected) or "full" (50 plus the turn-trim and roll-rate feed-forward).
    #[serde(default)]
    pub decoupling: DecouplingMode,
    /// The degraded mode: inputs stale for longer than this, ms, and the autopilot disengages
    /// (flag DISENGAGED on its commands) and rolls the wings level on its dead-reckoned state;
    /// shorter outages (a restart) hold the last command.
    #[serde(default = "default_disengage_after_ms")]
    pub disengage_after_ms: f64,
    /// Re-engage (fly the bank command again) once the inputs are fresh; false: stay
    /// disengaged, wings level, for the rest of the run.
    #[serde(default = "skybus::config::yes")]
    pub reengage: bool,
}

fn default_disengage_after_ms() -> f64 {
    250.0
}

#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum DecouplingMode {
    None,
    TurnRate,
    #[default]
    Full,
}

fn default_tb() -> f64 {
    1.5
}
fn default_tbi() -> f64 {
    2.0
}

fn default_tg() -> f64 {
    1.0
}
fn default_xi() -> f64 {
    0.85
}
fn default_ti() -> f64 {
    3.5
}

impl Default for RollAutopilotSettings {
    fn default() -> Self {
        Self {
            t_gamma_s: default_tg(),
            xi_gamma: default_xi(),
            t_integral_s: default_ti(),
            sideslip_loop: true,
            t_beta_s: default_tb(),
            xi_beta: default_xi(),
            t_beta_integral_s: default_tbi(),
            decoupling: DecouplingMode::Full,
            bank_command_rate_deg_s: 0.0,
            disengage_after_ms: default_disengage_after_ms(),
            reengage: true,
        }
    }
}

/// The maneuvering ship (datalink paper).
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ShipSettings {
    #[serde(default = "default_ship_speed")]
    pub speed_m_s: f64,
    #[serde(default)]
    pub course_deg: f64,
    #[serde(default)]
    pub sea_state: SeaStateKind,
    /// Maneuver schedule: from `at_s` on, accelerate at `accel_m_s2` and turn at `turn_rate_deg_s`.
    #[serde(default, rename = "maneuver")]
    pub maneuvers: Vec<crate::sim::ship::ManeuverStep>,
}

fn default_ship_speed() -> f64 {
    8.0
}

impl Default for ShipSettings {
    fn default() -> Self {
        Self {
            speed_m_s: default_ship_speed(),
            course_deg: 0.0,
            sea_state: SeaStateKind::Moderate,
            maneuvers: Vec::new(),
        }
    }
}

#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum SeaStateKind {
    Calm,
    #[default]
    Moderate,
}

/// The datalink channel. Its update period is the `ship-datalink` task's period and its
/// transport delay is that task's deadline (LET): an update measured at release t is visible to
/// the aircraft from t + deadline.
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DatalinkSettings {
    /// "mls" (auxiliary data, 0.6 s) or "rsbn" (36 s): checked against the task's period.
    #[serde(default)]
    pub channel: Channel,
    /// Least significant bits of the message format.
    #[serde(default = "default_lsb_pos")]
    pub position_lsb_m: f64,
    #[serde(default = "default_lsb_speed")]
    pub speed_lsb_m_s: f64,
    #[serde(default = "default_lsb_course")]
    pub course_lsb_deg: f64,
    #[serde(default = "default_lsb_pos")]
    pub heave_lsb_m: f64,
    /// Probability that an update is lost (seeded).
    #[serde(default)]
    pub drop_probability: f64,
    /// Send the ship's acceleration and turn rate too.
    #[serde(default)]
    pub transmit_maneuver: bool,
    /// Corrupted updates for robustness runs.
    #[serde(default, rename = "fault")]
    pub faults: Vec<DatalinkFault>,
}

fn default_lsb_pos() -> f64 {
    0.01
}
fn default_lsb_speed() -> f64 {
    0.01
}
fn default_lsb_course() -> f64 {
    0.01
}

impl Default for DatalinkSettings {
    fn default() -> Self {
        Self {
            channel: Channel::Mls,
            position_lsb_m: default_lsb_pos(),
            speed_lsb_m_s: default_lsb_speed(),
            course_lsb_deg: default_lsb_course(),
            heave_lsb_m: default_lsb_pos(),
            drop_probability: 0.0,
            transmit_maneuver: false,
            faults: Vec::new(),
        }
    }
}

#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum Channel {
    #[default]
    Mls,
    Rsbn,
}

impl Channel {
    /// The channel's update period, µs (paper: RSBN 36 s, MLS auxiliary data 0.6 s).
    pub fn period_us(self) -> u64 {
        match self {
            Channel::Mls => 600_000,
            Channel::Rsbn => 36_000_000,
        }
    }
}

/// Replace the update sent at the first release at or after `at_s`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DatalinkFault {
    pub at_s: f64,
    pub kind: DatalinkFaultKind,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum DatalinkFaultKind {
    /// NaN position: the bus rejects it.
    Nan,
    /// Position 1 km off: the predictor rejects it as an impossible jump.
    Jump,
}

/// The simulated pyro-detector sun sensor (sun-sensor paper), the paper's 13-detector layout.
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SunSensorSettings {
    /// Detector layout file, relative to the deployment file (default: the paper's 13-detector
    /// hemisphere, `config/sun-sensor-13.toml`).
    #[serde(default)]
    pub layout: Option<String>,
    /// Detector noise σ/u_m.
    #[serde(default = "default_sun_noise")]
    pub noise: f64,
    /// Sun direction at t = 0, body axes (normalised on use).
    #[serde(default = "default_sun_dir")]
    pub sun: [f64; 3],
    /// The sun turns about the hemisphere's axis (body y) at this rate, °/s.
    #[serde(default = "default_sun_rate")]
    pub rotation_deg_s: f64,
    #[serde(default, rename = "failure")]
    pub failures: Vec<SunFailure>,
}

fn default_sun_noise() -> f64 {
    0.001
}
fn default_sun_dir() -> [f64; 3] {
    [0.2, 0.959, 0.2]
}
fn default_sun_rate() -> f64 {
    3.0
}

impl Default for SunSensorSettings {
    fn default() -> Self {
        Self {
            layout: None,
            noise: default_sun_noise(),
            sun: default_sun_dir(),
            rotation_deg_s: default_sun_rate(),
            failures: Vec::new(),
        }
    }
}

/// From `at_s` on, detector `detector` (1-based) fails.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SunFailure {
    pub at_s: f64,
    pub detector: usize,
    pub kind: SunFailureKind,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum SunFailureKind {
    /// Output 0 (the paper's failure).
    Dark,
    /// Output stuck at full scale.
    Stuck,
    /// Output biased by +20σ.
    Bias,
}

/// Astro corrections of the INS and their session processing (INS paper).
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct InsSettings {
    /// Measurements per session (paper: 14).
    #[serde(default = "default_ins_n")]
    pub n: usize,
    /// Scenario time between corrections, s (paper: 60). The ins-corrector task's period sets
    /// how fast scenario time runs: one correction per release.
    #[serde(default = "default_ins_dt")]
    pub dt_s: f64,
    /// D of the jump threshold D/6370, km.
    #[serde(default = "default_ins_d")]
    pub d_km: f64,
    /// Simulated astro sensor: white noise σ, rad; gross-failure probability.
    #[serde(default = "default_ins_noise")]
    pub noise_rad: f64,
    #[serde(default = "default_ins_outliers")]
    pub outlier_probability: f64,
}

fn default_ins_n() -> usize {
    14
}
fn default_ins_dt() -> f64 {
    60.0
}
fn default_ins_d() -> f64 {
    1.0
}
fn default_ins_noise() -> f64 {
    2.0e-5
}
fn default_ins_outliers() -> f64 {
    0.05
}

impl Default for InsSettings {
    fn default() -> Self {
        Self {
            n: default_ins_n(),
            dt_s: default_ins_dt(),
            d_km: default_ins_d(),
            noise_rad: default_ins_noise(),
            outlier_probability: default_ins_outliers(),
        }
    }
}

/// The background identification of longitudinal dynamics (identification paper).
#[derive(Debug, Clone, Default, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct IdentificationSettings {
    /// Recorded flight data, CSV `t_s,x1,x2,x3,x4,u`, relative to the deployment file, for an
    /// identifier whose `record` input is not wired.
    #[serde(default)]
    pub input: Option<String>,
    /// Scale of the paper's measurement noise (default 1): the `longitudinal-plant` adds it to
    /// the flight test, and the identifier weighs the record by it.
    #[serde(default)]
    pub noise_scale: Option<f64>,
    /// Samples of the flight test the `longitudinal-plant` flies per release, 1..=32 (default
    /// 32): with the model's 50 ms samples and a 50 ms period, 1 flies it in real time and 32
    /// plays it 32× faster, so a 20 s run holds the whole 240 s record.
    #[serde(default)]
    pub samples_per_frame: Option<u32>,
}

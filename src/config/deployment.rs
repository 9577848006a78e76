//! The deployment file's schema and its validation.

use super::catalog::Catalog;
use super::ConfigError;
use crate::msg::{MessageLayout, MsgKind};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};

/// `aircraft.file` value that selects the aircraft compiled into the binary.
pub const EMBEDDED_AIRCRAFT: &str = "embedded:heavy-transport";

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Deployment {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// CPU ids the deployment may use; tasks are pinned to these.
    pub cores: Vec<usize>,
    /// Logical duration of a run, s (a run ends by itself at this logical time).
    pub duration_s: f64,
    /// Seed of every simulator's random generator.
    pub seed: u64,
    /// Every period and offset is a multiple of this, so the hyperperiod is finite, µs.
    #[serde(default = "default_tick")]
    pub base_tick_us: u64,
    #[serde(default)]
    pub exec: ExecSettings,
    /// The aircraft the flight bundle's kinds fly (default: the embedded heavy transport).
    #[serde(default)]
    pub aircraft: AircraftRef,
    #[serde(default)]
    pub scenario: Scenario,
    #[serde(default)]
    pub imu: ImuSettings,
    #[serde(default)]
    pub gyro_filter: GyroFilterSettings,
    #[serde(default)]
    pub roll_autopilot: RollAutopilotSettings,
    #[serde(default)]
    pub ship: ShipSettings,
    #[serde(default)]
    pub datalink: DatalinkSettings,
    #[serde(default)]
    pub sun_sensor: SunSensorSettings,
    #[serde(default)]
    pub ins: InsSettings,
    #[serde(default)]
    pub identification: IdentificationSettings,
    #[serde(rename = "service")]
    pub services: Vec<ServiceSpec>,
    /// Participants skybus does not start (a Python console, a C tool): what they write and read.
    #[serde(rename = "external", default)]
    pub externals: Vec<ExternalSpec>,
    /// Processes the launcher starts, supervises and stops beside the services (a simulator
    /// bridge, a device emulator): not tasks, not scheduled, not on the bus.
    #[serde(rename = "helper", default)]
    pub helpers: Vec<HelperSpec>,
    #[serde(rename = "chain", default)]
    pub chains: Vec<ChainSpec>,
    #[serde(default)]
    pub record: RecordSpec,
}

fn default_tick() -> u64 {
    100
}

/// How the executor may use the machine.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExecSettings {
    /// `auto`: use SCHED_FIFO/affinity/mlock when permitted, else warn once and run anyway;
    /// `require`: refuse to run without them; `off`: never try (report says not real-time).
    #[serde(default)]
    pub realtime: RealtimeMode,
    /// Sleep until release − margin, then spin (0 = pure sleep), µs.
    #[serde(default)]
    pub spin_margin_us: u64,
    /// `mlockall` the service processes.
    #[serde(default = "yes")]
    pub lock_memory: bool,
    /// SCHED_FIFO priority band handed out rate-monotonically, highest first.
    #[serde(default = "default_prio_high")]
    pub priority_highest: i32,
    #[serde(default = "default_prio_low")]
    pub priority_lowest: i32,
    /// Delay between all services being ready and the logical epoch, ms.
    #[serde(default = "default_start_delay")]
    pub start_delay_ms: u64,
    /// Keep the deployment's cores from halting when idle: one SCHED_IDLE busy thread per core
    /// (the user-space equivalent of the kernel's `idle=poll`). On a VM an idle vCPU halts and its
    /// wake-up dominates release jitter; a SCHED_IDLE thread yields to everything else at once.
    #[serde(default)]
    pub keep_awake: bool,
}

fn yes() -> bool {
    true
}
fn default_prio_high() -> i32 {
    80
}
fn default_prio_low() -> i32 {
    40
}
fn default_start_delay() -> u64 {
    200
}

impl Default for ExecSettings {
    fn default() -> Self {
        Self {
            realtime: RealtimeMode::Auto,
            spin_margin_us: 0,
            lock_memory: true,
            priority_highest: default_prio_high(),
            priority_lowest: default_prio_low(),
            start_delay_ms: default_start_delay(),
            keep_awake: false,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RealtimeMode {
    #[default]
    Auto,
    Require,
    Off,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AircraftRef {
    /// Aircraft file relative to the deployment file, or "embedded:heavy-transport".
    pub file: String,
    /// True airspeed of the flight condition, m/s.
    #[serde(default = "default_speed")]
    pub speed_m_s: f64,
    /// Pitch angle of the flight condition, deg.
    #[serde(default)]
    pub pitch_deg: f64,
}

fn default_speed() -> f64 {
    100.0
}

impl Default for AircraftRef {
    fn default() -> Self {
        Self {
            file: super::EMBEDDED_AIRCRAFT.into(),
            speed_m_s: default_speed(),
            pitch_deg: 0.0,
        }
    }
}

/// What the simulated flight does.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Bank-angle commands: from `at_s` on, fly `bank_deg`.
    #[serde(default, rename = "bank_step")]
    pub bank_steps: Vec<BankStep>,
    /// Injected sensor faults (for robustness tests and demonstrations).
    #[serde(default, rename = "fault")]
    pub faults: Vec<FaultSpec>,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BankStep {
    pub at_s: f64,
    pub bank_deg: f64,
}

/// Replace `count` consecutive gyro samples from `at_s` on with a corrupted value.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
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

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    Nan,
    PosInf,
    NegInf,
    OutOfRange,
}

/// MEMS gyro model (σ ≈ 0.46 °/s as in the MEMS paper).
#[derive(Debug, Clone, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Serialize, Deserialize)]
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

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RollAutopilotSettings {
    #[serde(default = "default_tg")]
    pub t_gamma_s: f64,
    #[serde(default = "default_xi")]
    pub xi_gamma: f64,
    #[serde(default = "default_ti")]
    pub t_integral_s: f64,
    /// Fly the zero-sideslip rudder loop (false = rudder held at 0, roll law only).
    #[serde(default = "yes")]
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
    #[serde(default = "yes")]
    pub reengage: bool,
}

fn default_disengage_after_ms() -> f64 {
    250.0
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Serialize, Deserialize)]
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

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SeaStateKind {
    Calm,
    #[default]
    Moderate,
}

/// The datalink channel. Its update period is the `ship-datalink` task's period and its
/// transport delay is that task's deadline (LET): an update measured at release t is visible to
/// the aircraft from t + deadline.
#[derive(Debug, Clone, Serialize, Deserialize)]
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

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatalinkFault {
    pub at_s: f64,
    pub kind: DatalinkFaultKind,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DatalinkFaultKind {
    /// NaN position: the bus rejects it.
    Nan,
    /// Position 1 km off: the predictor rejects it as an impossible jump.
    Jump,
}

/// The simulated pyro-detector sun sensor (sun-sensor paper), the paper's 13-detector layout.
#[derive(Debug, Clone, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SunFailure {
    pub at_s: f64,
    pub detector: usize,
    pub kind: SunFailureKind,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IdentificationSettings {
    /// Recorded flight data, CSV `t_s,x1,x2,x3,x4,u`, relative to the deployment file (default:
    /// a seeded simulated record of the Tu-154B-like model).
    #[serde(default)]
    pub input: Option<String>,
    /// Scale of the paper's measurement noise for the simulated record (default 1).
    #[serde(default)]
    pub noise_scale: Option<f64>,
}

/// One service process.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServiceSpec {
    pub name: String,
    #[serde(default)]
    pub restart: RestartPolicy,
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    #[serde(default = "default_backoff")]
    pub backoff_ms: u64,
    /// The binary that runs this service: a path relative to the deployment file, a bare name
    /// found beside `skybus`, or (omitted) `skybus-<kind of its first task>`.
    #[serde(default)]
    pub binary: Option<String>,
    /// What the launcher does when a task of this service stops releasing (hung, stopped, dead
    /// in a loop) or keeps missing its deadline: `restart` (kill it; the restart policy
    /// decides, with its backoff and limit) or `fail` (kill it, never restart: its consumers
    /// stay in their degraded mode).
    #[serde(default)]
    pub on_unhealthy: UnhealthyAction,
    /// No release for this long means hung (default, per task: three periods + 100 ms, at
    /// least 500 ms, so a platform stall is never taken for a hang).
    #[serde(default)]
    pub heartbeat_timeout_ms: Option<u64>,
    /// This many of the task's own deadline misses in a row mean overrunning (0, the default:
    /// not checked). Misses during a platform stall, and in an incarnation's first ten
    /// releases, do not count.
    #[serde(default)]
    pub max_consecutive_misses: u64,
    /// Services of the same lane group are replicas (COM/MON lanes): the same kinds, periods,
    /// offsets and deadlines, task for task, each writing its own topics. A restarted replica
    /// takes its state from a sibling's checkpoint of the release just before its first, and so
    /// computes bit for bit what the siblings compute from there on.
    #[serde(default)]
    pub lane_group: Option<String>,
    #[serde(rename = "task")]
    pub tasks: Vec<TaskSpec>,
}

/// See [`ServiceSpec::on_unhealthy`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum UnhealthyAction {
    #[default]
    Restart,
    Fail,
}

impl ServiceSpec {
    /// How long without a release of a task of period `period_us` means it is hung, ns.
    pub fn heartbeat_timeout_ns(&self, period_us: u64) -> u64 {
        match self.heartbeat_timeout_ms {
            Some(ms) => ms * 1_000_000,
            None => (3 * period_us * 1000 + 100_000_000).max(500_000_000),
        }
    }
}

fn default_max_restarts() -> u32 {
    3
}
fn default_backoff() -> u64 {
    100
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    Never,
    #[default]
    OnFailure,
    Always,
}

/// One periodic task.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    pub name: String,
    /// A kind from the deployment's catalog (built-in, or described by the service's binary).
    pub kind: String,
    pub period_us: u64,
    /// Relative deadline = logical execution time: outputs become visible at release + deadline.
    /// Defaults to the period.
    #[serde(default)]
    pub deadline_us: Option<u64>,
    /// Worst-case execution-time budget used by the response-time analysis.
    pub wcet_us: u64,
    #[serde(default)]
    pub offset_us: u64,
    /// CPU id; omitted = let the partitioner choose.
    #[serde(default)]
    pub core: Option<usize>,
    /// Port name → topic name.
    #[serde(default)]
    pub inputs: BTreeMap<String, String>,
    #[serde(default)]
    pub outputs: BTreeMap<String, String>,
    /// `periodic` (SCHED_FIFO, in the response-time analysis) or `background` (SCHED_OTHER at
    /// low priority, outside the analysis: long computations that must never hold a core).
    #[serde(default)]
    pub class: TaskClass,
    /// Parameters for the task's kind (`[service.task.params]`), handed to its constructor.
    #[serde(default)]
    pub params: Option<toml::Table>,
}

/// A task's scheduling class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskClass {
    /// Released at SCHED_FIFO with a rate-monotonic priority; its WCET is in the analysis.
    #[default]
    Periodic,
    /// Released on its period at SCHED_OTHER (nice 10): it takes whatever the periodic tasks
    /// leave, never delays them, and is not in the analysis. Its outputs still carry
    /// release + deadline, so a background task that finishes late is a counted miss.
    Background,
}

impl TaskSpec {
    pub fn is_background(&self) -> bool {
        self.class == TaskClass::Background
    }

    pub fn deadline_us(&self) -> u64 {
        self.deadline_us.unwrap_or(self.period_us)
    }
}

/// A participant that joins the running deployment through `connect.json` (not launched, not
/// lockstepped). Its written topics obey the single-writer rule like any task's; since it
/// cannot know the logical timeline, its samples are stamped where they are consumed.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExternalSpec {
    pub name: String,
    /// Topic → message type name (`skybus.BankCommand.v1`, or a type some binary declares).
    #[serde(default)]
    pub writes: BTreeMap<String, String>,
    /// Topics it reads (checked to exist).
    #[serde(default)]
    pub reads: Vec<String>,
    /// A written topic is stale when no sample arrived for this long (its consumers hold).
    #[serde(default = "default_external_stale_ms")]
    pub stale_after_ms: u64,
}

fn default_external_stale_ms() -> u64 {
    1000
}

/// An end-to-end chain: latency from the first topic's sensor origin to the consumption of the
/// last topic's samples.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChainSpec {
    pub name: String,
    pub topics: Vec<String>,
    /// The chain starts on another box: its first topic arrives through a gateway that keeps
    /// the remote logical and origin times, so its data age is not this box's timeline to
    /// compute (no analytical interval; the measured latency spans both boxes).
    #[serde(default)]
    pub remote: bool,
}

/// A helper process: `command` is run as is, after replacing `{python}` (the Python with the
/// project's packages), `{dir}` (the deployment file's directory), `{aircraft}` (the aircraft
/// file) and `{out}` (the run directory) in each argument.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HelperSpec {
    pub name: String,
    pub command: Vec<String>,
    #[serde(default = "never")]
    pub restart: RestartPolicy,
    /// The services start only once the helper has printed a line starting with this.
    #[serde(default)]
    pub ready: Option<String>,
    #[serde(default = "default_ready_timeout")]
    pub ready_timeout_ms: u64,
}

fn never() -> RestartPolicy {
    RestartPolicy::Never
}

fn default_ready_timeout() -> u64 {
    30_000
}

/// Topics the launcher records to `DIR/record/<topic>.csv`.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordSpec {
    #[serde(default)]
    pub topics: Vec<String>,
}

/// A topic as the validated wiring sees it.
#[derive(Debug, Clone)]
pub struct TopicInfo {
    pub name: String,
    /// The message type: its type name and layout.
    pub layout: MessageLayout,
    /// The built-in message kind of that type, if it is one (recording, flight scoring).
    pub msg: Option<MsgKind>,
    /// (service, task) of the writer; ("external", name) for a foreign participant.
    pub writer: (String, String),
    /// Written by an external participant: consumers stamp its samples on receipt.
    pub external: bool,
    pub writer_period_us: u64,
    pub readers: Vec<(String, String)>,
}

impl Deployment {
    /// Parses and validates deployment text; `origin` names the file in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let d: Deployment = toml::from_str(text).map_err(|e| ConfigError::Parse {
            file: origin.into(),
            message: e.to_string(),
        })?;
        d.validate(origin)?;
        Ok(d)
    }

    /// The deployment's flight condition: straight flight at its speed and pitch, the aircraft
    /// file's air density.
    pub fn flight_condition(
        &self,
        file: &crate::sim::aircraft::AircraftFile,
    ) -> crate::sim::aircraft::FlightCondition {
        let mut cond = file.flight_condition();
        cond.speed_m_s = self.aircraft.speed_m_s;
        cond.pitch_rad = self.aircraft.pitch_deg.to_radians();
        cond.bank_rad = 0.0;
        cond
    }

    pub fn duration_ns(&self) -> u64 {
        (self.duration_s * 1e9).round() as u64
    }

    /// Every task with its service, in file order.
    pub fn tasks(&self) -> impl Iterator<Item = (&ServiceSpec, &TaskSpec)> {
        self.services
            .iter()
            .flat_map(|s| s.tasks.iter().map(move |t| (s, t)))
    }

    pub fn find_task(&self, service: &str, task: &str) -> Option<&TaskSpec> {
        self.services
            .iter()
            .find(|s| s.name == service)?
            .tasks
            .iter()
            .find(|t| t.name == task)
    }

    /// The topic table (writer, readers, type). Only valid after [`Deployment::validate_wiring`]
    /// with the same catalog.
    pub fn topics(&self, catalog: &Catalog) -> BTreeMap<String, TopicInfo> {
        let mut topics = BTreeMap::new();
        let ports = |t: &TaskSpec| catalog.ports_of(t).unwrap_or_default();
        for (s, t) in self.tasks() {
            for p in ports(t).iter().filter(|p| !p.is_input()) {
                if let Some(topic) = t.outputs.get(&p.name) {
                    topics.insert(
                        topic.clone(),
                        TopicInfo {
                            name: topic.clone(),
                            layout: p.layout.clone(),
                            msg: MsgKind::from_type_name(&p.layout.type_name),
                            writer: (s.name.clone(), t.name.clone()),
                            external: false,
                            writer_period_us: p.stale_after_us.unwrap_or(t.period_us),
                            readers: Vec::new(),
                        },
                    );
                }
            }
        }
        for e in &self.externals {
            for (topic, type_name) in &e.writes {
                if let Some(layout) = catalog.layout_of(type_name) {
                    topics.insert(
                        topic.clone(),
                        TopicInfo {
                            name: topic.clone(),
                            msg: MsgKind::from_type_name(type_name),
                            layout,
                            writer: ("external".into(), e.name.clone()),
                            external: true,
                            // The stale threshold its readers use.
                            writer_period_us: e.stale_after_ms * 1000,
                            readers: Vec::new(),
                        },
                    );
                }
            }
        }
        for (s, t) in self.tasks() {
            for p in ports(t).iter().filter(|p| p.is_input()) {
                if let Some(info) = t.inputs.get(&p.name).and_then(|tp| topics.get_mut(tp)) {
                    info.readers.push((s.name.clone(), t.name.clone()));
                }
            }
        }
        topics
    }

    /// Checks everything that can be checked without starting anything.
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let bad = |key: String, problem: String, fix: &str| ConfigError::Invalid {
            file: file.into(),
            key,
            problem,
            fix: fix.into(),
        };
        if self.name.trim().is_empty() {
            return Err(bad(
                "name".into(),
                "is empty".into(),
                "give the deployment a name",
            ));
        }
        if self.cores.is_empty() {
            return Err(bad(
                "cores".into(),
                "is empty".into(),
                "list the CPU ids to use, e.g. cores = [0, 1]",
            ));
        }
        for (i, h) in self.helpers.iter().enumerate() {
            let hk = format!("helper[{i}] ({})", h.name);
            if h.name.trim().is_empty() || self.helpers[..i].iter().any(|o| o.name == h.name) {
                return Err(bad(
                    format!("{hk}.name"),
                    "empty or duplicate name".into(),
                    "give every helper its own name",
                ));
            }
            if h.command.is_empty() || h.command[0].trim().is_empty() {
                return Err(bad(
                    format!("{hk}.command"),
                    "is empty".into(),
                    "give the program and its arguments, e.g. [\"{python}\", \"bridge.py\"]",
                ));
            }
        }
        let online = online_cpus();
        for (i, &c) in self.cores.iter().enumerate() {
            if c >= online {
                return Err(bad(
                    format!("cores[{i}]"),
                    format!(
                        "CPU {c} does not exist (this machine has CPUs 0..{})",
                        online - 1
                    ),
                    "use CPU ids below the number of online CPUs",
                ));
            }
            if self.cores[..i].contains(&c) {
                return Err(bad(
                    format!("cores[{i}]"),
                    format!("CPU {c} listed twice"),
                    "list each CPU once",
                ));
            }
        }
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 86_400.0) {
            return Err(bad(
                "duration_s".into(),
                format!("{} is not a duration", self.duration_s),
                "give a positive number of seconds (at most one day)",
            ));
        }
        if self.base_tick_us == 0 {
            return Err(bad(
                "base_tick_us".into(),
                "is 0".into(),
                "use a positive tick, e.g. 100",
            ));
        }
        let e = &self.exec;
        if !(1..=99).contains(&e.priority_lowest)
            || !(1..=99).contains(&e.priority_highest)
            || e.priority_lowest > e.priority_highest
        {
            return Err(bad(
                "exec.priority_highest".into(),
                format!(
                    "band {}..{} is not a SCHED_FIFO band",
                    e.priority_highest, e.priority_lowest
                ),
                "use 1 ≤ priority_lowest ≤ priority_highest ≤ 99",
            ));
        }
        if !(100..=10_000).contains(&e.start_delay_ms) {
            return Err(bad(
                "exec.start_delay_ms".into(),
                format!("{} ms", e.start_delay_ms),
                "use 100..10000 ms (services warm up 50 ms before the epoch)",
            ));
        }
        if e.spin_margin_us > 1000 {
            return Err(bad(
                "exec.spin_margin_us".into(),
                format!("{} µs of spinning per release", e.spin_margin_us),
                "use at most 1000 µs",
            ));
        }
        let ac = &self.aircraft;
        if !(ac.speed_m_s.is_finite() && ac.speed_m_s > 30.0 && ac.speed_m_s < 400.0) {
            return Err(bad(
                "aircraft.speed_m_s".into(),
                format!("{} m/s is not a flight speed", ac.speed_m_s),
                "use 30..400 m/s",
            ));
        }
        if !(ac.pitch_deg.is_finite() && ac.pitch_deg.abs() < 30.0) {
            return Err(bad(
                "aircraft.pitch_deg".into(),
                format!("{}", ac.pitch_deg),
                "use |pitch| < 30°",
            ));
        }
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
        if let Some(s) = self.identification.noise_scale {
            if !(s.is_finite() && s >= 0.0) {
                return Err(bad(
                    "identification.noise_scale".into(),
                    format!("{s}"),
                    "use a scale ≥ 0",
                ));
            }
        }
        // Services and tasks.
        if self.services.is_empty() {
            return Err(bad(
                "service".into(),
                "no services".into(),
                "add at least one [[service]]",
            ));
        }
        let mut task_names = HashMap::new();
        for (si, s) in self.services.iter().enumerate() {
            let sk = format!("service[{si}] ({})", s.name);
            if s.name.is_empty()
                || !s
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            {
                return Err(bad(
                    format!("{sk}.name"),
                    format!("`{}` is not a name", s.name),
                    "use letters, digits, '-' and '_'",
                ));
            }
            if let Some(g) = &s.lane_group {
                if let Some(first) = self.services[..si]
                    .iter()
                    .find(|o| o.lane_group.as_ref() == Some(g))
                {
                    let same = first.tasks.len() == s.tasks.len()
                        && first.tasks.iter().zip(&s.tasks).all(|(a, b)| {
                            a.kind == b.kind
                                && a.period_us == b.period_us
                                && a.offset_us == b.offset_us
                                && a.deadline_us() == b.deadline_us()
                                && a.is_background() == b.is_background()
                        });
                    if !same {
                        return Err(bad(
                            format!("{sk}.lane_group"),
                            format!("`{}` is in lane group `{g}` with `{}`, but its tasks differ in kind, period, offset or deadline", s.name, first.name),
                            "give every lane of a group the same tasks, task for task",
                        ));
                    }
                }
            }
            if s.heartbeat_timeout_ms
                .is_some_and(|ms| !(10..=3_600_000).contains(&ms))
            {
                return Err(bad(
                    format!("{sk}.heartbeat_timeout_ms"),
                    format!("{} ms", s.heartbeat_timeout_ms.unwrap_or(0)),
                    "give 10 … 3600000 ms (or leave it out: three periods + 100 ms, at least 500 ms)",
                ));
            }
            if self.services[..si].iter().any(|o| o.name == s.name) {
                return Err(bad(
                    format!("{sk}.name"),
                    "duplicate service name".into(),
                    "give every service its own name",
                ));
            }
            if s.tasks.is_empty() {
                return Err(bad(
                    format!("{sk}.task"),
                    "service has no tasks".into(),
                    "add a [[service.task]]",
                ));
            }
            for (ti, t) in s.tasks.iter().enumerate() {
                let tk = format!("{sk}.task[{ti}] ({})", t.name);
                if t.name.is_empty()
                    || !t
                        .name
                        .chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
                {
                    return Err(bad(
                        format!("{tk}.name"),
                        format!("`{}` is not a name", t.name),
                        "use letters, digits, '-' and '_'",
                    ));
                }
                if let Some(prev) = task_names.insert(t.name.clone(), s.name.clone()) {
                    return Err(bad(
                        format!("{tk}.name"),
                        format!("task name already used in service `{prev}`"),
                        "task names are unique in a deployment",
                    ));
                }
                if t.period_us == 0 {
                    return Err(bad(
                        format!("{tk}.period_us"),
                        "period 0".into(),
                        "use a positive period",
                    ));
                }
                if t.period_us % self.base_tick_us != 0 || t.offset_us % self.base_tick_us != 0 {
                    return Err(bad(
                        format!("{tk}.period_us"),
                        format!(
                            "period {} µs / offset {} µs are not multiples of base_tick_us = {}",
                            t.period_us, t.offset_us, self.base_tick_us
                        ),
                        "make periods and offsets multiples of the base tick",
                    ));
                }
                let d = t.deadline_us();
                if d == 0 {
                    return Err(bad(
                        format!("{tk}.deadline_us"),
                        "deadline 0".into(),
                        "use a positive deadline",
                    ));
                }
                if d > t.period_us {
                    return Err(bad(format!("{tk}.deadline_us"), format!("deadline {d} µs > period {} µs", t.period_us), "skybus uses constrained deadlines (deadline ≤ period); lengthen the period or shorten the deadline"));
                }
                if t.wcet_us == 0 || t.wcet_us > d {
                    return Err(bad(
                        format!("{tk}.wcet_us"),
                        format!(
                            "WCET budget {} µs is 0 or exceeds the deadline {d} µs",
                            t.wcet_us
                        ),
                        "give a measured WCET budget ≤ deadline",
                    ));
                }
                if t.offset_us >= t.period_us {
                    return Err(bad(
                        format!("{tk}.offset_us"),
                        format!("offset {} µs ≥ period {} µs", t.offset_us, t.period_us),
                        "use an offset smaller than the period",
                    ));
                }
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
                if let Some(c) = t.core {
                    if !self.cores.contains(&c) {
                        return Err(bad(
                            format!("{tk}.core"),
                            format!("core {c} is not in cores = {:?}", self.cores),
                            "pin to one of the deployment's cores or omit `core`",
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// Checks the wiring against the catalog of kinds: every task's kind is one its service's
    /// binary provides, every port is wired and no unknown one is, topics have one writer each,
    /// and every reader's message type is its writer's (type name and layout).
    pub fn validate_wiring(&self, file: &str, catalog: &Catalog) -> Result<(), ConfigError> {
        let bad = |key: String, problem: String, fix: &str| ConfigError::Invalid {
            file: file.into(),
            key,
            problem,
            fix: fix.into(),
        };
        for (si, s) in self.services.iter().enumerate() {
            let sk = format!("service[{si}] ({})", s.name);
            let binary = catalog.binaries.get(&s.name).cloned().unwrap_or_default();
            let provided = catalog.provides.get(&binary);
            for (ti, t) in s.tasks.iter().enumerate() {
                let tk = format!("{sk}.task[{ti}] ({})", t.name);
                if !catalog.kinds.contains_key(&t.kind) {
                    let known: Vec<_> = catalog.kinds.keys().collect();
                    return Err(bad(
                        format!("{tk}.kind"),
                        format!("unknown kind `{}`", t.kind),
                        &format!("use a kind of the flight bundle or of a binary named by `binary = \"PATH\"` on the service; known kinds: {known:?}"),
                    ));
                };
                if let Some(p) = provided {
                    if !p.contains(&t.kind) {
                        return Err(bad(
                            format!("{tk}.kind"),
                            format!("binary `{binary}` of this service does not run kind `{}` (it runs {p:?})", t.kind),
                            "put tasks of other kinds in a service of their own binary",
                        ));
                    }
                }
                let ports = catalog.ports_of(t).map_err(|e| {
                    bad(
                        format!("{tk}.params"),
                        e,
                        &format!("kind `{}` carries the types its task declares", t.kind),
                    )
                })?;
                for p in &ports {
                    let (map, table) = if p.is_input() {
                        (&t.inputs, "inputs")
                    } else {
                        (&t.outputs, "outputs")
                    };
                    match map.get(&p.name) {
                        None if p.optional => {}
                        None => {
                            return Err(bad(
                                format!("{tk}.{table}.{}", p.name),
                                format!(
                                    "port `{}` ({}) of kind `{}` is not wired",
                                    p.name, p.layout.type_name, t.kind
                                ),
                                "map it to a topic name",
                            ))
                        }
                        Some(topic) if !valid_topic(topic) => {
                            return Err(bad(
                                format!("{tk}.{table}.{}", p.name),
                                format!("`{topic}` is not a topic name"),
                                "use letters, digits, '.', '-' and '_'",
                            ))
                        }
                        _ => {}
                    }
                }
                for (map, table, input) in
                    [(&t.inputs, "inputs", true), (&t.outputs, "outputs", false)]
                {
                    for port in map.keys() {
                        if !ports
                            .iter()
                            .any(|p| &p.name == port && p.is_input() == input)
                        {
                            let known: Vec<_> = ports
                                .iter()
                                .filter(|p| p.is_input() == input)
                                .map(|p| p.name.as_str())
                                .collect();
                            return Err(bad(
                                format!("{tk}.{table}.{port}"),
                                format!("kind `{}` has no {table} port `{port}`", t.kind),
                                &format!("its {table} ports are {known:?}"),
                            ));
                        }
                    }
                }
            }
        }
        // Topics: one writer each, every read topic written, types agree.
        let side = |s: &ServiceSpec, t: &TaskSpec| {
            format!(
                "{}/{} (binary {})",
                s.name,
                t.name,
                catalog
                    .binaries
                    .get(&s.name)
                    .map(String::as_str)
                    .unwrap_or("?")
            )
        };
        let mut external_layouts = Vec::new();
        for (i, e) in self.externals.iter().enumerate() {
            let ek = format!("external[{i}] ({})", e.name);
            if e.name.is_empty() || self.externals[..i].iter().any(|o| o.name == e.name) {
                return Err(bad(
                    format!("{ek}.name"),
                    "empty or duplicate name".into(),
                    "give every external participant its own name",
                ));
            }
            if e.stale_after_ms == 0 {
                return Err(bad(
                    format!("{ek}.stale_after_ms"),
                    "0".into(),
                    "give the time after which its topics count as stale",
                ));
            }
            for (topic, type_name) in &e.writes {
                if !valid_topic(topic) {
                    return Err(bad(
                        format!("{ek}.writes"),
                        format!("`{topic}` is not a topic name"),
                        "use letters, digits, '.', '-' and '_'",
                    ));
                }
                let Some(layout) = catalog.layout_of(type_name) else {
                    return Err(bad(format!("{ek}.writes.{topic}"), format!("unknown message type `{type_name}`"), "use a type name of the flight bundle (e.g. skybus.BankCommand.v1) or one a service binary declares"));
                };
                external_layouts.push((topic.as_str(), format!("external `{}`", e.name), layout));
            }
        }
        let mut writers: HashMap<&str, (String, MessageLayout)> = HashMap::new();
        for (topic, who, layout) in &external_layouts {
            if let Some((other, _)) = writers.get(topic) {
                return Err(bad(
                    format!("external {who}.writes.{topic}"),
                    format!(
                        "topic `{topic}` already has a writer ({other}); topics are single-writer"
                    ),
                    "give it its own topic",
                ));
            }
            writers.insert(topic, (who.clone(), layout.clone()));
        }
        for (s, t) in self.tasks() {
            for p in catalog
                .ports_of(t)
                .unwrap_or_default()
                .into_iter()
                .filter(|p| !p.is_input())
            {
                let topic = &t.outputs[&p.name];
                if let Some((other, _)) = writers.get(topic.as_str()) {
                    return Err(bad(format!("service {}.task {}.outputs.{}", s.name, t.name, p.name), format!("topic `{topic}` already has a writer ({other}); topics are single-writer"), "give this output its own topic"));
                }
                writers.insert(topic, (side(s, t), p.layout));
            }
        }
        for (s, t) in self.tasks() {
            for p in catalog
                .ports_of(t)
                .unwrap_or_default()
                .into_iter()
                .filter(|p| p.is_input())
            {
                let Some(topic) = t.inputs.get(&p.name) else {
                    continue; // an optional port left unwired
                };
                let key = format!("service {}.task {}.inputs.{}", s.name, t.name, p.name);
                match writers.get(topic.as_str()) {
                    None => return Err(bad(key, format!("nobody writes topic `{topic}`"), "wire it to a topic some task outputs, or add that task")),
                    Some((w, layout)) if layout.type_name != p.layout.type_name => return Err(bad(key, format!("topic `{topic}` carries `{}` (written by {w}) but this port of {} reads `{}`", layout.type_name, side(s, t), p.layout.type_name), "wire the port to a topic of its type")),
                    Some((w, layout)) => {
                        if let Some(why) = layout.mismatch(&p.layout) {
                            return Err(bad(key, format!("topic `{topic}`: the writer {w} and the reader {} disagree on the layout: {why}", side(s, t)), "rebuild both sides against the same message definition, or bump the type's version"));
                        }
                    }
                }
            }
        }
        for (i, c) in self.chains.iter().enumerate() {
            if c.topics.is_empty() {
                return Err(bad(
                    format!("chain[{i}].topics"),
                    "empty chain".into(),
                    "list the topics from sensor to actuator",
                ));
            }
            for topic in &c.topics {
                if !writers.contains_key(topic.as_str()) {
                    return Err(bad(
                        format!("chain[{i}] ({}).topics", c.name),
                        format!("unknown topic `{topic}`"),
                        "use topics the deployment writes",
                    ));
                }
            }
        }
        for (i, e) in self.externals.iter().enumerate() {
            for topic in &e.reads {
                if !writers.contains_key(topic.as_str()) {
                    return Err(bad(
                        format!("external[{i}] ({}).reads", e.name),
                        format!("nobody writes topic `{topic}`"),
                        "read topics the deployment writes",
                    ));
                }
            }
        }
        for (i, topic) in self.record.topics.iter().enumerate() {
            if external_layouts.iter().any(|(t, _, _)| t == topic) {
                return Err(bad(format!("record.topics[{i}]"), format!("topic `{topic}` is written by an external participant: its samples have no logical time until a task consumes them"), "record the consuming task's output instead"));
            }
            match writers.get(topic.as_str()) {
                None => {
                    return Err(bad(
                        format!("record.topics[{i}]"),
                        format!("unknown topic `{topic}`"),
                        "record only topics the deployment writes",
                    ))
                }
                Some(_) => {}
            }
        }
        Ok(())
    }
}

fn valid_topic(t: &str) -> bool {
    !t.is_empty()
        && t.len() <= 64
        && t.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_'))
}

/// Number of CPUs the machine has online.
pub fn online_cpus() -> usize {
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    if n < 1 {
        1
    } else {
        n as usize
    }
}

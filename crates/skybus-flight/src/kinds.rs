//! The task kinds the flight bundle ships and the ports each one has. They enter a deployment's
//! [`Catalog`](skybus::config::Catalog) beside the kinds any other service binary describes.

use super::msg::MsgKind;
use serde::{Deserialize, Serialize};
use skybus::config::{KindInfo, PortInfo};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskKind {
    /// The heavy transport's lateral dynamics (plant, fixed-step RK4).
    Aircraft,
    /// MEMS rate-gyro model.
    Imu,
    /// Fixed-compensation gyro filter (MEMS paper).
    GyroFilter,
    /// Astatic PID-P roll autopilot (roll paper).
    RollAutopilot,
    /// Maneuvering ship with sea state (datalink paper), publishing its true state.
    Ship,
    /// RSBN/MLS datalink channel: quantised, delayed updates of the ship's state.
    ShipDatalink,
    /// Deck-position predictors: constant-course (paper) and maneuver-aware (skybus).
    DeckPredictor,
    /// Checks the autopilot's closed loop against the stability domain (stability paper).
    StabilityMonitor,
    /// Pyro-detector sun sensor with least-squares estimation and failure isolation, from the
    /// detectors' signals on the bus.
    SunSensor,
    /// Session processing of astro corrections of the INS (INS paper), from the bus.
    InsCorrector,
    /// The simulated pyro-detectors of the sun sensor: their signals (with failures).
    SunDetectors,
    /// The simulated astro sensor: one correction of the INS per release.
    AstroSensor,
    /// Background identification of longitudinal dynamics by modal splitting (identification paper).
    Identifier,
    /// The Tu-154B-like longitudinal flight test: the identification paper's measured record,
    /// flown frame by frame (seeded, fixed-step RK4).
    LongitudinalPlant,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PortDir {
    In,
    Out,
}

#[derive(Debug, Clone, Copy)]
pub struct PortSpec {
    pub name: &'static str,
    pub dir: PortDir,
    pub msg: MsgKind,
    /// May be left unwired (the task then does without it).
    pub optional: bool,
}

const fn port(name: &'static str, dir: PortDir, msg: MsgKind) -> PortSpec {
    PortSpec {
        name,
        dir,
        msg,
        optional: false,
    }
}

const fn optional(name: &'static str, dir: PortDir, msg: MsgKind) -> PortSpec {
    PortSpec {
        name,
        dir,
        msg,
        optional: true,
    }
}

impl TaskKind {
    /// Every kind of the flight bundle.
    pub const ALL: [TaskKind; 14] = [
        TaskKind::Aircraft,
        TaskKind::Imu,
        TaskKind::GyroFilter,
        TaskKind::RollAutopilot,
        TaskKind::Ship,
        TaskKind::ShipDatalink,
        TaskKind::DeckPredictor,
        TaskKind::StabilityMonitor,
        TaskKind::SunSensor,
        TaskKind::InsCorrector,
        TaskKind::Identifier,
        TaskKind::SunDetectors,
        TaskKind::AstroSensor,
        TaskKind::LongitudinalPlant,
    ];

    /// The built-in kind of this name, if it is one.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// The ports of this kind.
    pub fn ports(self) -> &'static [PortSpec] {
        use MsgKind::*;
        use PortDir::*;
        const AIRCRAFT: &[PortSpec] = &[
            port("surfaces", In, SurfaceCommand),
            // Wired: the command comes in two or three lanes (COM/MON), compared every release.
            optional("surfaces_b", In, SurfaceCommand),
            optional("surfaces_c", In, SurfaceCommand),
            port("state", Out, AircraftState),
        ];
        const IMU: &[PortSpec] = &[
            port("truth", In, AircraftState),
            port("gyro", Out, GyroSample),
        ];
        const FILTER: &[PortSpec] = &[
            port("raw", In, GyroSample),
            port("filtered", Out, FilteredRate),
        ];
        const AUTOPILOT: &[PortSpec] = &[
            port("rates", In, FilteredRate),
            port("attitude", In, AircraftState),
            // Wired: the bank target comes from this topic instead of the scenario.
            optional("bank", In, BankCommand),
            port("surfaces", Out, SurfaceCommand),
            port("gains", Out, AutopilotGains),
        ];
        const SHIP: &[PortSpec] = &[port("state", Out, ShipState)];
        const DATALINK: &[PortSpec] = &[
            port("truth", In, ShipState),
            port("link", Out, DatalinkMessage),
        ];
        const PREDICTOR: &[PortSpec] = &[
            port("link", In, DatalinkMessage),
            port("prediction", Out, DeckPrediction),
        ];
        const MONITOR: &[PortSpec] = &[
            port("gains", In, AutopilotGains),
            port("verdict", Out, StabilityVerdict),
        ];
        const SUN: &[PortSpec] = &[
            port("signals", In, SunDetectorSignals),
            port("estimate", Out, SunEstimate),
        ];
        const INS: &[PortSpec] = &[
            port("astro", In, AstroCorrection),
            port("correction", Out, InsCorrection),
        ];
        const DETECTORS: &[PortSpec] = &[port("signals", Out, SunDetectorSignals)];
        const ASTRO: &[PortSpec] = &[port("astro", Out, AstroCorrection)];
        const IDENT: &[PortSpec] = &[
            // Wired: the flight record comes frame by frame from this topic (a queuing port),
            // instead of the deployment's CSV file.
            optional("record", In, LongitudinalFrame),
            port("estimate", Out, IdentificationEstimate),
        ];
        const LONGITUDINAL: &[PortSpec] = &[port("record", Out, LongitudinalFrame)];
        match self {
            TaskKind::Aircraft => AIRCRAFT,
            TaskKind::Imu => IMU,
            TaskKind::GyroFilter => FILTER,
            TaskKind::RollAutopilot => AUTOPILOT,
            TaskKind::Ship => SHIP,
            TaskKind::ShipDatalink => DATALINK,
            TaskKind::DeckPredictor => PREDICTOR,
            TaskKind::StabilityMonitor => MONITOR,
            TaskKind::SunSensor => SUN,
            TaskKind::InsCorrector => INS,
            TaskKind::Identifier => IDENT,
            TaskKind::SunDetectors => DETECTORS,
            TaskKind::AstroSensor => ASTRO,
            TaskKind::LongitudinalPlant => LONGITUDINAL,
        }
    }

    /// The kind's name in deployment files.
    pub fn name(self) -> &'static str {
        match self {
            TaskKind::Aircraft => "aircraft",
            TaskKind::Imu => "imu",
            TaskKind::GyroFilter => "gyro-filter",
            TaskKind::RollAutopilot => "roll-autopilot",
            TaskKind::Ship => "ship",
            TaskKind::ShipDatalink => "ship-datalink",
            TaskKind::DeckPredictor => "deck-predictor",
            TaskKind::StabilityMonitor => "stability-monitor",
            TaskKind::SunSensor => "sun-sensor",
            TaskKind::InsCorrector => "ins-corrector",
            TaskKind::Identifier => "identifier",
            TaskKind::SunDetectors => "sun-detectors",
            TaskKind::AstroSensor => "astro-sensor",
            TaskKind::LongitudinalPlant => "longitudinal-plant",
        }
    }
}

impl TaskKind {
    /// The kind as the catalog and `--describe` carry it.
    pub fn info(self) -> KindInfo {
        KindInfo {
            declared_ports: false,
            boundary: false,
            name: self.name().to_string(),
            ports: self
                .ports()
                .iter()
                .map(|p| PortInfo {
                    name: p.name.to_string(),
                    dir: match p.dir {
                        PortDir::In => "in",
                        PortDir::Out => "out",
                    }
                    .into(),
                    optional: p.optional,
                    stale_after_us: None,
                    layout: p.msg.layout(),
                })
                .collect(),
        }
    }
}

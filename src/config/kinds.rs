//! The task kinds skybus ships and the ports each one has. A deployment wires these ports to
//! topics; validation checks the wiring against this table before anything starts.

use crate::msg::MsgKind;
use serde::{Deserialize, Serialize};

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
}

const fn port(name: &'static str, dir: PortDir, msg: MsgKind) -> PortSpec {
    PortSpec { name, dir, msg }
}

impl TaskKind {
    pub const ALL: [TaskKind; 4] = [TaskKind::Aircraft, TaskKind::Imu, TaskKind::GyroFilter, TaskKind::RollAutopilot];

    /// The ports of this kind.
    pub fn ports(self) -> &'static [PortSpec] {
        use MsgKind::*;
        use PortDir::*;
        const AIRCRAFT: &[PortSpec] = &[port("surfaces", In, SurfaceCommand), port("state", Out, AircraftState)];
        const IMU: &[PortSpec] = &[port("truth", In, AircraftState), port("gyro", Out, GyroSample)];
        const FILTER: &[PortSpec] = &[port("raw", In, GyroSample), port("filtered", Out, FilteredRate)];
        const AUTOPILOT: &[PortSpec] = &[
            port("rates", In, FilteredRate),
            port("attitude", In, AircraftState),
            port("surfaces", Out, SurfaceCommand),
            port("gains", Out, AutopilotGains),
        ];
        match self {
            TaskKind::Aircraft => AIRCRAFT,
            TaskKind::Imu => IMU,
            TaskKind::GyroFilter => FILTER,
            TaskKind::RollAutopilot => AUTOPILOT,
        }
    }

    /// The service binary that runs this kind.
    pub fn binary(self) -> &'static str {
        match self {
            TaskKind::Aircraft => "skybus-aircraft",
            TaskKind::Imu => "skybus-imu",
            TaskKind::GyroFilter => "skybus-gyro-filter",
            TaskKind::RollAutopilot => "skybus-roll-autopilot",
        }
    }

    /// The kind's name in deployment files.
    pub fn name(self) -> &'static str {
        match self {
            TaskKind::Aircraft => "aircraft",
            TaskKind::Imu => "imu",
            TaskKind::GyroFilter => "gyro-filter",
            TaskKind::RollAutopilot => "roll-autopilot",
        }
    }
}

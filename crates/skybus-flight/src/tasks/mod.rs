//! Task bodies: the bus glue around the pure algorithms (`algo`) and plants (`sim`).
//!
//! Every task follows the same pattern at its release t: read each input with
//! [`Reader::read_at`] (LET: newest valid sample with `logical_ns ≤ t`), compute, publish with
//! `logical_ns = t + deadline`. A task does nothing until it has seen each input once ("armed");
//! after that, a stale input makes it hold its last safe output (flag HOLD) and count the release
//! in `stale_releases`. Nothing here allocates per release.

mod aircraft;
mod autopilot;
mod filter;
mod identification;
mod imu;
mod monitor;
mod sensing;
mod ship;

use crate::algo::memory::Memory;
use crate::{FlightSettings, TaskKind};
use skybus::bus::{Bus, Domain, Reader};
use skybus::config::Plan;
use skybus::config::TaskSpec;
use skybus::exec::{StateIn, StateOut, Task};
use skybus::msg::Message;

pub use aircraft::AircraftTask;
pub use autopilot::AutopilotTask;
pub use autopilot::{check_bank_commands, design as autopilot_design, BankRefusal};
pub use filter::GyroFilterTask;
pub use identification::{IdentifierTask, LongitudinalPlantTask};
pub use imu::ImuTask;
pub use monitor::StabilityMonitorTask;
pub use sensing::{AstroSensorTask, InsCorrectorTask, SunDetectorsTask, SunSensorTask};
pub use ship::{DatalinkTask, DeckPredictorTask, ShipTask};

/// Builds the task `spec` (of kind `kind`) of the plan, opening its ports on `domain` as node
/// `node`.
pub fn build(
    kind: TaskKind,
    plan: &Plan,
    spec: &TaskSpec,
    domain: &Domain,
    node: &str,
) -> Result<Box<dyn Task>, String> {
    let bus = Bus::open(domain, node).map_err(|e| e.to_string())?;
    let ctx = BuildCtx { plan, spec, bus };
    use TaskKind::*;
    Ok(match kind {
        Aircraft => Box::new(AircraftTask::new(ctx)?),
        Imu => Box::new(ImuTask::new(ctx)?),
        GyroFilter => Box::new(GyroFilterTask::new(ctx)?),
        RollAutopilot => Box::new(AutopilotTask::new(ctx)?),
        Ship => Box::new(ShipTask::new(ctx)?),
        ShipDatalink => Box::new(DatalinkTask::new(ctx)?),
        DeckPredictor => Box::new(DeckPredictorTask::new(ctx)?),
        StabilityMonitor => Box::new(StabilityMonitorTask::new(ctx)?),
        SunSensor => Box::new(SunSensorTask::new(ctx)?),
        InsCorrector => Box::new(InsCorrectorTask::new(ctx)?),
        Identifier => Box::new(IdentifierTask::new(ctx)?),
        SunDetectors => Box::new(SunDetectorsTask::new(ctx)?),
        AstroSensor => Box::new(AstroSensorTask::new(ctx)?),
        LongitudinalPlant => Box::new(LongitudinalPlantTask::new(ctx)?),
    })
}

/// What a task constructor gets.
pub struct BuildCtx<'a> {
    pub plan: &'a Plan,
    pub spec: &'a TaskSpec,
    pub bus: Bus,
}

impl BuildCtx<'_> {
    /// Reader of input port `port`, stale when older than its producer's period.
    pub fn reader<T: Message>(&self, port: &str) -> Result<Reader<T>, String> {
        let topic = self
            .spec
            .inputs
            .get(port)
            .ok_or_else(|| format!("input port `{port}` is not wired in the plan"))?;
        skybus::component::open_reader(self.plan, self.spec, &self.bus, topic)
    }

    /// Queuing reader of input port `port` (every sample once, by `drain_at`), if it is wired.
    pub fn queue<T: Message>(&self, port: &str) -> Result<Option<Reader<T>>, String> {
        let Some(topic) = self.spec.inputs.get(port) else {
            return Ok(None);
        };
        skybus::component::open_queue(self.plan, self.spec, &self.bus, topic).map(Some)
    }

    pub fn writer<T: Message>(&self, port: &str) -> Result<skybus::bus::Writer<T>, String> {
        let topic = self
            .spec
            .outputs
            .get(port)
            .ok_or_else(|| format!("output port `{port}` is not wired in the plan"))?;
        skybus::component::open_writer(self.plan, self.spec, &self.bus, topic)
    }

    pub fn aircraft(&self) -> Result<crate::sim::aircraft::AircraftFile, String> {
        let (origin, text) = self
            .plan
            .files
            .get(crate::AIRCRAFT_FILE)
            .ok_or("the plan carries no aircraft file")?;
        crate::sim::aircraft::AircraftFile::from_toml_str(text, origin).map_err(|e| e.to_string())
    }

    /// The flight bundle's sections of the deployment.
    pub fn settings(&self) -> Result<FlightSettings, String> {
        FlightSettings::of(&self.plan.deployment)
    }

    /// The deployment's flight condition: straight flight at its speed and pitch, the file's
    /// air density.
    pub fn flight_condition(&self) -> Result<crate::sim::aircraft::FlightCondition, String> {
        Ok(self.settings()?.flight_condition(&self.aircraft()?))
    }

    /// The aircraft's bar coefficients at the deployment's flight condition.
    pub fn coefficients(&self) -> Result<crate::sim::aircraft::LateralCoefficients, String> {
        Ok(crate::sim::aircraft::LateralCoefficients::at(
            &self.aircraft()?,
            &self.flight_condition()?,
        ))
    }
}

/// Counters every task keeps about its inputs.
#[derive(Debug, Default, Clone, Copy)]
pub struct InputHealth {
    /// All inputs have been seen at least once.
    pub armed: bool,
    /// Releases after arming at which some input was stale.
    pub stale_releases: u64,
    /// Outputs published with HOLD.
    pub held_outputs: u64,
}

impl InputHealth {
    /// Updates arming and returns true when the task should hold (armed and some input stale).
    pub fn hold(&mut self, any_value_missing: bool, any_stale: bool) -> bool {
        if !self.armed {
            if any_value_missing {
                return false;
            }
            self.armed = true;
        }
        if any_stale {
            self.stale_releases += 1;
        }
        any_stale
    }

    /// Republishes `last` (the last safe output, if any) flagged HOLD at this release's
    /// valid-from time, and counts it.
    pub fn republish_held<T: Message>(
        &mut self,
        out: &mut skybus::bus::Writer<T>,
        last: Option<T>,
        r: &skybus::exec::Release,
    ) {
        if let Some(mut last) = last {
            let h = last.header_mut();
            h.logical_ns = r.valid_from_ns;
            h.flags = skybus::msg::flags::HOLD;
            self.held_outputs += 1;
            let _ = out.publish(last);
        }
    }

    pub fn counters(&self) -> Vec<(&'static str, u64)> {
        vec![
            ("stale_releases", self.stale_releases),
            ("held_outputs", self.held_outputs),
        ]
    }
}

/// An algorithm's memory into a checkpoint.
pub(crate) fn save_memory(out: &mut StateOut, m: &dyn Memory) {
    m.save(&mut |v| {
        out.f64(v);
    });
}

/// An algorithm's memory back from a checkpoint (unchanged on an error).
pub(crate) fn load_memory(state: &mut StateIn, m: &mut dyn Memory) -> Result<(), String> {
    let mut short = None;
    let loaded = m.load(&mut || match state.f64() {
        Ok(v) => Some(v),
        Err(e) => {
            short = Some(e);
            None
        }
    });
    match (loaded, short) {
        (Ok(()), _) => Ok(()),
        (Err(_), Some(e)) => Err(e),
        (Err(e), None) => Err(e.to_string()),
    }
}

//! The ship side of the datalink paper: the maneuvering ship (truth), the RSBN/MLS channel, and
//! the aircraft's deck-position predictors.

use super::{BuildCtx, InputHealth};
use crate::algo::datalink::{
    ConstantVelocityPredictor, DatalinkUpdate, DeckPredictor, ManeuverAwarePredictor,
};
use crate::msg::{DatalinkMessage, DeckPrediction, ShipState};
use crate::settings::{DatalinkFault, DatalinkFaultKind, DatalinkSettings, SeaStateKind};
use crate::sim::ship::{SeaState, ShipParams, ShipSim};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use skybus::bus::{Reader, Writer};
use skybus::exec::clock::monotonic_ns;
use skybus::exec::{Release, StateIn, StateOut, Task};
use skybus::msg::{flags, Header};
use skybus::report::PortReport;

/// The maneuvering ship, integrated at the task's period; publishes its true state.
pub struct ShipTask {
    out: Writer<ShipState>,
    sim: ShipSim,
}

impl ShipTask {
    pub fn new(ctx: BuildCtx<'_>) -> Result<Self, String> {
        let fs = ctx.settings()?;
        let d = &ctx.plan.deployment;
        let mut p = ShipParams::steady(d.seed, fs.ship.speed_m_s);
        p.course0_deg = fs.ship.course_deg;
        p.sea = match fs.ship.sea_state {
            SeaStateKind::Calm => SeaState::calm(),
            SeaStateKind::Moderate => SeaState::moderate(),
        };
        p.schedule = fs.ship.maneuvers.clone();
        Ok(Self {
            out: ctx.writer("state")?,
            sim: ShipSim::new(p).map_err(|e| format!("ship: {e}"))?,
        })
    }

    fn state(&self, logical_ns: u64, extra: u32) -> ShipState {
        let t = self.sim.truth();
        ShipState {
            header: Header {
                logical_ns,
                origin_ns: monotonic_ns(),
                flags: extra,
                ..Default::default()
            },
            t_s: t.t_s,
            x_m: t.x_m,
            y_m: t.y_m,
            speed_m_s: t.speed,
            course_rad: t.course,
            turn_rate_rad_s: t.turn_rate,
            accel_m_s2: t.accel,
            heave_m: t.heave_m,
        }
    }
}

impl Task for ShipTask {
    fn connect(&mut self) {
        self.out.connect();
        let init = self.state(0, flags::INITIAL);
        let _ = self.out.publish(init);
    }

    fn step(&mut self, r: &Release) {
        self.sim.step(r.period_ns as f64 * 1e-9);
        // The state after this step is the state at t + period = t + deadline (LET = period).
        let msg = self.state(r.valid_from_ns, 0);
        let _ = self.out.publish(msg);
    }

    fn ports(&self) -> Vec<PortReport> {
        vec![PortReport::of_writer(&self.out)]
    }
}

fn quantise(v: f64, lsb: f64) -> f64 {
    (v / lsb).round() * lsb
}

/// The datalink channel: at each release (the channel's update period) it measures the ship
/// and sends a quantised update, visible to the aircraft one transport delay (= the task's
/// deadline, its LET) later. Updates may be dropped (seeded) or corrupted (scenario faults).
pub struct DatalinkTask {
    truth: Reader<ShipState>,
    out: Writer<DatalinkMessage>,
    cfg: DatalinkSettings,
    faults: Vec<DatalinkFault>,
    rng: ChaCha8Rng,
    health: InputHealth,
    dropped: u64,
    injected: u64,
}

impl DatalinkTask {
    pub fn new(ctx: BuildCtx<'_>) -> Result<Self, String> {
        let fs = ctx.settings()?;
        let d = &ctx.plan.deployment;
        Ok(Self {
            truth: ctx.reader("truth")?,
            out: ctx.writer("link")?,
            cfg: fs.datalink.clone(),
            faults: fs.datalink.faults.clone(),
            rng: ChaCha8Rng::seed_from_u64(d.seed.wrapping_add(0xD47A)),
            health: InputHealth::default(),
            dropped: 0,
            injected: 0,
        })
    }

    fn fault_at(&self, r: &Release) -> Option<DatalinkFaultKind> {
        self.faults.iter().find_map(|f| {
            let k = (f.at_s * 1e9 / r.period_ns as f64).ceil() as u64;
            (k == r.index).then_some(f.kind)
        })
    }
}

impl Task for DatalinkTask {
    fn connect(&mut self) {
        self.out.connect();
    }

    fn warm_up(&mut self) {
        self.truth.poll();
    }

    fn step(&mut self, r: &Release) {
        let truth = self.truth.read_at(r.logical_ns);
        // The loss draw happens every release, so the sequence depends on the index only.
        let lost = self.rng.gen::<f64>() < self.cfg.drop_probability;
        if self.health.hold(truth.value.is_none(), truth.stale) {
            return; // no fresh ship state: the channel has nothing to send
        }
        let Some(s) = truth.value else { return };
        if lost {
            self.dropped += 1;
            return;
        }
        let c = &self.cfg;
        let mut m = DatalinkMessage {
            header: Header {
                logical_ns: r.valid_from_ns,
                origin_ns: s.header.origin_ns,
                ..Default::default()
            },
            measured_t_s: s.t_s,
            x_m: quantise(s.x_m, c.position_lsb_m),
            y_m: quantise(s.y_m, c.position_lsb_m),
            speed_m_s: quantise(s.speed_m_s, c.speed_lsb_m_s),
            course_rad: quantise(s.course_rad.to_degrees(), c.course_lsb_deg).to_radians(),
            heave_m: quantise(s.heave_m, c.heave_lsb_m),
            accel_m_s2: if c.transmit_maneuver {
                s.accel_m_s2
            } else {
                0.0
            },
            turn_rate_rad_s: if c.transmit_maneuver {
                s.turn_rate_rad_s
            } else {
                0.0
            },
            has_maneuver: c.transmit_maneuver as u32,
            reserved: 0,
        };
        match self.fault_at(r) {
            Some(DatalinkFaultKind::Nan) => {
                m.x_m = f64::NAN;
                m.header.flags = flags::VALID;
                self.injected += 1;
                let _ = self.out.publish_unvalidated(m);
            }
            Some(DatalinkFaultKind::Jump) => {
                m.x_m += 1000.0;
                self.injected += 1;
                let _ = self.out.publish(m);
            }
            None => {
                let _ = self.out.publish(m);
            }
        }
    }

    fn ports(&self) -> Vec<PortReport> {
        vec![
            PortReport::of_reader(&self.truth),
            PortReport::of_writer(&self.out),
        ]
    }

    fn counters(&self) -> Vec<(&'static str, u64)> {
        let mut c = self.health.counters();
        c.push(("dropped_updates", self.dropped));
        c.push(("injected_faults", self.injected));
        c
    }
}

/// Both deck predictors on every fresh datalink update; a prediction of where the touchdown
/// point is now at every release, with its uncertainty and a stale-link flag.
pub struct DeckPredictorTask {
    link: Reader<DatalinkMessage>,
    out: Writer<DeckPrediction>,
    cv: ConstantVelocityPredictor,
    ma: ManeuverAwarePredictor,
    last_good_t_s: Option<f64>,
    rejected: u32,
    stale_releases: u64,
}

impl DeckPredictorTask {
    pub fn new(ctx: BuildCtx<'_>) -> Result<Self, String> {
        let topic = ctx
            .spec
            .inputs
            .get("link")
            .ok_or("input port `link` is not wired in the plan")?;
        let producer_us = ctx
            .plan
            .deployment
            .topics(&ctx.plan.catalog)
            .get(topic)
            .map(|t| t.writer_period_us)
            .ok_or("link topic has no writer")?;
        // A link is stale after three missed channel periods (the rule).
        let link = ctx
            .bus
            .reader::<DatalinkMessage>(topic, 3 * producer_us * 1000, skybus::bus::qos::TASK_BUFFER)
            .map_err(|e| e.to_string())?;
        Ok(Self {
            link,
            out: ctx.writer("prediction")?,
            cv: ConstantVelocityPredictor::new(),
            // Updates carry their measurement time, so the known transport delay is already in
            // the prediction horizon (now − measured); no extra compensation.
            ma: ManeuverAwarePredictor::new(0.0),
            last_good_t_s: None,
            rejected: 0,
            stale_releases: 0,
        })
    }
}

impl Task for DeckPredictorTask {
    fn connect(&mut self) {
        self.out.connect();
    }

    fn warm_up(&mut self) {
        self.link.poll();
    }

    fn step(&mut self, r: &Release) {
        let input = self.link.read_at(r.logical_ns);
        if let (Some(m), true) = (input.value, input.fresh) {
            let u = DatalinkUpdate {
                t_s: m.measured_t_s,
                x_m: m.x_m,
                y_m: m.y_m,
                speed_m_s: m.speed_m_s,
                course_rad: m.course_rad,
                heave_m: m.heave_m,
                accel_m_s2: (m.has_maneuver == 1).then_some(m.accel_m_s2),
                turn_rate_rad_s: (m.has_maneuver == 1).then_some(m.turn_rate_rad_s),
            };
            let a = self.cv.update(&u);
            let b = self.ma.update(&u);
            if a.is_err() || b.is_err() {
                self.rejected += 1;
            }
            if a.is_ok() {
                self.last_good_t_s = Some(u.t_s);
            }
        }
        let Some(last) = self.last_good_t_s else {
            return;
        };
        let t = r.logical_ns as f64 * 1e-9;
        let (p, q) = (self.cv.predict(t), self.ma.predict(t));
        if input.stale {
            self.stale_releases += 1;
        }
        let msg = DeckPrediction {
            header: Header {
                logical_ns: r.valid_from_ns,
                origin_ns: input.value.map(|m| m.header.origin_ns).unwrap_or(0),
                ..Default::default()
            },
            t_s: t,
            cv_x_m: p.x_m,
            cv_y_m: p.y_m,
            cv_sigma_m: p.sigma_m,
            ma_x_m: q.x_m,
            ma_y_m: q.y_m,
            ma_sigma_m: q.sigma_m,
            heave_m: q.heave_m,
            update_age_s: t - last,
            link_stale: input.stale as u32,
            rejected_updates: self.rejected,
        };
        let _ = self.out.publish(msg);
    }

    fn ports(&self) -> Vec<PortReport> {
        vec![
            PortReport::of_reader(&self.link),
            PortReport::of_writer(&self.out),
        ]
    }

    fn counters(&self) -> Vec<(&'static str, u64)> {
        vec![
            ("stale_releases", self.stale_releases),
            ("rejected_updates", self.rejected as u64),
        ]
    }

    /// Both predictors' last good update, gate and fits, and the count of refused updates: a
    /// restarted predictor predicts at its first release from the update its predecessor had.
    fn checkpoint(&self, out: &mut StateOut) -> bool {
        super::save_memory(out, &self.cv);
        super::save_memory(out, &self.ma);
        out.opt_f64(self.last_good_t_s).u64(self.rejected as u64);
        true
    }

    fn restore(&mut self, state: &mut StateIn) -> Result<(), String> {
        // Into copies (plain data, no allocation): a refused checkpoint changes nothing.
        let (mut cv, mut ma) = (self.cv.clone(), self.ma.clone());
        super::load_memory(state, &mut cv)?;
        super::load_memory(state, &mut ma)?;
        let last_good = state.opt_f64()?;
        let rejected = u32::try_from(state.u64()?).map_err(|_| "rejected count out of range")?;
        state.finish()?;
        (self.cv, self.ma) = (cv, ma);
        self.last_good_t_s = last_good;
        self.rejected = rejected;
        Ok(())
    }
}

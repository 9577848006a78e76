//! What the flight bundle's scoring keeps of a recording: attitude, surfaces, commands, ship
//! truth, predictions and the sensing outputs, taken from the recorder's bytes by type name.

use crate::msg::{
    AircraftState, DeckPrediction, IdentificationEstimate, InsCorrection, ShipState,
    StabilityVerdict, SunEstimate, SurfaceCommand,
};
use skybus::msg::{flags, Message};

/// What the recorder kept for scoring.
#[derive(Debug, Default, Clone)]
pub struct Recording {
    /// (logical_ns, bank_rad, sideslip_rad) of every aircraft state.
    pub attitude: Vec<(u64, f64, f64)>,
    /// (logical_ns, aileron_rad, rudder_rad) applied, every aircraft state.
    pub surfaces: Vec<(u64, f64, f64)>,
    /// (logical_ns, bank command rad) of every surface command.
    pub bank_commands: Vec<(u64, f64)>,
    /// Surface commands flagged HOLD.
    pub held_commands: u64,
    /// Surface commands flagged DISENGAGED (the autopilot's degraded mode).
    pub disengaged_commands: u64,
    /// Ship truth by time: (t_ms, x, y, heave).
    pub ship: Vec<(u64, f64, f64, f64)>,
    /// Deck predictions: (t_ms, cv_x, cv_y, ma_x, ma_y, heave, stale, rejected updates).
    pub predictions: Vec<(u64, f64, f64, f64, f64, f64, bool, u32)>,
    /// Sun estimates: (angle error rad if the signals carried the truth, isolated mask).
    pub sun: Vec<(Option<f64>, u64)>,
    /// INS outputs with an estimate: (mode, β error rad if the correction carried the truth,
    /// rejected mask, sessions).
    pub ins: Vec<(u32, Option<f64>, u64, u32)>,
    /// The last identification estimate seen.
    pub last_identification: Option<IdentificationEstimate>,
    /// The last stability verdict seen.
    pub last_verdict: Option<StabilityVerdict>,
}

/// The message, if `bytes` are one of type `T` (same type name and size).
fn decode<T: Message>(type_name: &str, bytes: &[u8]) -> Option<T> {
    (type_name == T::TYPE_NAME && bytes.len() == core::mem::size_of::<T>())
        // SAFETY: a message is plain old data (scalars and arrays of them, every bit pattern
        // valid); length checked; read_unaligned needs no alignment.
        .then(|| unsafe { core::ptr::read_unaligned(bytes.as_ptr() as *const T) })
}

impl Recording {
    /// Whether scoring needs samples of type `type_name` (those [`Recording::observe`] keeps).
    pub fn wants(type_name: &str) -> bool {
        [
            AircraftState::TYPE_NAME,
            SurfaceCommand::TYPE_NAME,
            ShipState::TYPE_NAME,
            DeckPrediction::TYPE_NAME,
            SunEstimate::TYPE_NAME,
            InsCorrection::TYPE_NAME,
            IdentificationEstimate::TYPE_NAME,
            StabilityVerdict::TYPE_NAME,
        ]
        .contains(&type_name)
    }

    /// Keeps what scoring needs of one recorded sample (of type `type_name`).
    pub fn observe(&mut self, type_name: &str, bytes: &[u8]) {
        let rec = self;
        if let Some(s) = decode::<AircraftState>(type_name, bytes) {
            rec.attitude
                .push((s.header.logical_ns, s.bank_rad, s.sideslip_rad));
            rec.surfaces
                .push((s.header.logical_ns, s.aileron_rad, s.rudder_rad));
        } else if let Some(c) = decode::<SurfaceCommand>(type_name, bytes) {
            rec.bank_commands
                .push((c.header.logical_ns, c.bank_cmd_rad));
            if c.header.flags & flags::HOLD != 0 {
                rec.held_commands += 1;
            }
            if c.header.flags & flags::DISENGAGED != 0 {
                rec.disengaged_commands += 1;
            }
        } else if let Some(sh) = decode::<ShipState>(type_name, bytes) {
            rec.ship
                .push(((sh.t_s * 1000.0).round() as u64, sh.x_m, sh.y_m, sh.heave_m));
        } else if let Some(p) = decode::<DeckPrediction>(type_name, bytes) {
            rec.predictions.push((
                (p.t_s * 1000.0).round() as u64,
                p.cv_x_m,
                p.cv_y_m,
                p.ma_x_m,
                p.ma_y_m,
                p.heave_m,
                p.link_stale == 1,
                p.rejected_updates,
            ));
        } else if let Some(e) = decode::<SunEstimate>(type_name, bytes) {
            let dot: f64 = (0..3).map(|i| e.direction[i] * e.true_direction[i]).sum();
            let error = (e.has_truth == 1).then(|| dot.clamp(-1.0, 1.0).acos());
            rec.sun.push((error, e.isolated_mask));
        } else if let Some(c) = decode::<InsCorrection>(type_name, bytes) {
            if c.mode > 0 {
                rec.ins.push((
                    c.mode,
                    (c.has_truth == 1).then(|| c.beta_rad - c.true_beta_rad),
                    c.rejected_mask,
                    c.sessions,
                ));
            }
        } else if let Some(e) = decode::<IdentificationEstimate>(type_name, bytes) {
            rec.last_identification = Some(e);
        } else if let Some(v) = decode::<StabilityVerdict>(type_name, bytes) {
            rec.last_verdict = Some(v);
        }
    }
}

impl Recording {
    /// The flown trajectory for plotting, decimated to about `max_points`.
    pub fn trajectory(&self, max_points: usize) -> Vec<super::plots::TrajectoryPoint> {
        let step = (self.attitude.len() / max_points.max(1)).max(1);
        let mut cmd_i = 0;
        let mut cmd = 0.0;
        let mut out = Vec::with_capacity(self.attitude.len() / step + 1);
        for (i, (&(t, bank, beta), &(_, ail, rud))) in
            self.attitude.iter().zip(&self.surfaces).enumerate()
        {
            while cmd_i < self.bank_commands.len() && self.bank_commands[cmd_i].0 <= t {
                cmd = self.bank_commands[cmd_i].1;
                cmd_i += 1;
            }
            if i % step == 0 {
                out.push((
                    t as f64 * 1e-9,
                    bank.to_degrees(),
                    beta.to_degrees(),
                    ail.to_degrees(),
                    rud.to_degrees(),
                    cmd.to_degrees(),
                ));
            }
        }
        out
    }
}

impl Recording {
    /// (t s, constant-velocity error m, maneuver-aware error m) at every prediction with truth.
    pub fn prediction_errors(&self) -> Vec<(f64, f64, f64)> {
        let truth: std::collections::HashMap<u64, (f64, f64)> =
            self.ship.iter().map(|s| (s.0, (s.1, s.2))).collect();
        self.predictions
            .iter()
            .filter_map(|p| {
                let &(x, y) = truth.get(&p.0)?;
                Some((
                    p.0 as f64 * 1e-3,
                    (p.1 - x).hypot(p.2 - y),
                    (p.3 - x).hypot(p.4 - y),
                ))
            })
            .collect()
    }
}

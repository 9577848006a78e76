//! The roll autopilot's degraded mode: with its sensors stale, it rolls the wings level from the
//! last good attitude.
//!
//! Nothing measures the aircraft any more, so the lateral state is dead-reckoned on the design
//! model (roll paper eq. 15, ẋ = A x + B u, x = [γ, ωx, ωy, β], u = [δa, δr]) from the last
//! good measurement, driven by the surfaces the autopilot itself commanded, and the same control
//! law is flown against the estimate with a wings-level target. Any part of the state still
//! measured (the attitude while only the gyro filter is gone, say) replaces its part of the
//! estimate at every release, so the loop closes on whatever is left. The model is about level
//! flight (the reference motion of eq. 11 with γ0 = 0): the estimate is an increment about it,
//! which is what the law's inputs are in straight flight.
//!
//! Fixed-size stack matrices, RK4 at the autopilot's period: no allocation at a release.

use crate::sim::aircraft::{LateralState, LinearLateralModel};

/// The lateral state, dead-reckoned between measurements.
#[derive(Debug, Clone, Copy)]
pub struct DeadReckoning {
    model: LinearLateralModel,
    x: LateralState,
}

impl DeadReckoning {
    pub fn new(model: LinearLateralModel) -> Self {
        Self {
            model,
            x: LateralState::default(),
        }
    }

    /// A measurement of the whole state: the estimate is it.
    pub fn reset(&mut self, x: LateralState) {
        self.x = x;
    }

    /// Advances the estimate by `dt` s with the surfaces `u = [δa, δr]` (rad) held, eq. (15).
    pub fn propagate(&mut self, u: [f64; 2], dt: f64) {
        if dt > 0.0 && dt.is_finite() && u.iter().all(|v| v.is_finite()) {
            self.model.step_rk4(&mut self.x, u, dt);
        }
    }

    /// What is still measured replaces its part of the estimate: (bank, sideslip) from the
    /// attitude, (roll rate, yaw rate) from the gyros.
    pub fn correct(&mut self, attitude: Option<(f64, f64)>, rates: Option<(f64, f64)>) {
        if let Some((bank, beta)) = attitude {
            self.x.bank_rad = bank;
            self.x.sideslip_rad = beta;
        }
        if let Some((p, r)) = rates {
            self.x.roll_rate_rad_s = p;
            self.x.yaw_rate_rad_s = r;
        }
    }

    pub fn state(&self) -> LateralState {
        self.x
    }

    /// The estimate, for a checkpoint.
    pub fn to_array(&self) -> [f64; 4] {
        self.x.to_array()
    }

    pub fn set(&mut self, x: [f64; 4]) {
        self.x = LateralState::from_array(x);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::roll_autopilot::{AileronLimits, RollAutopilot, RollGains};
    use crate::sim::aircraft::{AircraftFile, LateralCoefficients};

    fn aircraft() -> (LateralCoefficients, LinearLateralModel) {
        let text = include_str!("../../../../config/aircraft/heavy-transport.toml");
        let file = AircraftFile::from_toml_str(text, "heavy-transport.toml").unwrap();
        let c = LateralCoefficients::at(&file, &file.flight_condition());
        (c, LinearLateralModel::from_coefficients(&c))
    }

    /// The roll law of the default deployment (T_γ 1 s, ξ 0.85, T_int 3.5 s), unlimited.
    fn law(c: &LateralCoefficients) -> RollAutopilot {
        let g = RollGains::design(c, 1.0, 0.85, 3.5).unwrap();
        RollAutopilot::new(g, AileronLimits::deflection(0.5))
    }

    #[test]
    fn flying_the_law_on_the_estimate_rolls_the_model_wings_level() {
        // The estimate and the "aircraft" are the same model here: the law closes on the
        // estimate alone and the truth, driven by the same surfaces, follows it to wings level.
        let (c, model) = aircraft();
        let mut ap = law(&c);
        let start = LateralState {
            bank_rad: 30f64.to_radians(),
            roll_rate_rad_s: 0.02,
            ..Default::default()
        };
        let mut truth = start;
        let mut dr = DeadReckoning::new(model);
        dr.reset(start);
        let dt = 0.01;
        for _ in 0..(30.0 / dt) as usize {
            let e = dr.state();
            let u = ap.step_full(
                0.0,
                e.bank_rad,
                e.roll_rate_rad_s,
                e.yaw_rate_rad_s,
                e.sideslip_rad,
                dt,
            );
            let u = [u.0, u.1];
            model.step_rk4(&mut truth, u, dt);
            dr.propagate(u, dt);
        }
        assert!(truth.bank_rad.abs() < 1f64.to_radians(), "{truth:?}");
        assert!(truth.sideslip_rad.abs() < 5f64.to_radians(), "{truth:?}");
    }

    #[test]
    fn a_measured_part_replaces_the_estimate_and_bad_input_is_ignored() {
        let (_, model) = aircraft();
        let mut dr = DeadReckoning::new(model);
        dr.reset(LateralState {
            bank_rad: 0.5,
            ..Default::default()
        });
        let before = dr.state();
        dr.propagate([f64::NAN, 0.0], 0.01);
        dr.propagate([0.0, 0.0], -1.0);
        assert_eq!(dr.state(), before);
        dr.propagate([0.0, 0.0], 0.1);
        assert_ne!(dr.state(), before);
        dr.correct(Some((0.1, 0.02)), None);
        assert_eq!(dr.state().bank_rad, 0.1);
        assert_eq!(dr.state().sideslip_rad, 0.02);
        dr.correct(None, Some((0.3, 0.4)));
        assert_eq!(dr.state().roll_rate_rad_s, 0.3);
        assert_eq!(dr.state().yaw_rate_rad_s, 0.4);
    }
}

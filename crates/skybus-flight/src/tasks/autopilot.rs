//! The roll autopilot service's task: the astatic PID-P roll law (roll paper eq. 29, 34–37)
//! with the yaw-rate cross-feed (20), and the astatic zero-sideslip rudder loop (40–50), flying
//! the scenario's bank commands. Rates come from the gyro filter; bank and sideslip from the
//! attitude topic (the plant's truth stands in for an AHRS and a sideslip vane).

use super::{BuildCtx, InputHealth};
use crate::algo::roll_autopilot::{AileronLimits, RollAutopilot, RollGains};
use crate::algo::sideslip::{Decoupling, RudderLimits, SideslipGains, SideslipLoop};
use crate::algo::wings_level::DeadReckoning;
use crate::msg::{AircraftState, AutopilotGains, BankCommand, FilteredRate, SurfaceCommand};
use crate::settings::BankStep;
use crate::settings::{DecouplingMode, RollAutopilotSettings};
use crate::sim::aircraft::{
    AircraftFile, FlightCondition, LateralCoefficients, LateralState, LinearLateralModel,
};
use skybus::bus::{Reader, Writer};
use skybus::exec::{Release, StateIn, StateOut, Task};
use skybus::msg::{flags, Header};
use skybus::report::PortReport;

pub struct AutopilotTask {
    rates: Reader<FilteredRate>,
    attitude: Reader<AircraftState>,
    out: Writer<SurfaceCommand>,
    gains_out: Writer<AutopilotGains>,
    /// The design point and gains, republished every release for the stability monitor.
    gains: AutopilotGains,
    law: RollAutopilot,
    steps: Vec<BankStep>,
    /// The `bank` input, when wired: the bank target comes from it instead of the scenario.
    bank_in: Option<Reader<BankCommand>>,
    /// The last valid bank target from `bank_in`, rad: held while the source is stale.
    commanded: f64,
    last: Option<SurfaceCommand>,
    health: InputHealth,
    /// Slewed bank command, rad, and its slew limit, rad/s (0 = none).
    bank_cmd: f64,
    bank_rate: f64,
    /// Logical time of the last release (checkpointed): a restarted incarnation integrates
    /// across the releases its predecessor's death cost, not just one period.
    last_release_ns: Option<u64>,
    /// Releases' time lost to a death, ns, added to the next release that flies.
    pending_gap_ns: u64,
    /// Set by a restore, cleared by the first release after it.
    resumed: bool,
    /// The degraded mode: how long inputs may be stale before the autopilot disengages, ns,
    /// whether it re-engages once they are back, and the dead-reckoned lateral state it flies
    /// wings level on meanwhile.
    disengage_after_ns: u64,
    reengage: bool,
    estimate: DeadReckoning,
    /// Logical time of the first release of the current stale spell.
    stale_since_ns: Option<u64>,
    disengaged: bool,
    modes: ModeLog,
}

/// Mode changes with their logical times, kept without allocating at a release.
struct ModeLog {
    changes: Vec<(u64, Mode)>,
    disengagements: u64,
    reengagements: u64,
    degraded_releases: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// Inputs stale past the limit: wings level on the dead-reckoned state, flag DISENGAGED.
    Disengaged,
    /// Inputs fresh again: the scenario's bank command is flown again.
    Engaged,
}

impl ModeLog {
    const KEPT: usize = 64;

    fn new() -> Self {
        Self {
            changes: Vec::with_capacity(Self::KEPT),
            disengagements: 0,
            reengagements: 0,
            degraded_releases: 0,
        }
    }

    fn change(&mut self, t_ns: u64, m: Mode) {
        match m {
            Mode::Disengaged => self.disengagements += 1,
            Mode::Engaged => self.reengagements += 1,
        }
        if self.changes.len() < Self::KEPT {
            self.changes.push((t_ns, m));
        }
    }
}

/// Why the desired dynamics cannot be flown on this aircraft.
#[derive(Debug, thiserror::Error)]
#[error("`roll_autopilot.{field}`: {problem}")]
pub struct DesignError {
    /// The deployment key at fault.
    pub field: &'static str,
    pub problem: String,
}

/// The load factor a transport-category aircraft is designed for (CS/FAR 25.337: 2.5 g).
pub const MAX_LOAD_FACTOR: f64 = 2.5;

/// Whether `file` can fly every commanded bank at `cond`, before anything flies it: the steady
/// turn's load factor 1/cos γ within [`MAX_LOAD_FACTOR`], its aileron and rudder trim, eq. (9)
/// at the turn rates of eq. (6), within 90 % of the surfaces' travel, and the command's slew rate
/// at most half the roll rate that full aileron holds against roll damping
/// (|M̄x^δa·δa_max / M̄x^ωx|). The error names the deployment key and the numbers.
pub fn check_bank_commands(
    file: &AircraftFile,
    cond: &FlightCondition,
    steps: &[BankStep],
    slew_deg_s: f64,
) -> Result<(), BankRefusal> {
    let c = LateralCoefficients::at(file, cond);
    let lim = file.surface_limits();
    // The aileron and rudder a steady turn at `bank` needs, eq. (9), with the aircraft's.
    let trims = |bank: f64| {
        let (wy, _, wx) = crate::sim::aircraft::turn_trim(
            crate::sim::aircraft::STANDARD_GRAVITY,
            cond.speed_m_s,
            cond.pitch_rad,
            bank,
            0.0,
        );
        let (da, dr) = c.control_trim(wy, wx);
        [
            ("aileron", da, lim.aileron_max_rad),
            ("rudder", dr, lim.rudder_max_rad),
        ]
    };
    let flyable = |bank: f64| {
        1.0 / bank.cos() <= MAX_LOAD_FACTOR
            && trims(bank).iter().all(|(_, t, max)| t.abs() <= 0.9 * max)
    };
    for (i, s) in steps.iter().enumerate() {
        let key = format!("scenario.bank_step[{i}].bank_deg");
        let bank = s.bank_deg.to_radians();
        if flyable(bank) {
            continue;
        }
        // The largest bank of the same sense that passes (every check grows with |bank|).
        let (mut ok, mut bad) = (0.0_f64, bank.abs());
        for _ in 0..60 {
            let mid = 0.5 * (ok + bad);
            if flyable(mid.copysign(bank)) {
                ok = mid;
            } else {
                bad = mid;
            }
        }
        let largest = (ok.to_degrees() * 10.0).floor() / 10.0;
        let fix = format!("command |bank| ≤ {largest:.1}° for this aircraft at this flight condition (e.g. --set {}={:.1})", key.replace("bank_step[", "bank_step.").replace(']', ""), largest.copysign(s.bank_deg));
        let n = 1.0 / bank.cos();
        if n > MAX_LOAD_FACTOR {
            return Err(BankRefusal {
                message: format!("key `{key}`: a steady {}° turn needs {n:.2} g, beyond the {MAX_LOAD_FACTOR} g the aircraft is built for", s.bank_deg),
                fix,
            });
        }
        let (what, trim, max) = trims(bank)
            .into_iter()
            .find(|(_, t, max)| t.abs() > 0.9 * max)
            .expect("one surface is beyond its limit");
        return Err(BankRefusal {
            message: format!(
                "key `{key}`: a steady {}° turn needs {:.2}° of {what}, beyond 90 % of the {:.2}° the aircraft has",
                s.bank_deg,
                trim.to_degrees(),
                max.to_degrees()
            ),
            fix,
        });
    }
    let p_max = (c.mx_aileron * lim.aileron_max_rad / c.mx_omega_x).abs();
    if slew_deg_s > 0.0 && slew_deg_s.to_radians() > 0.5 * p_max {
        let largest = ((0.5 * p_max).to_degrees() * 10.0).floor() / 10.0;
        return Err(BankRefusal {
            message: format!(
                "key `roll_autopilot.bank_command_rate_deg_s`: {slew_deg_s}°/s is more than half the {:.1}°/s roll rate full aileron gives this aircraft",
                p_max.to_degrees()
            ),
            fix: format!("slew the bank command at most {largest:.1}°/s (--set roll_autopilot.bank_command_rate_deg_s={largest:.1})"),
        });
    }
    Ok(())
}

/// Why bank commands cannot be flown, and the largest values that can.
#[derive(Debug, Clone, PartialEq)]
pub struct BankRefusal {
    pub message: String,
    /// Names the limit that passes.
    pub fix: String,
}

/// Designs the autopilot from the aircraft and the desired dynamics: the PID-P roll law
/// (28, 34, 36) and, when enabled, the zero-sideslip rudder loop (45, 46) — and checks that the
/// resulting full closed loop (51) is stable. Used by the task at start-up and by admission
/// (`check`/`run`), so a deployment that cannot be flown is refused before anything starts.
pub fn design(
    file: &AircraftFile,
    cond: &FlightCondition,
    s: &RollAutopilotSettings,
) -> Result<(RollAutopilot, AutopilotGains), DesignError> {
    let c = LateralCoefficients::at(file, cond);
    let roll = design_roll_gains(&c, s)?;
    let surface = file.surface_limits();
    // The law limits deflection only: the rate limit is the actuator's (the plant's). A law
    // that rate-limits its own output saturates on sensor noise, and its anti-windup then
    // freezes the integrator half the time.
    let mut law = RollAutopilot::new(roll, AileronLimits::deflection(surface.aileron_max_rad));
    let mut gains = roll_law_gains(cond, s, law.gains());
    if s.sideslip_loop {
        let y = design_sideslip_gains(&c, s)?;
        gains.sideslip_mode = match s.decoupling {
            DecouplingMode::None => 1,
            DecouplingMode::TurnRate => 2,
            DecouplingMode::Full => 3,
        };
        gains.mu_omega_y = y.mu_omega_y;
        gains.eta_beta = y.eta_beta;
        gains.eta_beta_int = y.eta_beta_int;
        law = law.with_sideslip(SideslipLoop::new(
            y,
            RudderLimits::deflection(surface.rudder_max_rad),
        ));
    }
    check_closed_loop(file, &gains, s)?;
    Ok((law, gains))
}

/// The `roll_autopilot` key of a desired-dynamics parameter named `name` by the designs.
fn field_of(name: &str) -> &'static str {
    match name {
        "t_gamma" => "t_gamma_s",
        "xi_gamma" => "xi_gamma",
        "t_int" => "t_integral_s",
        "t_beta" => "t_beta_s",
        "xi_beta" => "xi_beta",
        "t_beta_int" => "t_beta_integral_s",
        _ => "t_gamma_s",
    }
}

/// The PID-P roll law's gains (28, 34, 36) for the desired roll dynamics.
fn design_roll_gains(
    c: &LateralCoefficients,
    s: &RollAutopilotSettings,
) -> Result<RollGains, DesignError> {
    RollGains::design(c, s.t_gamma_s, s.xi_gamma, s.t_integral_s).map_err(|e| DesignError {
        field: match &e {
            crate::algo::roll_autopilot::RollDesignError::NotPositive { name, .. } => {
                field_of(name)
            }
            _ => "t_gamma_s",
        },
        problem: e.to_string(),
    })
}

/// The zero-sideslip rudder loop's gains (45, 46) for the desired sideslip dynamics, with the
/// configured decoupling.
fn design_sideslip_gains(
    c: &LateralCoefficients,
    s: &RollAutopilotSettings,
) -> Result<SideslipGains, DesignError> {
    let decoupling = match s.decoupling {
        DecouplingMode::None => Decoupling::None,
        DecouplingMode::TurnRate => Decoupling::TurnRate,
        DecouplingMode::Full => Decoupling::Full,
    };
    let y = SideslipGains::design(c, s.t_beta_s, s.xi_beta, s.t_beta_integral_s).map_err(|e| {
        DesignError {
            field: match &e {
                crate::algo::sideslip::SideslipDesignError::NotPositive { name, .. } => {
                    field_of(name)
                }
                _ => "t_beta_s",
            },
            problem: e.to_string(),
        }
    })?;
    Ok(y.with_decoupling(decoupling))
}

/// The published design point and roll-law gains (no sideslip loop yet).
fn roll_law_gains(
    cond: &FlightCondition,
    s: &RollAutopilotSettings,
    g: &RollGains,
) -> AutopilotGains {
    AutopilotGains {
        speed_m_s: cond.speed_m_s,
        pitch_rad: cond.pitch_rad,
        t_gamma_s: s.t_gamma_s,
        xi_gamma: s.xi_gamma,
        t_integral_s: s.t_integral_s,
        t_beta_s: s.t_beta_s,
        xi_beta: s.xi_beta,
        t_beta_integral_s: s.t_beta_integral_s,
        k_omega_x: g.k_omega_x,
        k_error: g.k_error,
        k_bank: g.k_bank,
        k_integral: g.k_integral,
        ..Default::default()
    }
}

/// The full closed loop (51) with these gains is stable on this aircraft.
fn check_closed_loop(
    file: &AircraftFile,
    gains: &AutopilotGains,
    s: &RollAutopilotSettings,
) -> Result<(), DesignError> {
    let verdict = super::monitor::analyse(file, gains).map_err(|e| DesignError {
        field: "t_gamma_s",
        problem: e,
    })?;
    if verdict.margin <= 0.0 {
        return Err(DesignError {
            field: if s.sideslip_loop { "t_beta_s" } else { "sideslip_loop" },
            problem: format!(
                "the full closed loop (51) is unstable (slowest root at Re = {:.4} 1/s): these desired dynamics cannot be realised on this aircraft",
                -verdict.margin
            ),
        });
    }
    Ok(())
}

impl AutopilotTask {
    pub fn new(ctx: BuildCtx<'_>) -> Result<Self, String> {
        let fs = ctx.settings()?;
        let (law, gains) = design(
            &ctx.aircraft()?,
            &ctx.flight_condition()?,
            &fs.roll_autopilot,
        )
        .map_err(|e| e.to_string())?;
        let s = &fs.roll_autopilot;
        let model = LinearLateralModel::from_coefficients(&LateralCoefficients::at(
            &ctx.aircraft()?,
            &ctx.flight_condition()?,
        ));
        Ok(Self {
            rates: ctx.reader("rates")?,
            attitude: ctx.reader("attitude")?,
            out: ctx.writer("surfaces")?,
            gains_out: ctx.writer("gains")?,
            gains,
            law,
            steps: fs.scenario.bank_steps.clone(),
            bank_in: if ctx.spec.inputs.contains_key("bank") {
                Some(ctx.reader("bank")?)
            } else {
                None
            },
            commanded: 0.0,
            last: None,
            health: InputHealth::default(),
            bank_cmd: 0.0,
            bank_rate: s.bank_command_rate_deg_s.to_radians(),
            last_release_ns: None,
            pending_gap_ns: 0,
            resumed: false,
            disengage_after_ns: (s.disengage_after_ms * 1e6) as u64,
            reengage: s.reengage,
            estimate: DeadReckoning::new(model),
            stale_since_ns: None,
            disengaged: false,
            modes: ModeLog::new(),
        })
    }

    /// The bank target at logical time `t_ns`, rad: the `bank` input's last valid command when
    /// it is wired (wings level until the first; the last one held while the source is quiet),
    /// else the scenario's.
    fn bank_target(&mut self, t_ns: u64) -> f64 {
        if let Some(r) = self.bank_in.as_mut() {
            let input = r.read_at(t_ns);
            if let (Some(b), false) = (input.value, input.stale) {
                self.commanded = b.bank_rad;
            }
            return self.commanded;
        }
        let t = t_ns as f64 * 1e-9;
        self.steps
            .iter()
            .rev()
            .find(|s| s.at_s <= t)
            .map(|s| s.bank_deg.to_radians())
            .unwrap_or(0.0)
    }

    /// The bank command: `target`, slewed at most `bank_rate` per second.
    fn bank_command(&mut self, target: f64, dt: f64) -> f64 {
        self.bank_cmd = if self.bank_rate > 0.0 {
            let step = self.bank_rate * dt;
            self.bank_cmd + (target - self.bank_cmd).clamp(-step, step)
        } else {
            target
        };
        self.bank_cmd
    }
}

impl AutopilotTask {
    /// One release of the law on `x` (measured, or dead-reckoned while disengaged) towards
    /// `target`, published with the release's valid-from time.
    fn fly(&mut self, r: &Release, target: f64, x: LateralState, origin_ns: u64) {
        // One period, or — on the first release that flies after a restart — the time its
        // predecessor's death cost as well.
        let dt = (r.period_ns + std::mem::take(&mut self.pending_gap_ns)).min(1_000_000_000) as f64
            * 1e-9;
        let bank_cmd = self.bank_command(target, dt);
        let (aileron, rudder) = self.law.step_full(
            bank_cmd,
            x.bank_rad,
            x.roll_rate_rad_s,
            x.yaw_rate_rad_s,
            x.sideslip_rad,
            dt,
        );
        let msg = SurfaceCommand {
            header: Header {
                logical_ns: r.valid_from_ns,
                origin_ns,
                flags: if self.disengaged {
                    flags::DISENGAGED
                } else {
                    0
                },
                ..Default::default()
            },
            aileron_rad: aileron,
            rudder_rad: rudder,
            bank_cmd_rad: bank_cmd,
        };
        if self.out.publish(msg).is_ok() {
            self.last = Some(msg);
        }
        let mut g = self.gains;
        g.header = Header {
            logical_ns: r.valid_from_ns,
            origin_ns,
            ..Default::default()
        };
        let _ = self.gains_out.publish(g);
    }
}

impl Task for AutopilotTask {
    fn connect(&mut self) {
        self.out.connect();
        self.gains_out.connect();
    }

    fn warm_up(&mut self) {
        self.rates.poll();
        self.attitude.poll();
    }

    fn step(&mut self, r: &Release) {
        if std::mem::take(&mut self.resumed) {
            // The releases between the checkpoint's and this one never ran: the surfaces held
            // their command meanwhile, and the integrators resume as if the error had stayed what
            // it is now. (A lane resynced from its sibling's previous release loses none, and so
            // computes exactly what its sibling computes.)
            let last = self.last_release_ns.unwrap_or(r.logical_ns);
            self.pending_gap_ns += r.logical_ns.saturating_sub(last + r.period_ns);
        }
        self.last_release_ns = Some(r.logical_ns);
        let t = r.logical_ns;
        let rates = self.rates.read_at(t);
        let att = self.attitude.read_at(t);
        let missing = rates.value.is_none() || att.value.is_none();
        let hold = self.health.hold(missing, rates.stale || att.stale);
        // The scenario's (or the bank input's) target, read every release even while disengaged.
        let target = self.bank_target(t);
        let period = r.period_ns as f64 * 1e-9;
        if hold {
            let since = *self.stale_since_ns.get_or_insert(t);
            // From the last good state, the estimate goes on with the surfaces as commanded;
            // whatever is still measured closes the loop on itself.
            let u = self
                .last
                .map_or([0.0; 2], |l| [l.aileron_rad, l.rudder_rad]);
            self.estimate.propagate(u, period);
            self.estimate.correct(
                att.value
                    .filter(|_| !att.stale)
                    .map(|a| (a.bank_rad, a.sideslip_rad)),
                rates
                    .value
                    .filter(|_| !rates.stale)
                    .map(|w| (w.roll_rate_rad_s, w.yaw_rate_rad_s)),
            );
            if !self.disengaged && t - since < self.disengage_after_ns {
                // A short outage (a restart): hold the last safe output.
                self.health.republish_held(&mut self.out, self.last, r);
                return;
            }
            if !self.disengaged {
                self.disengaged = true;
                self.modes.change(t, Mode::Disengaged);
            }
            self.modes.degraded_releases += 1;
            let origin = self.last.map_or(0, |l| l.header.origin_ns);
            self.fly(r, 0.0, self.estimate.state(), origin);
            return;
        }
        self.stale_since_ns = None;
        let (Some(w), Some(a)) = (rates.value, att.value) else {
            return;
        };
        let measured = LateralState {
            bank_rad: a.bank_rad,
            roll_rate_rad_s: w.roll_rate_rad_s,
            yaw_rate_rad_s: w.yaw_rate_rad_s,
            sideslip_rad: a.sideslip_rad,
        };
        self.estimate.reset(measured);
        if self.disengaged && self.reengage {
            // Bumpless: the bank command slews from where the wings-level flight left it.
            self.disengaged = false;
            self.modes.change(t, Mode::Engaged);
        }
        let target = if self.disengaged { 0.0 } else { target };
        self.fly(
            r,
            target,
            measured,
            w.header.origin_ns.min(a.header.origin_ns),
        );
    }

    fn ports(&self) -> Vec<PortReport> {
        vec![
            PortReport::of_reader(&self.rates),
            PortReport::of_reader(&self.attitude),
            PortReport::of_writer(&self.out),
            PortReport::of_writer(&self.gains_out),
        ]
        .into_iter()
        .chain(self.bank_in.as_ref().map(PortReport::of_reader))
        .collect()
    }

    fn counters(&self) -> Vec<(&'static str, u64)> {
        let mut c = self.health.counters();
        c.extend([
            ("disengagements", self.modes.disengagements),
            ("reengagements", self.modes.reengagements),
            ("disengaged_releases", self.modes.degraded_releases),
        ]);
        c
    }

    fn notes(&self) -> Vec<String> {
        self.modes
            .changes
            .iter()
            .map(|&(t, m)| match m {
                Mode::Disengaged => format!(
                    "disengaged at logical {:.3} s: inputs stale for {} ms; rolling wings level on the dead-reckoned state",
                    t as f64 * 1e-9,
                    self.disengage_after_ns / 1_000_000
                ),
                Mode::Engaged => format!(
                    "re-engaged at logical {:.3} s: inputs fresh again",
                    t as f64 * 1e-9
                ),
            })
            .collect()
    }

    /// The law's integrators and outputs, the slewed bank command, the held bank target, the
    /// last command (what a hold repeats) and whether the inputs were ever all seen.
    fn checkpoint(&self, out: &mut StateOut) -> bool {
        for v in self.law.memory() {
            out.f64(v);
        }
        out.f64(self.bank_cmd)
            .f64(self.commanded)
            .bool(self.health.armed);
        out.u64(self.last_release_ns.unwrap_or(u64::MAX))
            .u64(self.pending_gap_ns);
        out.u64(self.stale_since_ns.unwrap_or(u64::MAX))
            .bool(self.disengaged);
        for v in self.estimate.to_array() {
            out.f64(v);
        }
        out.bool(self.last.is_some());
        if let Some(l) = &self.last {
            out.message(l);
        }
        true
    }

    fn restore(&mut self, state: &mut StateIn) -> Result<(), String> {
        let mut m = [0.0; 4];
        for v in &mut m {
            *v = state.f64()?;
        }
        let (bank_cmd, commanded, armed) = (state.f64()?, state.f64()?, state.bool()?);
        let last_release = Some(state.u64()?).filter(|&t| t != u64::MAX);
        let pending_gap = state.u64()?;
        let stale_since = Some(state.u64()?).filter(|&t| t != u64::MAX);
        let disengaged = state.bool()?;
        let mut x = [0.0; 4];
        for v in &mut x {
            *v = state.f64()?;
        }
        let last = if state.bool()? {
            Some(state.message::<SurfaceCommand>()?)
        } else {
            None
        };
        state.finish()?;
        self.law.set_memory(m);
        self.bank_cmd = bank_cmd;
        self.commanded = commanded;
        self.health.armed = armed;
        self.last = last;
        self.last_release_ns = last_release;
        self.pending_gap_ns = pending_gap;
        self.stale_since_ns = stale_since;
        self.disengaged = disengaged;
        self.estimate.set(x);
        self.resumed = true;
        Ok(())
    }
}

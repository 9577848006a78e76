//! Scoring a flight: bank captures, sideslip, the deck predictors against the ship's truth,
//! the sensing estimates against their simulated truth, the stability verdict.

use super::record::Recording;
use super::settings::{BankStep, FlightSettings};
use serde::{Deserialize, Serialize};
use skybus::config::Deployment;
use std::fmt::Write as _;

/// Flight results of the scenario.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct FlightReport {
    pub captures: Vec<BankCapture>,
    /// Largest overshoot over the bank captures, deg.
    pub bank_overshoot_deg: f64,
    pub max_sideslip_deg: f64,
    /// Surface commands flown that were held (flag HOLD) because an input was stale.
    pub held_commands: u64,
    /// Surface commands flown with the autopilot disengaged (flag DISENGAGED): wings level on
    /// its dead-reckoned state while its inputs were stale.
    #[serde(default)]
    pub disengaged_commands: u64,
    pub samples: u64,
    /// The stability monitor's last verdict on the autopilot's closed loop.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stability: Option<StabilityReport>,
    /// Sun-direction estimation against the simulated truth (sun-sensor paper).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sun: Option<SunScore>,
    /// INS session corrections against the simulated truth (INS paper).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ins: Option<InsScore>,
    /// The identifier's estimate of the longitudinal unknowns (identification paper).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identification: Option<IdentificationScore>,
    /// Deck-position prediction against the ship simulator's truth (datalink paper).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub datalink: Option<DatalinkScore>,
}

/// The closed loop's characteristic polynomial as the stability monitor last saw it.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct StabilityReport {
    /// "stable" or "unstable".
    pub verdict: String,
    pub margin: f64,
    pub domain_ratio: f64,
    pub coefficients: Vec<f64>,
    pub roots: Vec<[f64; 2]>,
    /// Logical time of that verdict, s.
    pub at_s: f64,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct SunScore {
    pub estimates: u64,
    /// Estimates whose detector signals carried the true direction (a simulator's or a test
    /// rig's); real hardware's carry none, and the errors below cover only the scored ones.
    #[serde(default)]
    pub scored: u64,
    /// Angle between estimate and truth over the scored estimates; absent when none was.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rms_angle_error_rad: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_angle_error_rad: Option<f64>,
    /// Detectors (1-based) the residual test isolated at some point.
    pub isolated_detectors: Vec<usize>,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct IdentificationScore {
    /// u24, u31, u33, u34.
    pub estimated: [f64; 4],
    pub std: [f64; 4],
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth: Option<[f64; 4]>,
    pub k1_columns: [u32; 2],
    pub k2_columns: [u32; 2],
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct InsScore {
    pub sessions: u32,
    /// Outputs with an estimate (once the first session completed).
    #[serde(default)]
    pub outputs: u64,
    /// Of those, the ones whose astro correction carried the true β (a simulator's).
    #[serde(default)]
    pub scored: u64,
    /// RMS of the corrected-β error over the scored outputs, rad; absent when none was.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beta_rms_error_rad: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beta_max_error_rad: Option<f64>,
    /// Measurements normalised over all completed sessions.
    pub rejected_measurements: u32,
}

/// How well each deck predictor did over the run.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct DatalinkScore {
    pub channel: String,
    pub update_period_s: f64,
    pub transport_delay_s: f64,
    /// The paper's constant-course-and-speed predictor (eq. 1–2).
    pub constant_velocity: PredictionError,
    /// skybus's maneuver-aware predictor.
    pub maneuver_aware: PredictionError,
    /// The same, excluding each maneuver change's information-free time: from the change until
    /// the first update that reports it arrives.
    pub constant_velocity_steady: PredictionError,
    pub maneuver_aware_steady: PredictionError,
    /// RMS heave prediction error of the maneuver-aware predictor, m.
    pub heave_rms_m: f64,
    pub predictions: u64,
    pub stale_predictions: u64,
    pub rejected_updates: u32,
}

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct PredictionError {
    pub rms_m: f64,
    pub max_m: f64,
    pub samples: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BankCapture {
    pub at_s: f64,
    pub from_deg: f64,
    pub to_deg: f64,
    pub overshoot_deg: f64,
    /// Time after the step until |bank − target| stays below 1°, s (None = never).
    pub settling_s: Option<f64>,
    pub final_error_deg: f64,
}

/// Bank-capture scoring from the recorded true attitude and the scenario's bank steps.
pub fn flight(dep: &Deployment, d: &FlightSettings, rec: &Recording) -> FlightReport {
    let att = &rec.attitude;
    let captures = bank_captures(&d.scenario.bank_steps, att);
    FlightReport {
        identification: identification_score(rec),
        sun: sun_score(rec),
        ins: ins_score(rec),
        datalink: datalink_score(dep, d, rec),
        stability: stability_report(rec),
        bank_overshoot_deg: captures.iter().map(|c| c.overshoot_deg).fold(0.0, f64::max),
        max_sideslip_deg: att
            .iter()
            .map(|a| a.2.to_degrees().abs())
            .fold(0.0, f64::max),
        captures,
        held_commands: rec.held_commands,
        disengaged_commands: rec.disengaged_commands,
        samples: att.len() as u64,
    }
}

/// The capture of each bank step that has attitude samples before the next step (the first
/// step counts only if it commands a bank).
fn bank_captures(steps: &[BankStep], att: &[(u64, f64, f64)]) -> Vec<BankCapture> {
    let mut captures = Vec::new();
    for (i, st) in steps.iter().enumerate() {
        let from = if i == 0 { 0.0 } else { steps[i - 1].bank_deg };
        if i == 0 && st.bank_deg == 0.0 {
            continue;
        }
        let t0 = (st.at_s * 1e9) as u64;
        let t1 = steps
            .get(i + 1)
            .map(|n| (n.at_s * 1e9) as u64)
            .unwrap_or(u64::MAX);
        let seg: Vec<_> = att.iter().filter(|(t, _, _)| *t >= t0 && *t < t1).collect();
        if seg.is_empty() {
            continue;
        }
        captures.push(bank_capture(st, from, t0, &seg));
    }
    captures
}

/// How the attitude samples `seg` from `t0` on captured the step `st` from bank `from`.
fn bank_capture(st: &BankStep, from: f64, t0: u64, seg: &[&(u64, f64, f64)]) -> BankCapture {
    let dir = (st.bank_deg - from).signum();
    let mut overshoot: f64 = 0.0;
    let mut last_out = None;
    for (t, bank, _) in seg {
        let b = bank.to_degrees();
        overshoot = overshoot.max((b - st.bank_deg) * dir);
        if (b - st.bank_deg).abs() > 1.0 {
            last_out = Some(*t);
        }
    }
    let end_t = seg.last().map(|s| s.0).unwrap_or(t0);
    let settling_s = match last_out {
        None => Some(0.0),
        Some(t) if t < end_t => Some((t - t0) as f64 / 1e9),
        _ => None,
    };
    let final_error_deg = seg
        .last()
        .map(|s| s.1.to_degrees() - st.bank_deg)
        .unwrap_or(0.0);
    BankCapture {
        at_s: st.at_s,
        from_deg: from,
        to_deg: st.bank_deg,
        overshoot_deg: overshoot.max(0.0),
        settling_s,
        final_error_deg,
    }
}

/// The identifier's last estimate, if it made one.
fn identification_score(rec: &Recording) -> Option<IdentificationScore> {
    rec.last_identification.map(|e| IdentificationScore {
        estimated: e.estimate,
        std: e.std,
        truth: (e.has_truth == 1).then_some(e.truth),
        k1_columns: e.k1_columns,
        k2_columns: e.k2_columns,
    })
}

/// The sun-direction estimates' errors and isolated detectors, if there were estimates.
fn sun_score(rec: &Recording) -> Option<SunScore> {
    (!rec.sun.is_empty()).then(|| {
        let iso = rec.sun.iter().fold(0u64, |m, s| m | s.1);
        let errors = Errors::of(rec.sun.iter().filter_map(|s| s.0));
        SunScore {
            estimates: rec.sun.len() as u64,
            scored: errors.n,
            rms_angle_error_rad: errors.rms(),
            max_angle_error_rad: errors.max(),
            isolated_detectors: (0..64)
                .filter(|i| iso >> i & 1 == 1)
                .map(|i| i + 1)
                .collect(),
        }
    })
}

/// The INS corrections' errors and normalised measurements, if there were outputs.
fn ins_score(rec: &Recording) -> Option<InsScore> {
    (!rec.ins.is_empty()).then(|| {
        let errors = Errors::of(rec.ins.iter().filter_map(|x| x.1));
        let mut rejected = 0;
        let mut last_session = 0;
        for x in &rec.ins {
            if x.0 == 1 && x.3 != last_session {
                rejected += x.2.count_ones();
                last_session = x.3;
            }
        }
        InsScore {
            sessions: rec.ins.last().map(|x| x.3).unwrap_or(0),
            outputs: rec.ins.len() as u64,
            scored: errors.n,
            beta_rms_error_rad: errors.rms(),
            beta_max_error_rad: errors.max(),
            rejected_measurements: rejected,
        }
    })
}

/// The stability monitor's last verdict, if it gave one.
fn stability_report(rec: &Recording) -> Option<StabilityReport> {
    rec.last_verdict.map(|v| StabilityReport {
        verdict: if v.stable == 1 { "stable" } else { "unstable" }.into(),
        margin: v.margin,
        domain_ratio: v.domain_ratio,
        coefficients: v.coefficients[..=v.order as usize].to_vec(),
        roots: (0..v.order as usize)
            .map(|i| [v.roots_re[i], v.roots_im[i]])
            .collect(),
        at_s: v.header.logical_ns as f64 * 1e-9,
    })
}

/// Errors of both deck predictors against the ship's truth at the same instants.
pub fn datalink_score(
    dep: &Deployment,
    d: &FlightSettings,
    rec: &Recording,
) -> Option<DatalinkScore> {
    if rec.predictions.is_empty() || rec.ship.is_empty() {
        return None;
    }
    let link = dep
        .tasks()
        .find(|(_, t)| t.kind == "ship-datalink")
        .map(|(_, t)| t.clone());
    let period_s = d.datalink.channel.period_us() as f64 * 1e-6;
    let delay_s = link
        .as_ref()
        .map(|t| t.deadline_us() as f64 * 1e-6)
        .unwrap_or(0.0);
    let truth: std::collections::HashMap<u64, (f64, f64, f64)> =
        rec.ship.iter().map(|s| (s.0, (s.1, s.2, s.3))).collect();
    let changes: Vec<f64> = d.ship.maneuvers.iter().map(|m| m.at_s).collect();
    let mut acc = [(0.0f64, 0.0f64, 0u64); 4]; // cv, ma, cv steady, ma steady: (sum sq, max, n)
    let mut heave = (0.0, 0u64);
    let mut stale = 0;
    let mut n = 0;
    for p in &rec.predictions {
        let Some(&(x, y, h)) = truth.get(&p.0) else {
            continue;
        };
        n += 1;
        stale += p.6 as u64;
        let t = p.0 as f64 * 1e-3;
        // Information-free time: from a maneuver change until the first update that reports it
        // arrives. No predictor can know about a maneuver before that.
        let steady = !changes
            .iter()
            .any(|&c| t >= c && t < (c / period_s).ceil() * period_s + delay_s);
        let ecv = ((p.1 - x).powi(2) + (p.2 - y).powi(2)).sqrt();
        let ema = ((p.3 - x).powi(2) + (p.4 - y).powi(2)).sqrt();
        for (i, e) in [(0, ecv), (1, ema)] {
            let mut put = |k: usize| {
                acc[k].0 += e * e;
                acc[k].1 = acc[k].1.max(e);
                acc[k].2 += 1;
            };
            put(i);
            if steady {
                put(i + 2);
            }
        }
        heave.0 += (p.5 - h).powi(2);
        heave.1 += 1;
    }
    let err = |k: usize| PredictionError {
        rms_m: if acc[k].2 > 0 {
            (acc[k].0 / acc[k].2 as f64).sqrt()
        } else {
            0.0
        },
        max_m: acc[k].1,
        samples: acc[k].2,
    };
    Some(DatalinkScore {
        channel: format!("{:?}", d.datalink.channel).to_lowercase(),
        update_period_s: period_s,
        transport_delay_s: delay_s,
        constant_velocity: err(0),
        maneuver_aware: err(1),
        constant_velocity_steady: err(2),
        maneuver_aware_steady: err(3),
        heave_rms_m: if heave.1 > 0 {
            (heave.0 / heave.1 as f64).sqrt()
        } else {
            0.0
        },
        predictions: n,
        stale_predictions: stale,
        rejected_updates: rec.predictions.last().map(|p| p.7).unwrap_or(0),
    })
}

/// Errors of the estimates that could be scored against a truth: real hardware's carry none.
struct Errors {
    n: u64,
    sum_sq: f64,
    max_abs: f64,
}

impl Errors {
    fn of(errors: impl Iterator<Item = f64>) -> Self {
        errors.fold(
            Errors {
                n: 0,
                sum_sq: 0.0,
                max_abs: 0.0,
            },
            |e, x| Errors {
                n: e.n + 1,
                sum_sq: e.sum_sq + x * x,
                max_abs: e.max_abs.max(x.abs()),
            },
        )
    }

    fn rms(&self) -> Option<f64> {
        (self.n > 0).then(|| (self.sum_sq / self.n as f64).sqrt())
    }

    fn max(&self) -> Option<f64> {
        (self.n > 0).then_some(self.max_abs)
    }
}

/// "angle error RMS …, max …" over the scored estimates, or that there was no truth to score.
fn error_text(what: &str, scored: u64, of: u64, rms: Option<f64>, max: Option<f64>) -> String {
    match (rms, max) {
        (Some(rms), Some(max)) if scored == of => {
            format!("{what} RMS {rms:.2e} rad, max {max:.2e} rad")
        }
        (Some(rms), Some(max)) => {
            format!("{what} RMS {rms:.2e} rad, max {max:.2e} rad over the {scored} with a truth")
        }
        _ => "unscored (no truth: real measurements)".into(),
    }
}

/// What the printed report says of a flight.
pub fn text(f: &FlightReport) -> String {
    let mut s = String::new();
    if f.samples == 0
        && f.captures.is_empty()
        && f.datalink.is_none()
        && f.sun.is_none()
        && f.ins.is_none()
        && f.identification.is_none()
        && f.stability.is_none()
    {
        return s; // no flight in this deployment
    }
    let _ = writeln!(s, "\nFLIGHT");
    write_bank_lines(&mut s, f);
    if let Some(st) = &f.stability {
        write_stability_line(&mut s, st);
    }
    if let Some(sun) = &f.sun {
        write_sun_line(&mut s, sun);
    }
    if let Some(ins) = &f.ins {
        write_ins_line(&mut s, ins);
    }
    if let Some(id) = &f.identification {
        write_identification_line(&mut s, id);
    }
    if let Some(dl) = &f.datalink {
        write_datalink_line(&mut s, dl);
    }
    s
}

/// The bank captures, one line each, and the overshoot, sideslip and held-command summary.
fn write_bank_lines(s: &mut String, f: &FlightReport) {
    for c in &f.captures {
        let settle = c
            .settling_s
            .map(|v| format!("{v:.2} s"))
            .unwrap_or_else(|| "never".into());
        let _ = writeln!(
            s,
            "bank {:>6.1}° → {:>6.1}° at {:>5.1} s: overshoot {:.3}°, settles (±1°) in {}, final error {:.3}°",
            c.from_deg, c.to_deg, c.at_s, c.overshoot_deg, settle, c.final_error_deg
        );
    }
    // An aircraft flew (or its autopilot commanded): a sensing-only deployment has no attitude.
    if f.samples > 0 || f.held_commands > 0 || f.disengaged_commands > 0 {
        let _ = writeln!(
            s,
            "max bank overshoot {:.3}°, max |sideslip| {:.3}°, held surface commands {}, disengaged {}",
            f.bank_overshoot_deg, f.max_sideslip_deg, f.held_commands, f.disengaged_commands
        );
    }
}

/// The stability monitor's verdict.
fn write_stability_line(s: &mut String, st: &StabilityReport) {
    let _ = writeln!(
        s,
        "stability monitor (at {:.1} s): closed loop {} — margin {:.4} 1/s, domain ratio {:.3}, polynomial {:?}",
        st.at_s, st.verdict, st.margin, st.domain_ratio,
        st.coefficients.iter().map(|c| format!("{c:.4}")).collect::<Vec<_>>()
    );
}

/// The sun sensor's estimates and their errors.
fn write_sun_line(s: &mut String, sun: &SunScore) {
    let _ = writeln!(
        s,
        "sun sensor: {} estimates, {}; isolated detectors {:?}",
        sun.estimates,
        error_text(
            "angle error",
            sun.scored,
            sun.estimates,
            sun.rms_angle_error_rad,
            sun.max_angle_error_rad
        ),
        sun.isolated_detectors
    );
}

/// The INS corrector's sessions and their errors.
fn write_ins_line(s: &mut String, ins: &InsScore) {
    let _ = writeln!(
        s,
        "INS corrector: {} sessions, {}; {} measurements normalised",
        ins.sessions,
        error_text(
            "corrected β error",
            ins.scored,
            ins.outputs,
            ins.beta_rms_error_rad,
            ins.beta_max_error_rad
        ),
        ins.rejected_measurements
    );
}

/// The identifier's estimate, its σ and the truth when known.
fn write_identification_line(s: &mut String, id: &IdentificationScore) {
    let _ = writeln!(
        s,
        "identifier: u24, u31, u33, u34 = {:?} ± {:?}{}; splitting K1 {:?}, K2 {:?}",
        id.estimated.map(|v| (v * 1e4).round() / 1e4),
        id.std.map(|v| (v * 1e4).round() / 1e4),
        id.truth
            .map(|t| format!(" (true {t:?})"))
            .unwrap_or_default(),
        id.k1_columns,
        id.k2_columns
    );
}

/// The deck predictors' errors.
fn write_datalink_line(s: &mut String, dl: &DatalinkScore) {
    let _ = writeln!(
        s,
        "deck prediction over {} ({:.3} s updates, {:.3} s delay), horizontal error RMS/max: constant course {:.4}/{:.4} m, \
maneuver-aware {:.4}/{:.4} m; away from maneuver onsets {:.4}/{:.4} vs {:.4}/{:.4} m; heave RMS {:.3} m; {} stale, {} rejected updates",
        dl.channel, dl.update_period_s, dl.transport_delay_s, dl.constant_velocity.rms_m, dl.constant_velocity.max_m,
        dl.maneuver_aware.rms_m, dl.maneuver_aware.max_m, dl.constant_velocity_steady.rms_m, dl.constant_velocity_steady.max_m,
        dl.maneuver_aware_steady.rms_m, dl.maneuver_aware_steady.max_m, dl.heave_rms_m, dl.stale_predictions, dl.rejected_updates
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{InsCorrection, SunEstimate};
    use crate::DEFAULT_DEPLOYMENT;
    use skybus::msg::Message;

    fn observe<T: Message>(rec: &mut Recording, m: &T) {
        // SAFETY: a message is plain old data; the slice covers exactly the value.
        let bytes = unsafe {
            core::slice::from_raw_parts(m as *const T as *const u8, core::mem::size_of::<T>())
        };
        rec.observe(T::TYPE_NAME, bytes);
    }

    fn score(rec: &Recording) -> FlightReport {
        let dep = Deployment::parse(DEFAULT_DEPLOYMENT, "default.toml").unwrap();
        let settings = FlightSettings::parse(&dep, "default.toml").unwrap();
        flight(&dep, &settings, rec)
    }

    fn sun(direction: [f64; 3], truth: Option<[f64; 3]>) -> SunEstimate {
        SunEstimate {
            direction,
            has_truth: truth.is_some() as u32,
            true_direction: truth.unwrap_or_default(),
            ..Default::default()
        }
    }

    fn ins(beta: f64, truth: Option<f64>) -> InsCorrection {
        InsCorrection {
            beta_rad: beta,
            mode: 2,
            sessions: 1,
            has_truth: truth.is_some() as u32,
            true_beta_rad: truth.unwrap_or_default(),
            ..Default::default()
        }
    }

    /// Real hardware's measurements carry no truth: the report counts their estimates and
    /// scores none of them, where a zero "truth" would have scored a sun direction 90° off and
    /// a β error as large as β itself.
    #[test]
    fn estimates_without_a_truth_are_counted_and_not_scored() {
        let mut rec = Recording::default();
        for _ in 0..3 {
            observe(&mut rec, &sun([0.0, 0.0, 1.0], None));
            observe(&mut rec, &ins(2.0e-3, None));
        }
        let f = score(&rec);
        let (s, i) = (f.sun.as_ref().unwrap(), f.ins.as_ref().unwrap());
        assert_eq!((s.estimates, s.scored), (3, 0));
        assert_eq!((s.rms_angle_error_rad, s.max_angle_error_rad), (None, None));
        assert_eq!((i.outputs, i.scored), (3, 0));
        assert_eq!((i.beta_rms_error_rad, i.beta_max_error_rad), (None, None));
        let json = serde_json::to_value(&f).unwrap();
        assert!(json["sun"].get("rms_angle_error_rad").is_none(), "{json}");
        assert!(json["ins"].get("beta_rms_error_rad").is_none(), "{json}");
        let t = text(&f);
        assert!(
            t.contains("sun sensor: 3 estimates, unscored (no truth"),
            "{t}"
        );
        assert!(
            t.contains("INS corrector: 1 sessions, unscored (no truth"),
            "{t}"
        );
        // No aircraft flew: no attitude figures of one.
        assert!(!t.contains("max bank overshoot"), "{t}");
    }

    /// With a truth, only the estimates that carried one are scored, and the text says over how
    /// many when some did not.
    #[test]
    fn only_estimates_with_a_truth_are_scored() {
        let mut rec = Recording::default();
        let tilt = 1.0e-3f64;
        observe(
            &mut rec,
            &sun([tilt.sin(), 0.0, tilt.cos()], Some([0.0, 0.0, 1.0])),
        );
        observe(&mut rec, &sun([0.0, 1.0, 0.0], None));
        observe(&mut rec, &ins(1.0e-3, Some(1.0e-3 - 3.0e-5)));
        observe(&mut rec, &ins(2.0e-3, Some(2.0e-3 + 4.0e-5)));
        let f = score(&rec);
        let s = f.sun.as_ref().unwrap();
        assert_eq!((s.estimates, s.scored), (2, 1));
        assert!(
            (s.rms_angle_error_rad.unwrap() - tilt).abs() < 1e-12,
            "{s:?}"
        );
        let i = f.ins.as_ref().unwrap();
        assert_eq!((i.outputs, i.scored), (2, 2));
        assert!(
            (i.beta_max_error_rad.unwrap() - 4.0e-5).abs() < 1e-12,
            "{i:?}"
        );
        let rms = ((3.0e-5f64.powi(2) + 4.0e-5f64.powi(2)) / 2.0).sqrt();
        assert!((i.beta_rms_error_rad.unwrap() - rms).abs() < 1e-12, "{i:?}");
        let t = text(&f);
        assert!(t.contains("over the 1 with a truth"), "{t}");
        assert!(!t.contains("over the 2 with a truth"), "{t}");
    }
}

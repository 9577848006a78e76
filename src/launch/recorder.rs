//! Records topics of a running deployment to CSV (`DIR/record/<topic>.csv`) from the launcher
//! process, off the real-time path, and keeps what the flight scoring needs.
//!
//! Columns: `logical_ns,seq,flags,origin_ns,publish_ns,<payload fields>`; f64 in shortest
//! round-trip form, so equal text is equal bits (the determinism test compares these files).

use crate::bus::{qos, Bus, Domain, Reader};
use crate::msg::{
    flags, AircraftState, AutopilotGains, BankCommand, DatalinkMessage, DeckPrediction,
    FilteredRate, GyroSample, IdentificationEstimate, InsCorrection, Message, MsgKind, ShipState,
    StabilityVerdict, SunEstimate, SurfaceCommand,
};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;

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
    /// Rows written per topic.
    pub rows: Vec<(String, u64)>,
    /// Ship truth by time: (t_ms, x, y, heave).
    pub ship: Vec<(u64, f64, f64, f64)>,
    /// Deck predictions: (t_ms, cv_x, cv_y, ma_x, ma_y, heave, stale, rejected updates).
    pub predictions: Vec<(u64, f64, f64, f64, f64, f64, bool, u32)>,
    /// Sun estimates: (angle error rad, isolated mask).
    pub sun: Vec<(f64, u64)>,
    /// INS outputs with an estimate: (mode, β error rad, rejected mask, sessions).
    pub ins: Vec<(u32, f64, u64, u32)>,
    /// The last identification estimate seen.
    pub last_identification: Option<IdentificationEstimate>,
    /// The last stability verdict seen.
    pub last_verdict: Option<StabilityVerdict>,
    /// Samples the recorder's own readers lost or rejected (should be 0).
    pub lost: u64,
}

trait TopicTap {
    fn poll(&mut self, rec: &mut Recording);
    fn finish(&mut self, rec: &mut Recording);
}

struct Tap<T: Message> {
    reader: Reader<T>,
    out: BufWriter<File>,
    rows: u64,
    line: String,
}

impl<T: Message> TopicTap for Tap<T> {
    fn poll(&mut self, rec: &mut Recording) {
        let Self {
            reader,
            out,
            rows,
            line,
        } = self;
        reader.poll_with(|m| {
            let h = m.header();
            line.clear();
            use std::fmt::Write as _;
            let _ = write!(
                line,
                "{},{},{},{},{}",
                h.logical_ns, h.seq, h.flags, h.origin_ns, h.publish_ns
            );
            m.write_csv(line);
            line.push('\n');
            let _ = out.write_all(line.as_bytes());
            *rows += 1;
            observe(m, rec);
        });
    }
    fn finish(&mut self, rec: &mut Recording) {
        let _ = self.out.flush();
        let s = self.reader.stats();
        rec.lost += s.dropped + s.rejected;
        rec.rows.push((self.reader.topic().to_string(), self.rows));
    }
}

/// Type-directed scoring hooks (aircraft attitude, held commands).
fn observe<T: Message>(m: &T, rec: &mut Recording) {
    let any = m as &dyn std::any::Any;
    if let Some(s) = any.downcast_ref::<AircraftState>() {
        rec.attitude
            .push((s.header.logical_ns, s.bank_rad, s.sideslip_rad));
        rec.surfaces
            .push((s.header.logical_ns, s.aileron_rad, s.rudder_rad));
    } else if let Some(c) = any.downcast_ref::<SurfaceCommand>() {
        rec.bank_commands
            .push((c.header.logical_ns, c.bank_cmd_rad));
        if c.header.flags & flags::HOLD != 0 {
            rec.held_commands += 1;
        }
    } else if let Some(sh) = any.downcast_ref::<ShipState>() {
        rec.ship
            .push(((sh.t_s * 1000.0).round() as u64, sh.x_m, sh.y_m, sh.heave_m));
    } else if let Some(p) = any.downcast_ref::<DeckPrediction>() {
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
    } else if let Some(e) = any.downcast_ref::<SunEstimate>() {
        let dot: f64 = (0..3).map(|i| e.direction[i] * e.true_direction[i]).sum();
        rec.sun.push((dot.clamp(-1.0, 1.0).acos(), e.isolated_mask));
    } else if let Some(c) = any.downcast_ref::<InsCorrection>() {
        if c.mode > 0 {
            rec.ins.push((
                c.mode,
                c.beta_rad - c.true_beta_rad,
                c.rejected_mask,
                c.sessions,
            ));
        }
    } else if let Some(e) = any.downcast_ref::<IdentificationEstimate>() {
        rec.last_identification = Some(*e);
    } else if let Some(v) = any.downcast_ref::<StabilityVerdict>() {
        rec.last_verdict = Some(*v);
    }
}

fn tap<T: Message>(bus: &Bus, topic: &str, dir: &Path) -> Result<Box<dyn TopicTap>, String> {
    let reader = bus
        .reader::<T>(topic, u64::MAX, qos::MAX_BUFFER)
        .map_err(|e| e.to_string())?;
    let path = dir.join(format!("{topic}.csv"));
    let mut out = BufWriter::with_capacity(
        1 << 22,
        File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?,
    );
    let mut header = String::from("logical_ns,seq,flags,origin_ns,publish_ns");
    for f in crate::msg::MessageLayout::csv_columns::<T>() {
        header.push(',');
        header.push_str(&f);
    }
    writeln!(out, "{header}").map_err(|e| e.to_string())?;
    Ok(Box::new(Tap {
        reader,
        out,
        rows: 0,
        line: String::with_capacity(256),
    }))
}

/// Taps on a set of topics, polled by whoever owns them (the recorder thread, or the lockstep
/// runner after every tick).
pub struct Taps {
    _bus: Bus,
    taps: Vec<Box<dyn TopicTap>>,
}

impl Taps {
    pub fn open(
        domain: &Domain,
        node: &str,
        topics: &[(String, MsgKind)],
        dir: &Path,
    ) -> Result<Self, String> {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let bus = Bus::open(domain, node).map_err(|e| e.to_string())?;
        let mut taps = Vec::new();
        for (topic, kind) in topics {
            taps.push(match kind {
                MsgKind::AircraftState => tap::<AircraftState>(&bus, topic, dir)?,
                MsgKind::GyroSample => tap::<GyroSample>(&bus, topic, dir)?,
                MsgKind::FilteredRate => tap::<FilteredRate>(&bus, topic, dir)?,
                MsgKind::SurfaceCommand => tap::<SurfaceCommand>(&bus, topic, dir)?,
                MsgKind::BankCommand => tap::<BankCommand>(&bus, topic, dir)?,
                MsgKind::AutopilotGains => tap::<AutopilotGains>(&bus, topic, dir)?,
                MsgKind::StabilityVerdict => tap::<StabilityVerdict>(&bus, topic, dir)?,
                MsgKind::ShipState => tap::<ShipState>(&bus, topic, dir)?,
                MsgKind::DatalinkMessage => tap::<DatalinkMessage>(&bus, topic, dir)?,
                MsgKind::DeckPrediction => tap::<DeckPrediction>(&bus, topic, dir)?,
                MsgKind::SunEstimate => tap::<SunEstimate>(&bus, topic, dir)?,
                MsgKind::InsCorrection => tap::<InsCorrection>(&bus, topic, dir)?,
                MsgKind::IdentificationEstimate => tap::<IdentificationEstimate>(&bus, topic, dir)?,
            });
        }
        Ok(Self { _bus: bus, taps })
    }

    pub fn poll(&mut self, rec: &mut Recording) {
        for t in self.taps.iter_mut() {
            t.poll(rec);
        }
    }

    pub fn finish(mut self, rec: &mut Recording) {
        self.poll(rec);
        for t in self.taps.iter_mut() {
            t.finish(rec);
        }
    }
}

/// A running recorder thread.
pub struct Recorder {
    stop: Arc<AtomicBool>,
    handle: JoinHandle<Recording>,
}

impl Recorder {
    /// Starts recording `topics` (name, type); returns once every reader exists, so nothing
    /// published after this call is missed.
    pub fn start(
        domain: &Domain,
        topics: Vec<(String, MsgKind)>,
        dir: &Path,
    ) -> Result<Self, String> {
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = mpsc::channel::<Result<(), String>>();
        let domain = domain.clone();
        let dir = dir.to_path_buf();
        let stop_c = stop.clone();
        let handle = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || {
                let mut rec = Recording::default();
                let mut taps = match Taps::open(&domain, "launcher.recorder", &topics, &dir) {
                    Ok(t) => {
                        let _ = tx.send(Ok(()));
                        t
                    }
                    Err(e) => {
                        let _ = tx.send(Err(e));
                        return rec;
                    }
                };
                while !stop_c.load(Ordering::Relaxed) {
                    taps.poll(&mut rec);
                    std::thread::sleep(std::time::Duration::from_millis(2));
                }
                taps.finish(&mut rec);
                rec
            })
            .map_err(|e| e.to_string())?;
        rx.recv()
            .map_err(|_| "recorder thread died".to_string())??;
        Ok(Self { stop, handle })
    }

    pub fn finish(self) -> Recording {
        self.stop.store(true, Ordering::Relaxed);
        self.handle.join().unwrap_or_default()
    }
}

impl Recording {
    /// The flown trajectory for plotting, decimated to about `max_points`.
    pub fn trajectory(&self, max_points: usize) -> Vec<crate::report::plot::TrajectoryPoint> {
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

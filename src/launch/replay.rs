//! Replay: a recording's inputs fed back into the deployment on the lockstep clock, every other
//! recorded topic recomputed and compared bit for bit. This is how a run on a rig becomes a
//! regression test on a laptop: LET makes every output a function of the inputs and the
//! logical timeline alone, so a recording of a miss-free run must replay identically.
//!
//! The inputs (default: the first topic of every `[[chain]]`, the sensor end, and whatever
//! source tasks — tasks that read nothing — write) are published by a replayer in place of the
//! tasks that wrote them, each sample at its recorded logical time. The comparison covers each
//! sample's logical time, flags and payload; sequence numbers and the wall-clock stamps
//! (`origin_ns`, `publish_ns`) are the run's, not the algorithm's.

use super::lockstep::{plan_for, step_tick};
use super::mcap_file::{self, Stream};
use super::recorder::{Observer, Taps};
use crate::bus::{header_of, Bus, Domain, RawWriter};
use crate::config::LoadedDeployment;
use crate::exec::{Release, Task};
use crate::msg::{Header, MessageLayout};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// What a replay found.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ReplayReport {
    pub deployment: String,
    pub recording: String,
    /// Topics fed from the recording.
    pub inputs: Vec<String>,
    /// Topics recomputed and compared, with the samples compared on each.
    pub compared: Vec<(String, u64)>,
    /// The first sample that differs (in logical time over all topics), if any.
    pub first_difference: Option<Difference>,
    pub identical: bool,
}

/// Where a replayed stream first left the recorded one.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Difference {
    pub topic: String,
    /// Logical time of the recorded sample, s.
    pub logical_s: f64,
    pub index: u64,
    /// The first field that differs (`header.logical_ns`, `header.flags` or a payload field),
    /// or `missing` when one side has fewer samples.
    pub field: String,
    pub recorded: String,
    pub replayed: String,
}

/// Publishes recorded samples in place of the task that wrote them.
struct Replayer {
    feeds: Vec<(RawWriter, Vec<Vec<u8>>, usize)>,
}

impl Task for Replayer {
    fn connect(&mut self) {
        for (w, _, _) in &self.feeds {
            w.connect();
        }
    }

    fn step(&mut self, r: &Release) {
        for (writer, samples, next) in &mut self.feeds {
            // Every recorded sample valid by this release's output time, at its own logical time.
            while *next < samples.len() && header_of(&samples[*next]).logical_ns <= r.valid_from_ns
            {
                let _ = writer.publish(&mut samples[*next]);
                *next += 1;
            }
        }
    }
}

#[derive(Default)]
struct Collect {
    streams: BTreeMap<String, Vec<Vec<u8>>>,
}

impl Observer for Collect {
    fn observe(&mut self, topic: &str, _type_name: &str, bytes: &[u8]) {
        self.streams
            .entry(topic.to_string())
            .or_default()
            .push(bytes.to_vec());
    }
}

/// The sensor end of every chain, and the outputs of tasks that read nothing.
pub fn default_inputs(d: &crate::config::Deployment) -> Vec<String> {
    let mut v: BTreeSet<String> = d
        .chains
        .iter()
        .filter_map(|c| c.topics.first().cloned())
        .collect();
    for (_, t) in d.tasks() {
        if t.inputs.is_empty() {
            v.extend(t.outputs.values().cloned());
        }
    }
    v.into_iter().collect()
}

/// Replays the recording at `mcap` into `loaded`, writing `out/replay.json` and the recomputed
/// topics' CSV under `out/record/`.
pub fn replay(
    loaded: &LoadedDeployment,
    mcap: &Path,
    inputs: Option<Vec<String>>,
    out: &Path,
) -> Result<ReplayReport, String> {
    let d = &loaded.deployment;
    if !d.tasks().all(|(_, t)| loaded.bundle.builds(&t.kind)) {
        return Err(format!("replay steps the deployment in one process, so every task must be of a kind of bundle `{}` (a user binary's tasks cannot be replayed yet)", loaded.bundle.name()));
    }
    let streams = mcap_file::read(mcap)?;
    let inputs = inputs.unwrap_or_else(|| default_inputs(d));
    if inputs.is_empty() {
        return Err("no input topics: name them with --inputs (the deployment has no [[chain]] and no source task)".into());
    }
    let topics = d.topics(&loaded.catalog);
    let mut replaced: BTreeMap<(String, String), Vec<String>> = BTreeMap::new();
    for i in &inputs {
        let info = topics
            .get(i)
            .ok_or_else(|| format!("input `{i}`: the deployment has no such topic"))?;
        if info.external {
            return Err(format!("input `{i}` is written by an external participant"));
        }
        let s = streams.get(i).ok_or_else(|| {
            format!(
                "input `{i}` is not in {} (it has {:?})",
                mcap.display(),
                streams.keys().collect::<Vec<_>>()
            )
        })?;
        if let Some(why) = s.layout.mismatch(&info.layout) {
            return Err(format!(
                "input `{i}`: the recording and the deployment disagree: {why}"
            ));
        }
        replaced
            .entry(info.writer.clone())
            .or_default()
            .push(i.clone());
    }
    // A replaced task must have every output fed, or something downstream would go silent.
    for ((s, t), fed) in &replaced {
        let spec = d.find_task(s, t).expect("a writer is a task");
        for topic in spec.outputs.values() {
            if !fed.contains(topic) {
                return Err(format!(
                    "task {s}/{t} writes `{topic}` too, and it is not an input: add it to --inputs"
                ));
            }
        }
    }
    let compared: Vec<(String, MessageLayout)> = streams
        .iter()
        .filter(|(t, _)| !inputs.contains(t) && topics.get(*t).is_some_and(|i| !i.external))
        .map(|(t, s)| (t.clone(), s.layout.clone()))
        .collect();
    if compared.is_empty() {
        return Err(format!(
            "{} records nothing but the inputs: nothing to compare",
            mcap.display()
        ));
    }
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let domain = Domain::new_for_this_process().map_err(|e| e.to_string())?;
    domain.remove_leftovers();
    let result = (|| {
        let plan = plan_for(loaded, &domain).map_err(|e| e.to_string())?;
        let mut obs = Collect::default();
        let mut taps = Taps::open(
            &domain,
            "replay.recorder",
            &compared,
            &out.join("record"),
            &out.join("replay.mcap"),
        )?;
        let bus = Bus::open(&domain, "replay.feed").map_err(|e| e.to_string())?;
        let mut tasks = super::lockstep::build_with(&plan, |s, t| {
            let key = (s.name.clone(), t.name.clone());
            Ok(match replaced.get(&key) {
                Some(fed) => {
                    let mut feeds = Vec::new();
                    for topic in fed {
                        let st: &Stream = &streams[topic];
                        let w = bus
                            .raw_writer(topic, &st.layout)
                            .map_err(|e| e.to_string())?;
                        feeds.push((w, st.samples.iter().map(|(_, b)| b.clone()).collect(), 0));
                    }
                    Box::new(Replayer { feeds }) as Box<dyn Task>
                }
                None => plan.bundle.build_task(
                    &plan,
                    t,
                    &domain,
                    &format!("replay.{}.{}", s.name, t.name),
                )?,
            })
        })?;
        let tick = plan.deployment.base_tick_us * 1000;
        let end = plan.deployment.duration_ns();
        let mut t = 0;
        while t < end {
            step_tick(&mut tasks, t);
            taps.poll(&mut obs);
            t += tick;
        }
        drop(tasks);
        let _ = taps.finish(&mut obs);
        Ok::<_, String>(obs)
    })();
    domain.remove_all();
    let obs = result?;
    let mut first: Option<Difference> = None;
    let mut counts = Vec::new();
    for (topic, layout) in &compared {
        let rec = &streams[topic].samples;
        let rep = obs.streams.get(topic).map(Vec::as_slice).unwrap_or(&[]);
        // The common logical span: a real run ends a little before or after its last release.
        let last = |v: &mut dyn Iterator<Item = u64>| v.last().unwrap_or(0);
        let span = last(&mut rec.iter().map(|(_, b)| header_of(b).logical_ns))
            .min(last(&mut rep.iter().map(|b| header_of(b).logical_ns)));
        let rec: Vec<&[u8]> = rec
            .iter()
            .map(|(_, b)| b.as_slice())
            .filter(|b| header_of(b).logical_ns <= span)
            .collect();
        let rep: Vec<&[u8]> = rep
            .iter()
            .map(Vec::as_slice)
            .filter(|b| header_of(b).logical_ns <= span)
            .collect();
        counts.push((topic.clone(), rec.len().min(rep.len()) as u64));
        let diff = (0..rec.len().max(rep.len())).find_map(|i| match (rec.get(i), rep.get(i)) {
            (Some(a), Some(b)) => {
                differ(layout, a, b).map(|(f, x, y)| (i, header_of(a).logical_ns, f, x, y))
            }
            (Some(a), None) => Some((
                i,
                header_of(a).logical_ns,
                "missing".into(),
                "a sample".into(),
                "none".into(),
            )),
            (None, Some(b)) => Some((
                i,
                header_of(b).logical_ns,
                "missing".into(),
                "none".into(),
                "a sample".into(),
            )),
            (None, None) => None,
        });
        if let Some((i, logical, field, recorded, replayed)) = diff {
            let logical_s = logical as f64 * 1e-9;
            if first.as_ref().is_none_or(|f| logical_s < f.logical_s) {
                first = Some(Difference {
                    topic: topic.clone(),
                    logical_s,
                    index: i as u64,
                    field,
                    recorded,
                    replayed,
                });
            }
        }
    }
    let report = ReplayReport {
        deployment: d.name.clone(),
        recording: mcap.display().to_string(),
        inputs,
        compared: counts,
        identical: first.is_none(),
        first_difference: first,
    };
    std::fs::write(
        out.join("replay.json"),
        serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?,
    )
    .map_err(|e| format!("{}: {e}", out.display()))?;
    Ok(report)
}

/// The first field in which two samples of `layout` differ, with both values; the header's
/// sequence number and wall-clock stamps are not compared.
fn differ(layout: &MessageLayout, a: &[u8], b: &[u8]) -> Option<(String, String, String)> {
    let (ha, hb): (Header, Header) = (header_of(a), header_of(b));
    if ha.logical_ns != hb.logical_ns {
        return Some((
            "header.logical_ns".into(),
            ha.logical_ns.to_string(),
            hb.logical_ns.to_string(),
        ));
    }
    if ha.flags != hb.flags {
        return Some((
            "header.flags".into(),
            ha.flags.to_string(),
            hb.flags.to_string(),
        ));
    }
    for f in layout
        .fields
        .iter()
        .filter(|f| !f.name.starts_with("header."))
    {
        let r = f.offset..f.offset + f.ty.size();
        if a[r.clone()] != b[r] {
            let (mut x, mut y) = (String::new(), String::new());
            let one = MessageLayout {
                fields: vec![f.clone()],
                ..layout.clone()
            };
            one.write_csv_payload(a, &mut x);
            one.write_csv_payload(b, &mut y);
            return Some((
                f.name.clone(),
                x.trim_start_matches(',').into(),
                y.trim_start_matches(',').into(),
            ));
        }
    }
    None
}

//! Replay: a recording's inputs fed back into the deployment on the lockstep clock, every other
//! recorded topic recomputed and compared bit for bit. This is how a run on a rig becomes a
//! regression test on a laptop: LET makes every output a function of the inputs and the
//! logical timeline alone, so a recording of a miss-free run must replay identically.
//!
//! The inputs (by default what gateways and external participants wrote, which nothing can
//! recompute, and, where they were recorded, the sensor end of every `[[chain]]` and what source
//! tasks — tasks that read nothing — write) are published by a replayer in place of the tasks
//! that wrote them, each sample at its recorded logical time; every other task runs in a host
//! process of its own binary ([`super::host`]), user binaries included. The comparison covers
//! each sample's logical time, flags and payload; sequence numbers and the wall-clock stamps
//! (`origin_ns`, `publish_ns`) are the run's, not the algorithm's.

use super::hosts::Hosts;
use super::lockstep::plan_for;
use super::mcap_file::{self, Stream};
use super::recorder::{Observer, Taps};
use crate::bus::{header_of, Bus, Domain, RawWriter};
use crate::config::LoadedDeployment;
use crate::msg::{Header, MessageLayout};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// What a replay found.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ReplayReport {
    /// The deployment replayed.
    pub deployment: String,
    /// The recording's path.
    pub recording: String,
    /// Topics fed from the recording.
    pub inputs: Vec<String>,
    /// Topics recomputed and compared, with the samples compared on each.
    pub compared: Vec<(String, u64)>,
    /// The first sample that differs (in logical time over all topics), if any.
    pub first_difference: Option<Difference>,
    /// Every compared sample was equal.
    pub identical: bool,
    /// What the replay left out, and why.
    #[serde(default)]
    pub notes: Vec<String>,
}

/// Where a replayed stream first left the recorded one.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Difference {
    /// The topic.
    pub topic: String,
    /// Logical time of the recorded sample, s.
    pub logical_s: f64,
    /// The sample's index in the topic.
    pub index: u64,
    /// The first field that differs (`header.logical_ns`, `header.flags` or a payload field),
    /// or `missing` when one side has fewer samples.
    pub field: String,
    /// The recorded value.
    pub recorded: String,
    /// The replayed value.
    pub replayed: String,
}

/// Publishes recorded samples in place of the tasks (and external participants) that wrote
/// them: before each tick, every sample valid by then.
struct Replayer {
    feeds: Vec<(RawWriter, Vec<Vec<u8>>, usize)>,
    /// Recorded samples the bus refused to publish (with the first reason).
    refused: u64,
    first_refusal: Option<String>,
}

impl Replayer {
    fn publish_until(&mut self, t: u64) {
        for (writer, samples, next) in &mut self.feeds {
            while *next < samples.len() && header_of(&samples[*next]).logical_ns <= t {
                let bytes = &mut samples[*next];
                // The wall-clock stamps are the recording machine's: this one's replace them
                // (they are never compared), or a recording made on a box up longer than
                // this one would be refused as published before its origin.
                let mut h = header_of(bytes);
                h.origin_ns = crate::time::monotonic_ns();
                crate::bus::write_header(bytes, &h);
                if let Err(e) = writer.publish(bytes) {
                    self.refused += 1;
                    self.first_refusal.get_or_insert_with(|| e.to_string());
                }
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

/// The topics a replay must feed whatever was recorded: what gateways (boundary kinds) and
/// external participants write. Nothing inside the deployment can recompute them, so the
/// recorder always records them.
pub fn boundary_topics(
    d: &crate::config::Deployment,
    catalog: &crate::config::Catalog,
) -> Vec<String> {
    let mut v: BTreeSet<String> = BTreeSet::new();
    for (_, t) in d.tasks() {
        if catalog.kinds.get(&t.kind).is_some_and(|k| k.boundary) {
            v.extend(t.outputs.values().cloned());
        }
    }
    for e in &d.externals {
        v.extend(e.writes.keys().cloned());
    }
    v.into_iter().collect()
}

/// One consumer's receipts of an external participant's topic (see [`crate::bus::ReceiptLog`]):
/// what the recorder records in place of the topic, and what a replay feeds that consumer.
#[derive(Debug, Clone)]
pub struct Receipts {
    /// The receipt topic, `<topic>@<service>.<task>`.
    pub receipt: String,
    /// The external participant's topic.
    pub topic: String,
    /// The consuming task (service, task).
    pub consumer: (String, String),
    /// The topic's layout.
    pub layout: MessageLayout,
}

/// Every consumer's receipts of every external participant's topic of `d`.
pub fn receipts(d: &crate::config::Deployment, catalog: &crate::config::Catalog) -> Vec<Receipts> {
    let mut v = Vec::new();
    for info in d.topics(catalog).into_values().filter(|i| i.external) {
        for (s, t) in &info.readers {
            v.push(Receipts {
                receipt: crate::bus::receipt_topic(&info.name, s, t),
                topic: info.name.clone(),
                consumer: (s.clone(), t.clone()),
                layout: info.layout.clone(),
            });
        }
    }
    v
}

/// The topics a replay feeds by default: the [`boundary_topics`], and, where the recording has
/// every output of their writer, the sensor end of every chain and the outputs of tasks that
/// read nothing (a simulator whose outputs were not recorded runs again instead: it is
/// deterministic).
pub fn default_inputs(
    d: &crate::config::Deployment,
    catalog: &crate::config::Catalog,
    recorded: impl Fn(&str) -> bool,
) -> Vec<String> {
    let mut v: BTreeSet<String> = boundary_topics(d, catalog).into_iter().collect();
    let heads: BTreeSet<&String> = d.chains.iter().filter_map(|c| c.topics.first()).collect();
    for (_, t) in d.tasks() {
        let source = t.inputs.is_empty() || t.outputs.values().any(|o| heads.contains(o));
        if source && t.outputs.values().all(|o| recorded(o)) {
            v.extend(t.outputs.values().cloned());
        }
    }
    v.into_iter().collect()
}

/// What a replay of `d` feeds and compares, checked against the recording.
struct ReplayPlan {
    inputs: Vec<String>,
    /// The recorded streams published: the inputs, an external topic as its receipts.
    feeds: Vec<String>,
    /// (service, task) replaced by the feed.
    replaced: Vec<(String, String)>,
    compared: Vec<(String, MessageLayout)>,
}

fn replay_plan(
    loaded: &LoadedDeployment,
    streams: &BTreeMap<String, Stream>,
    mcap: &Path,
    inputs: Option<Vec<String>>,
) -> Result<ReplayPlan, String> {
    let d = &loaded.deployment;
    let inputs =
        inputs.unwrap_or_else(|| default_inputs(d, &loaded.catalog, |t| streams.contains_key(t)));
    let topics = d.topics(&loaded.catalog);
    let mut replaced: BTreeMap<(String, String), Vec<String>> = BTreeMap::new();
    let receipts = receipts(d, &loaded.catalog);
    let mut feeds = Vec::new();
    for i in &inputs {
        let info = topics
            .get(i)
            .ok_or_else(|| format!("input `{i}`: the deployment has no such topic"))?;
        if info.external {
            feeds.extend(external_feeds(i, &receipts, streams, mcap)?);
            continue;
        }
        feeds.push(i.clone());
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
    Ok(ReplayPlan {
        inputs,
        feeds,
        replaced: replaced.into_keys().collect(),
        compared,
    })
}

/// The receipt streams that feed the consumers of the external topic `topic`: every consumer's
/// must be recorded (a consumer fed nothing would fly without its input).
fn external_feeds(
    topic: &str,
    receipts: &[Receipts],
    streams: &BTreeMap<String, Stream>,
    mcap: &Path,
) -> Result<Vec<String>, String> {
    let mut v = Vec::new();
    for r in receipts.iter().filter(|r| r.topic == topic) {
        let s = streams.get(&r.receipt).ok_or_else(|| {
            format!(
                "input `{topic}` is an external participant's, and {} has no receipts of it for \
                 {}/{} (`{}`): only a recording of a run that kept its consumers' receipts can \
                 feed it back",
                mcap.display(),
                r.consumer.0,
                r.consumer.1,
                r.receipt
            )
        })?;
        if let Some(why) = s.layout.mismatch(&r.layout) {
            return Err(format!(
                "input `{topic}` ({}): the recording and the deployment disagree: {why}",
                r.receipt
            ));
        }
        v.push(r.receipt.clone());
    }
    Ok(v)
}

/// Replays the recording at `mcap` into `loaded`, writing `out/replay.json` and the recomputed
/// topics' CSV under `out/record/`. The deployment's services run in host processes of their
/// own binaries (see [`super::host`]), stepped tick by tick; the feed and the comparison are
/// here.
pub fn replay(
    loaded: &LoadedDeployment,
    mcap: &Path,
    inputs: Option<Vec<String>>,
    out: &Path,
) -> Result<ReplayReport, String> {
    let d = &loaded.deployment;
    // Helpers (a simulator bridge, a device emulator) run in real time and reach the bus only
    // through gateways, whose outputs the recording feeds: they are not started.
    let notes: Vec<String> = d
        .helpers
        .iter()
        .map(|h| {
            format!(
                "helper `{}` not started: what it fed through gateways comes from the recording",
                h.name
            )
        })
        .collect();
    let streams = mcap_file::read(mcap)?;
    let rp = replay_plan(loaded, &streams, mcap, inputs)?;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let run_dir = std::fs::canonicalize(out).map_err(|e| e.to_string())?;
    let domain = Domain::new_for_this_process().map_err(|e| e.to_string())?;
    domain.remove_leftovers();
    let result = fly_replay(loaded, &domain, &run_dir, &streams, &rp);
    domain.remove_all();
    let (obs, refused, first_refusal) = result?;
    let mut notes = notes;
    if let Some(why) = first_refusal {
        notes.push(format!(
            "{refused} recorded input sample(s) refused by the bus, not fed (first: {why})"
        ));
    }
    let (counts, first) = compare(&streams, &rp.compared, &obs);
    let report = ReplayReport {
        deployment: d.name.clone(),
        recording: mcap.display().to_string(),
        inputs: rp.inputs,
        compared: counts,
        identical: first.is_none(),
        first_difference: first,
        notes,
    };
    std::fs::write(
        out.join("replay.json"),
        serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?,
    )
    .map_err(|e| format!("{}: {e}", out.display()))?;
    Ok(report)
}

/// Flies the replay in rounds ([`super::pacing`]): the recording's feeds published up to each
/// round's furthest horizon, the hosted services stepped to theirs, the recomputed topics
/// tapped. Returns what was tapped, and how many fed
/// samples the bus refused (with the first reason).
fn fly_replay(
    loaded: &LoadedDeployment,
    domain: &Domain,
    run_dir: &Path,
    streams: &BTreeMap<String, Stream>,
    rp: &ReplayPlan,
) -> Result<(Collect, u64, Option<String>), String> {
    let mut plan = plan_for(loaded, domain).map_err(|e| e.to_string())?;
    plan.run_dir = run_dir.display().to_string();
    plan.externals_from_receipts = true;
    let plan_path = super::lockstep::write_plan(&plan, domain, run_dir)?;
    let mut obs = Collect::default();
    let mut taps = Taps::open(
        domain,
        "replay.recorder",
        &rp.compared,
        &run_dir.join("record"),
        &run_dir.join("replay.mcap"),
    )?;
    let bus = Bus::open(domain, "replay.feed").map_err(|e| e.to_string())?;
    let mut feed = Replayer {
        feeds: Vec::new(),
        refused: 0,
        first_refusal: None,
    };
    for topic in &rp.feeds {
        let st: &Stream = &streams[topic];
        let w = bus
            .raw_writer(topic, &st.layout)
            .map_err(|e| e.to_string())?;
        w.connect();
        feed.feeds
            .push((w, st.samples.iter().map(|(_, b)| b.clone()).collect(), 0));
    }
    let mut hosts = Hosts::start(&plan, &plan_path, &rp.replaced, None)?;
    let end = plan.deployment.duration_ns();
    let compared: Vec<String> = rp.compared.iter().map(|(t, _)| t.clone()).collect();
    let pacing = hosts.replay_pacing(&plan, &rp.feeds, &compared);
    hosts.run_paced(
        &pacing,
        end,
        |h| feed.publish_until(h - 1),
        || {
            taps.poll(&mut obs);
        },
    )?;
    // The rest of the feed, which no release reads, still meets the bus's checks.
    feed.publish_until(end.saturating_sub(1));
    hosts.end()?;
    let _ = taps.finish(&mut obs);
    Ok((obs, feed.refused, feed.first_refusal))
}

/// Compares every recomputed topic with the recording over their common logical span: the
/// samples compared per topic, and the first difference (in logical time over all topics).
fn compare(
    streams: &BTreeMap<String, Stream>,
    compared: &[(String, MessageLayout)],
    obs: &Collect,
) -> (Vec<(String, u64)>, Option<Difference>) {
    let mut first: Option<Difference> = None;
    let mut counts = Vec::new();
    for (topic, layout) in compared {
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
        if let Some(d) = first_difference(topic, layout, &rec, &rep) {
            if first.as_ref().is_none_or(|f| d.logical_s < f.logical_s) {
                first = Some(d);
            }
        }
    }
    (counts, first)
}

/// The first sample where two streams of one topic part.
fn first_difference(
    topic: &str,
    layout: &MessageLayout,
    rec: &[&[u8]],
    rep: &[&[u8]],
) -> Option<Difference> {
    let missing = |i: usize, b: &[u8], recorded: &str, replayed: &str| Difference {
        topic: topic.to_string(),
        logical_s: header_of(b).logical_ns as f64 * 1e-9,
        index: i as u64,
        field: "missing".into(),
        recorded: recorded.into(),
        replayed: replayed.into(),
    };
    (0..rec.len().max(rep.len())).find_map(|i| match (rec.get(i), rep.get(i)) {
        (Some(a), Some(b)) => differ(layout, a, b).map(|(field, recorded, replayed)| Difference {
            topic: topic.to_string(),
            logical_s: header_of(a).logical_ns as f64 * 1e-9,
            index: i as u64,
            field,
            recorded,
            replayed,
        }),
        (Some(a), None) => Some(missing(i, a, "a sample", "none")),
        (None, Some(b)) => Some(missing(i, b, "none", "a sample")),
        (None, None) => None,
    })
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

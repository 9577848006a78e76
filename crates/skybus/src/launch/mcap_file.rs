//! Reading back a recording's MCAP file (see [`super::recorder`]): every channel's layout from
//! its JSON Schema, and every message as the bytes the bus carried.

use crate::msg::{JsonReader, MessageLayout, LAYOUT_KEYWORD};
use std::collections::hash_map::Entry;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// One topic of a recording: its layout and its samples in order, as (log time, bytes).
#[derive(Debug, Clone)]
pub struct Stream {
    /// The topic's message layout, from its schema.
    pub layout: MessageLayout,
    /// (log time, message bytes), in order.
    pub samples: Vec<(u64, Vec<u8>)>,
}

/// Every topic of the MCAP file at `path`. Fails, naming the file and the topic, on a file
/// that is not MCAP, a channel that is not a skybus recording, or a message that does not match
/// its layout.
pub fn read(path: &Path) -> Result<BTreeMap<String, Stream>, String> {
    read_matching(path, |_, _| true)
}

/// The topics of the MCAP file at `path` that `keep` selects (by topic and layout, decided once
/// per channel); the others' messages are skipped undecoded. Fails as [`read`] does, for the
/// channels kept.
pub fn read_matching(
    path: &Path,
    keep: impl Fn(&str, &MessageLayout) -> bool,
) -> Result<BTreeMap<String, Stream>, String> {
    let name = path.display();
    let data = std::fs::read(path).map_err(|e| format!("{name}: {e}"))?;
    // Per channel id: the topic, its compiled JSON reader and its stream if kept, None if
    // skipped.
    let mut channels: HashMap<u16, Option<(String, JsonReader, Stream)>> = HashMap::new();
    let stream = mcap::MessageStream::new(&data).map_err(|e| format!("{name}: not MCAP: {e}"))?;
    for m in stream {
        let m = m.map_err(|e| format!("{name}: {e}"))?;
        let kept = match channels.entry(m.channel.id) {
            Entry::Occupied(e) => e.into_mut(),
            Entry::Vacant(e) => {
                let layout = channel_layout(&name, &m.channel)?;
                e.insert(keep(&m.channel.topic, &layout).then(|| {
                    let reader = layout.json_reader();
                    let samples = Vec::new();
                    (m.channel.topic.clone(), reader, Stream { layout, samples })
                }))
            }
        };
        let Some((topic, reader, s)) = kept else {
            continue;
        };
        let mut bytes = vec![0u8; s.layout.size];
        reader
            .read(&m.data, &mut bytes)
            .map_err(|e| format!("{name}: `{topic}` message at log time {}: {e}", m.log_time))?;
        s.samples.push((m.log_time, bytes));
    }
    let mut out: BTreeMap<String, Stream> = BTreeMap::new();
    for (topic, _, s) in channels.into_values().flatten() {
        match out.entry(topic) {
            std::collections::btree_map::Entry::Occupied(mut e) => {
                e.get_mut().samples.extend(s.samples)
            }
            std::collections::btree_map::Entry::Vacant(e) => {
                e.insert(s);
            }
        }
    }
    Ok(out)
}

/// A channel's message layout, from its JSON Schema; the error names the file and the topic.
fn channel_layout(
    name: &std::path::Display,
    channel: &mcap::Channel,
) -> Result<MessageLayout, String> {
    let topic = &channel.topic;
    let schema = channel
        .schema
        .as_ref()
        .ok_or_else(|| format!("{name}: channel `{topic}` has no schema"))?;
    if schema.encoding != super::recorder::MCAP_SCHEMA_ENCODING
        || channel.message_encoding != super::recorder::MCAP_MESSAGE_ENCODING
    {
        return Err(format!(
            "{name}: channel `{topic}` is `{}`/`{}`, not a skybus recording (`{}`/`{}`)",
            schema.encoding,
            channel.message_encoding,
            super::recorder::MCAP_SCHEMA_ENCODING,
            super::recorder::MCAP_MESSAGE_ENCODING
        ));
    }
    let s: serde_json::Value = serde_json::from_slice(&schema.data)
        .map_err(|e| format!("{name}: channel `{topic}`: schema is not JSON: {e}"))?;
    let layout: MessageLayout = serde_json::from_value(s[LAYOUT_KEYWORD].clone())
        .map_err(|e| format!("{name}: channel `{topic}`: schema has no `{LAYOUT_KEYWORD}`: {e}"))?;
    layout
        .check()
        .map_err(|e| format!("{name}: channel `{topic}`: {e}"))?;
    Ok(layout)
}

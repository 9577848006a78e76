//! Reading back a recording's MCAP file (see [`super::recorder`]): every channel's layout from
//! its JSON Schema, and every message as the bytes the bus carried.

use crate::msg::{JsonReader, MessageLayout, LAYOUT_KEYWORD};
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
    let mut out: BTreeMap<String, Stream> = BTreeMap::new();
    // Per channel id: the topic, its layout and its compiled JSON reader if kept, None if
    // skipped.
    let mut channels: HashMap<u16, Option<(String, MessageLayout, JsonReader)>> = HashMap::new();
    let mut bytes_of: HashMap<u16, Vec<(u64, Vec<u8>)>> = HashMap::new();
    let stream = mcap::MessageStream::new(&data).map_err(|e| format!("{name}: not MCAP: {e}"))?;
    for m in stream {
        let m = m.map_err(|e| format!("{name}: {e}"))?;
        let id = m.channel.id;
        if !channels.contains_key(&id) {
            let layout = channel_layout(&name, &m.channel)?;
            let kept = keep(&m.channel.topic, &layout).then(|| {
                let reader = layout.json_reader();
                (m.channel.topic.clone(), layout, reader)
            });
            channels.insert(id, kept);
        }
        let Some((topic, layout, reader)) = &channels[&id] else {
            continue;
        };
        let mut bytes = vec![0u8; layout.size];
        reader
            .read(&m.data, &mut bytes)
            .map_err(|e| format!("{name}: `{topic}` message at log time {}: {e}", m.log_time))?;
        bytes_of.entry(id).or_default().push((m.log_time, bytes));
    }
    for (id, kept) in channels {
        if let Some((topic, layout, _)) = kept {
            let samples = bytes_of.remove(&id).unwrap_or_default();
            let s = out.entry(topic).or_insert_with(|| Stream {
                layout,
                samples: Vec::new(),
            });
            s.samples.extend(samples);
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

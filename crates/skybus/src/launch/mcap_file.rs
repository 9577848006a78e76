//! Reading back a recording's MCAP file (see [`super::recorder`]): every channel's layout from
//! its JSON Schema, and every message as the bytes the bus carried.

use crate::msg::{MessageLayout, LAYOUT_KEYWORD};
use std::collections::BTreeMap;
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
    let name = path.display();
    let data = std::fs::read(path).map_err(|e| format!("{name}: {e}"))?;
    let mut out: BTreeMap<String, Stream> = BTreeMap::new();
    let stream = mcap::MessageStream::new(&data).map_err(|e| format!("{name}: not MCAP: {e}"))?;
    for m in stream {
        let m = m.map_err(|e| format!("{name}: {e}"))?;
        let topic = &m.channel.topic;
        if !out.contains_key(topic) {
            let schema = m
                .channel
                .schema
                .as_ref()
                .ok_or_else(|| format!("{name}: channel `{topic}` has no schema"))?;
            if schema.encoding != super::recorder::MCAP_SCHEMA_ENCODING
                || m.channel.message_encoding != super::recorder::MCAP_MESSAGE_ENCODING
            {
                return Err(format!(
                    "{name}: channel `{topic}` is `{}`/`{}`, not a skybus recording (`{}`/`{}`)",
                    schema.encoding,
                    m.channel.message_encoding,
                    super::recorder::MCAP_SCHEMA_ENCODING,
                    super::recorder::MCAP_MESSAGE_ENCODING
                ));
            }
            let s: serde_json::Value = serde_json::from_slice(&schema.data)
                .map_err(|e| format!("{name}: channel `{topic}`: schema is not JSON: {e}"))?;
            let layout: MessageLayout =
                serde_json::from_value(s[LAYOUT_KEYWORD].clone()).map_err(|e| {
                    format!("{name}: channel `{topic}`: schema has no `{LAYOUT_KEYWORD}`: {e}")
                })?;
            layout
                .check()
                .map_err(|e| format!("{name}: channel `{topic}`: {e}"))?;
            out.insert(
                topic.clone(),
                Stream {
                    layout,
                    samples: Vec::new(),
                },
            );
        }
        let s = out.get_mut(topic).expect("inserted above");
        let v: serde_json::Value = serde_json::from_slice(&m.data).map_err(|e| {
            format!(
                "{name}: `{topic}` message at log time {}: not JSON: {e}",
                m.log_time
            )
        })?;
        let mut bytes = vec![0u8; s.layout.size];
        s.layout
            .bytes_from_json(&v, &mut bytes)
            .map_err(|e| format!("{name}: `{topic}` message at log time {}: {e}", m.log_time))?;
        s.samples.push((m.log_time, bytes));
    }
    Ok(out)
}

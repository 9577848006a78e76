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
///
/// The file is mapped, not read into memory. A finished recording (one with a summary whose
/// chunks hold every message it counts) is decoded chunk by chunk on every CPU, each worker a
/// run of consecutive chunks, the runs joined in file order; anything else (a recording cut
/// off by a crash, a file written without chunks) is read from start to end.
pub fn read_matching(
    path: &Path,
    keep: impl Fn(&str, &MessageLayout) -> bool,
) -> Result<BTreeMap<String, Stream>, String> {
    let name = path.display();
    let file = std::fs::File::open(path).map_err(|e| format!("{name}: {e}"))?;
    // SAFETY: a read-only map of a recording nothing writes while it is read (the recorder
    // has finished it); a file truncated meanwhile would fault, as any mapped file would.
    let data = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| format!("{name}: {e}"))?;
    if let Ok(Some(summary)) = mcap::Summary::read(&data) {
        if let Some(streams) = read_chunks(&name, &data, &summary, &keep)? {
            return Ok(streams);
        }
    }
    read_linear(&name, &data, &keep)
}

/// A kept channel: its topic, its compiled JSON reader and its layout.
type Kept = (String, JsonReader, MessageLayout);

/// Samples per channel id, each as (log time, bytes), in file order.
type ByChannel = HashMap<u16, Vec<(u64, Vec<u8>)>>;

/// The bus's bytes of one message of a kept channel.
fn decode(name: &std::path::Display, kept: &Kept, m: &mcap::Message) -> Result<Vec<u8>, String> {
    let (topic, reader, layout) = kept;
    let mut bytes = vec![0u8; layout.size];
    reader
        .read(&m.data, &mut bytes)
        .map_err(|e| format!("{name}: `{topic}` message at log time {}: {e}", m.log_time))?;
    Ok(bytes)
}

/// The streams of a finished recording, decoded from its summary's chunks in parallel; `None`
/// when the chunks do not hold every message the summary counts (the caller then reads the
/// file from start to end).
fn read_chunks(
    name: &std::path::Display,
    data: &[u8],
    summary: &mcap::Summary,
    keep: &impl Fn(&str, &MessageLayout) -> bool,
) -> Result<Option<BTreeMap<String, Stream>>, String> {
    let Some(count) = summary.stats.as_ref().map(|s| s.message_count) else {
        return Ok(None);
    };
    let mut kept: BTreeMap<u16, Option<Kept>> = BTreeMap::new();
    for (&id, channel) in &summary.channels {
        let layout = channel_layout(name, channel)?;
        let k = keep(&channel.topic, &layout)
            .then(|| (channel.topic.clone(), layout.json_reader(), layout));
        kept.insert(id, k);
    }
    let mut chunks: Vec<&mcap::records::ChunkIndex> = summary.chunk_indexes.iter().collect();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get());
    let decode_run = |run: &[&mcap::records::ChunkIndex]| -> Result<(ByChannel, u64), String> {
        let (mut out, mut seen) = (ByChannel::new(), 0u64);
        for index in run {
            let messages = summary
                .stream_chunk(data, index)
                .map_err(|e| format!("{name}: {e}"))?;
            for m in messages {
                let m = m.map_err(|e| format!("{name}: {e}"))?;
                seen += 1;
                if let Some(Some(k)) = kept.get(&m.channel.id) {
                    let bytes = decode(name, k, &m)?;
                    out.entry(m.channel.id)
                        .or_default()
                        .push((m.log_time, bytes));
                }
            }
        }
        Ok((out, seen))
    };
    let decoded: Vec<Result<(ByChannel, u64), String>> = std::thread::scope(|s| {
        let handles: Vec<_> = runs_of(&chunks, workers)
            .into_iter()
            .map(|run| s.spawn(move || decode_run(run)))
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(format!("{name}: a decoder panicked")))
            })
            .collect()
    });
    let (mut by_channel, mut seen) = (ByChannel::new(), 0);
    for d in decoded {
        let (part, n) = d?;
        seen += n;
        for (id, samples) in part {
            by_channel.entry(id).or_default().extend(samples);
        }
    }
    if seen != count {
        return Ok(None);
    }
    let mut out = BTreeMap::new();
    for (id, k) in kept {
        if let Some((topic, _, layout)) = k {
            let samples = by_channel.remove(&id).unwrap_or_default();
            join_topic(&mut out, topic, Stream { layout, samples });
        }
    }
    Ok(Some(out))
}

/// `chunks` (in file order) as at most `n` runs of consecutive chunks of about the same
/// number of bytes each.
fn runs_of<'a, 'b>(
    chunks: &'b [&'a mcap::records::ChunkIndex],
    n: usize,
) -> Vec<&'b [&'a mcap::records::ChunkIndex]> {
    let total: u64 = chunks.iter().map(|c| c.chunk_length).sum();
    let share = total / n.max(1) as u64 + 1;
    let mut runs = Vec::new();
    let (mut from, mut bytes) = (0, 0u64);
    for (i, c) in chunks.iter().enumerate() {
        bytes += c.chunk_length;
        if bytes >= share && runs.len() + 1 < n {
            runs.push(&chunks[from..=i]);
            (from, bytes) = (i + 1, 0);
        }
    }
    if from < chunks.len() {
        runs.push(&chunks[from..]);
    }
    runs
}

/// Adds `s` to `topic`'s stream in `out` (a topic of several channels: one after the other,
/// by channel id).
fn join_topic(out: &mut BTreeMap<String, Stream>, topic: String, s: Stream) {
    match out.entry(topic) {
        std::collections::btree_map::Entry::Occupied(mut e) => {
            e.get_mut().samples.extend(s.samples)
        }
        std::collections::btree_map::Entry::Vacant(e) => {
            e.insert(s);
        }
    }
}

/// The streams of `data` read from start to end, message by message.
fn read_linear(
    name: &std::path::Display,
    data: &[u8],
    keep: &impl Fn(&str, &MessageLayout) -> bool,
) -> Result<BTreeMap<String, Stream>, String> {
    // Per channel id: the kept channel and its samples, None if skipped.
    let mut channels: BTreeMap<u16, Option<(Kept, Vec<(u64, Vec<u8>)>)>> = BTreeMap::new();
    let stream = mcap::MessageStream::new(data).map_err(|e| format!("{name}: not MCAP: {e}"))?;
    for m in stream {
        let m = m.map_err(|e| format!("{name}: {e}"))?;
        let kept = match channels.entry(m.channel.id) {
            std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::btree_map::Entry::Vacant(e) => {
                let layout = channel_layout(name, &m.channel)?;
                e.insert(keep(&m.channel.topic, &layout).then(|| {
                    let k = (m.channel.topic.clone(), layout.json_reader(), layout);
                    (k, Vec::new())
                }))
            }
        };
        if let Some((k, samples)) = kept {
            samples.push((m.log_time, decode(name, k, &m)?));
        }
    }
    let mut out = BTreeMap::new();
    for ((topic, _, layout), samples) in channels.into_values().flatten() {
        join_topic(&mut out, topic, Stream { layout, samples });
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::launch::recorder::{MCAP_MESSAGE_ENCODING, MCAP_SCHEMA_ENCODING};
    use crate::msg::Message;

    crate::message! {
        #[type_name("test.Reading.v1")]
        /// A payload with an array and an integer.
        pub struct Reading {
            pub value: [f64; 3] = 1.0e9,
            pub count: u64,
        }
    }

    /// Writes `n` readings on topic `a` and every other one on topic `b` (in time order,
    /// interleaved) to `path`, in chunks of `chunk` bytes (`None`: no chunks); message `bad`
    /// of `a` is not a `Reading`.
    fn write(path: &Path, n: u64, chunk: Option<u64>, bad: Option<u64>) {
        let layout = Reading::layout();
        let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
        let mut w = mcap::WriteOptions::new()
            .compression(None)
            .use_chunks(chunk.is_some())
            .chunk_size(chunk)
            .create(file)
            .unwrap();
        let schema = w
            .add_schema(
                &layout.type_name,
                MCAP_SCHEMA_ENCODING,
                layout.json_schema().to_string().as_bytes(),
            )
            .unwrap();
        let meta = BTreeMap::new();
        let a = w
            .add_channel(schema, "a", MCAP_MESSAGE_ENCODING, &meta)
            .unwrap();
        let b = w
            .add_channel(schema, "b", MCAP_MESSAGE_ENCODING, &meta)
            .unwrap();
        let mut text = String::new();
        for k in 0..n {
            let mut r = Reading {
                value: [k as f64, 0.5, -1.0 / (k + 1) as f64],
                count: k,
                ..Default::default()
            };
            r.header.logical_ns = k * 1000;
            text.clear();
            // SAFETY: a message is plain old data.
            let bytes = unsafe {
                core::slice::from_raw_parts(
                    &r as *const Reading as *const u8,
                    core::mem::size_of::<Reading>(),
                )
            };
            layout.write_json(bytes, &mut text);
            if bad == Some(k) {
                text = "{\"count\": \"many\"}".into();
            }
            let header = |channel_id, sequence| mcap::records::MessageHeader {
                channel_id,
                sequence,
                log_time: k * 1000,
                publish_time: k * 1000,
            };
            w.write_to_known_channel(&header(a, k as u32), text.as_bytes())
                .unwrap();
            if k % 2 == 0 {
                w.write_to_known_channel(&header(b, k as u32), text.as_bytes())
                    .unwrap();
            }
        }
        w.finish().unwrap();
    }

    fn dir(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("skybus-mcap-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn chunks_decoded_in_parallel_give_what_a_reading_from_start_to_end_gives() {
        let d = dir("chunks");
        let chunked = d.join("chunked.mcap");
        let flat = d.join("flat.mcap");
        write(&chunked, 5000, Some(4096), None);
        write(&flat, 5000, None, None);
        let data = std::fs::read(&chunked).unwrap();
        let summary = mcap::Summary::read(&data).unwrap().unwrap();
        assert!(
            summary.chunk_indexes.len() > 10,
            "{}",
            summary.chunk_indexes.len()
        );
        let runs: Vec<Vec<&mcap::records::ChunkIndex>> = {
            let chunks: Vec<_> = summary.chunk_indexes.iter().collect();
            runs_of(&chunks, 2).into_iter().map(<[_]>::to_vec).collect()
        };
        assert_eq!(runs.len(), 2);
        assert_eq!(runs[0].len() + runs[1].len(), summary.chunk_indexes.len());
        let name = chunked.display();
        let parallel = read_chunks(&name, &data, &summary, &|_: &str, _: &MessageLayout| true)
            .unwrap()
            .expect("every message is in a chunk");
        let linear = read_linear(&name, &data, &|_: &str, _: &MessageLayout| true).unwrap();
        let unchunked = read(&flat).unwrap();
        for streams in [&linear, &unchunked, &read(&chunked).unwrap()] {
            assert_eq!(streams.len(), 2);
            for topic in ["a", "b"] {
                assert_eq!(streams[topic].samples, parallel[topic].samples, "{topic}");
            }
        }
        assert_eq!(parallel["a"].samples.len(), 5000);
        assert_eq!(parallel["b"].samples.len(), 2500);
        let times: Vec<u64> = parallel["a"].samples.iter().map(|s| s.0).collect();
        assert!(times.windows(2).all(|w| w[0] < w[1]), "in recorded order");
        let bytes = &parallel["b"].samples[1].1;
        assert_eq!(bytes.len(), core::mem::size_of::<Reading>());
        // SAFETY: plain old data, length checked, read unaligned.
        let r = unsafe { core::ptr::read_unaligned(bytes.as_ptr() as *const Reading) };
        assert_eq!((r.count, r.value[0]), (2, 2.0));
        let only_b = read_matching(&chunked, |t, _| t == "b").unwrap();
        assert_eq!(only_b.keys().collect::<Vec<_>>(), ["b"]);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_bad_message_is_named_by_file_topic_and_log_time_either_way() {
        let d = dir("bad");
        for (file, chunk) in [("chunked.mcap", Some(4096)), ("flat.mcap", None)] {
            let path = d.join(file);
            write(&path, 3000, chunk, Some(2345));
            let e = read(&path).unwrap_err();
            assert!(e.contains(file) && e.contains("`a`"), "{e}");
            assert!(e.contains("log time 2345000"), "{e}");
            // A reader that does not keep the bad topic does not decode it.
            assert!(read_matching(&path, |t, _| t == "b").is_ok());
        }
        let _ = std::fs::remove_dir_all(&d);
    }
}

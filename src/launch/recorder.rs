//! Records topics of a running deployment from the launcher process, off the real-time path, by
//! their [`MessageLayout`] alone — built-in and user message types alike:
//!
//! * `DIR/record/<topic>.csv`: `logical_ns,seq,flags,origin_ns,publish_ns,<payload fields>`
//!   (arrays one column per element), f64 in shortest round-trip form, so equal text is equal
//!   bits (the determinism tests compare these files);
//! * an MCAP file (`DIR/record.mcap` unless `run --record FILE` says otherwise): every sample,
//!   one channel per topic, for tools that read MCAP (Foxglove, the `mcap` CLI and libraries)
//!   and for replay. A channel's schema is the JSON Schema of the topic's layout, which also
//!   carries the layout itself ([`crate::msg::LAYOUT_KEYWORD`]); a message is its JSON, header
//!   included, in shortest round-trip numbers, so it gives back the exact bits. `log_time` is
//!   the sample's logical time, `publish_time` its CLOCK_MONOTONIC send time.
//!
//! Whoever needs the values (the flight scoring) implements [`Observer`] and sees every sample.

use crate::bus::{qos, Bus, Domain, RawReader};
use crate::msg::MessageLayout;
use crate::report::{RecordedTopic, RecordingReport};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;

/// Schema encoding of the MCAP channels (MCAP's well-known name for JSON Schema).
pub const MCAP_SCHEMA_ENCODING: &str = "jsonschema";
/// Message encoding of the MCAP channels.
pub const MCAP_MESSAGE_ENCODING: &str = "json";

/// Sees every recorded sample, in arrival order per topic.
pub trait Observer {
    /// One sample of `topic`, whose type is `type_name`.
    fn observe(&mut self, topic: &str, type_name: &str, bytes: &[u8]);
}

/// An observer that keeps nothing.
impl Observer for () {
    fn observe(&mut self, _: &str, _: &str, _: &[u8]) {}
}

struct Tap {
    reader: RawReader,
    topic: String,
    layout: MessageLayout,
    csv: BufWriter<File>,
    channel: u16,
    rows: u64,
    line: String,
    json: String,
}

type Mcap = mcap::Writer<BufWriter<File>>;

/// Taps on a set of topics, polled by whoever owns them (the recorder thread, or the lockstep
/// runner after every tick).
pub struct Taps {
    _bus: Bus,
    taps: Vec<Tap>,
    mcap: Option<Mcap>,
    mcap_path: String,
    mcap_error: Option<String>,
}

fn open_tap(
    bus: &Bus,
    mcap: &mut Mcap,
    topic: &str,
    layout: &MessageLayout,
    dir: &Path,
) -> Result<Tap, String> {
    let reader = bus
        .raw_reader(topic, layout, qos::MAX_BUFFER)
        .map_err(|e| e.to_string())?;
    let path = dir.join(format!("{topic}.csv"));
    let mut csv = BufWriter::with_capacity(
        1 << 22,
        File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?,
    );
    writeln!(csv, "{}", csv_header(layout)).map_err(|e| format!("{}: {e}", path.display()))?;
    let schema = mcap
        .add_schema(
            &layout.type_name,
            MCAP_SCHEMA_ENCODING,
            layout.json_schema().to_string().as_bytes(),
        )
        .map_err(|e| format!("record.mcap: {e}"))?;
    let metadata = BTreeMap::from([
        ("service_name".to_string(), crate::bus::service_name(topic)),
        ("type_name".to_string(), layout.type_name.clone()),
    ]);
    let channel = mcap
        .add_channel(schema, topic, MCAP_MESSAGE_ENCODING, &metadata)
        .map_err(|e| format!("record.mcap: {e}"))?;
    Ok(Tap {
        reader,
        topic: topic.to_string(),
        layout: layout.clone(),
        csv,
        channel,
        rows: 0,
        line: String::with_capacity(256),
        json: String::with_capacity(512),
    })
}

/// The CSV header line of a topic of `layout` (no newline).
pub fn csv_header(layout: &MessageLayout) -> String {
    let mut header = String::from("logical_ns,seq,flags,origin_ns,publish_ns");
    for c in layout.payload_columns() {
        header.push(',');
        header.push_str(&c);
    }
    header
}

/// Appends the CSV line (with its newline) of one message's bytes.
pub fn csv_row(layout: &MessageLayout, bytes: &[u8], line: &mut String) {
    use std::fmt::Write as _;
    let h = crate::bus::header_of(bytes);
    let _ = write!(
        line,
        "{},{},{},{},{}",
        h.logical_ns, h.seq, h.flags, h.origin_ns, h.publish_ns
    );
    layout.write_csv_payload(bytes, line);
    line.push('\n');
}

impl Taps {
    /// Opens a reader per topic, `DIR/<topic>.csv` for each, and the MCAP file `mcap_path`.
    pub fn open(
        domain: &Domain,
        node: &str,
        topics: &[(String, MessageLayout)],
        dir: &Path,
        mcap_path: &Path,
    ) -> Result<Self, String> {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let bus = Bus::open(domain, node).map_err(|e| e.to_string())?;
        let file = File::create(&mcap_path).map_err(|e| format!("{}: {e}", mcap_path.display()))?;
        let mut mcap = mcap::WriteOptions::new()
            .compression(None)
            .profile("skybus")
            .create(BufWriter::with_capacity(1 << 22, file))
            .map_err(|e| format!("{}: {e}", mcap_path.display()))?;
        let mut taps = Vec::new();
        for (topic, layout) in topics {
            taps.push(open_tap(&bus, &mut mcap, topic, layout, dir)?);
        }
        Ok(Self {
            _bus: bus,
            taps,
            mcap: Some(mcap),
            mcap_path: mcap_path.display().to_string(),
            mcap_error: None,
        })
    }

    pub fn poll(&mut self, obs: &mut dyn Observer) {
        let Self {
            taps,
            mcap,
            mcap_error,
            ..
        } = self;
        for tap in taps.iter_mut() {
            let Tap {
                reader,
                topic,
                layout,
                csv,
                channel,
                rows,
                line,
                json,
            } = tap;
            reader.poll_with(|h, bytes| {
                line.clear();
                csv_row(layout, bytes, line);
                let _ = csv.write_all(line.as_bytes());
                if let Some(w) = mcap.as_mut() {
                    json.clear();
                    layout.write_json(bytes, json);
                    let header = mcap::records::MessageHeader {
                        channel_id: *channel,
                        sequence: h.seq as u32,
                        log_time: h.logical_ns,
                        publish_time: h.publish_ns,
                    };
                    if let Err(e) = w.write_to_known_channel(&header, json.as_bytes()) {
                        mcap_error.get_or_insert_with(|| e.to_string());
                    }
                }
                *rows += 1;
                obs.observe(topic, &layout.type_name, bytes);
            });
        }
    }

    /// Drains, flushes and closes every file, and says what was kept.
    pub fn finish(mut self, obs: &mut dyn Observer) -> RecordingReport {
        self.poll(obs);
        let mut topics = Vec::new();
        let mut error = self
            .mcap_error
            .take()
            .map(|e| format!("{}: {e}", self.mcap_path));
        for t in self.taps.iter_mut() {
            if let Err(e) = t.csv.flush() {
                error.get_or_insert_with(|| format!("{}.csv: {e}", t.topic));
            }
            let s = t.reader.stats();
            topics.push(RecordedTopic {
                topic: t.topic.clone(),
                type_name: t.layout.type_name.clone(),
                messages: t.rows,
                lost: s.dropped + s.rejected + s.receive_errors,
            });
        }
        if let Some(mut w) = self.mcap.take() {
            if let Err(e) = w.finish() {
                error.get_or_insert_with(|| format!("{}: {e}", self.mcap_path));
            }
        }
        RecordingReport {
            mcap: self.mcap_path.clone(),
            complete: error.is_none(),
            error,
            topics,
        }
    }
}

/// A running recorder thread, feeding an observer of type `O`.
pub struct Recorder<O: Observer + Send + 'static> {
    stop: Arc<AtomicBool>,
    handle: JoinHandle<(O, RecordingReport)>,
}

impl<O: Observer + Send + 'static> Recorder<O> {
    /// Starts recording `topics` (name, layout); returns once every reader exists, so nothing
    /// published after this call is missed.
    pub fn start(
        domain: &Domain,
        topics: Vec<(String, MessageLayout)>,
        dir: &Path,
        mcap_path: &Path,
        mut obs: O,
    ) -> Result<Self, String> {
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = mpsc::channel::<Result<(), String>>();
        let domain = domain.clone();
        let dir = dir.to_path_buf();
        let mcap_path = mcap_path.to_path_buf();
        let stop_c = stop.clone();
        let handle = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || {
                let mut taps =
                    match Taps::open(&domain, "launcher.recorder", &topics, &dir, &mcap_path) {
                        Ok(t) => {
                            let _ = tx.send(Ok(()));
                            t
                        }
                        Err(e) => {
                            let _ = tx.send(Err(e.clone()));
                            let failed = RecordingReport {
                                error: Some(e),
                                ..Default::default()
                            };
                            return (obs, failed);
                        }
                    };
                while !stop_c.load(Ordering::Relaxed) {
                    taps.poll(&mut obs);
                    std::thread::sleep(std::time::Duration::from_millis(2));
                }
                let done = taps.finish(&mut obs);
                (obs, done)
            })
            .map_err(|e| e.to_string())?;
        rx.recv()
            .map_err(|_| "recorder thread died".to_string())??;
        Ok(Self { stop, handle })
    }

    /// Stops, and gives back the observer and what was kept.
    pub fn finish(self) -> (O, RecordingReport) {
        self.stop.store(true, Ordering::Relaxed);
        self.handle
            .join()
            .unwrap_or_else(|_| panic!("the recorder thread panicked"))
    }
}

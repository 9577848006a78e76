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
//! Whoever needs the values (a bundle's scorer) implements [`Observer`] and sees every sample.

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

/// The recorder's shortest pause between polls.
const POLL_PAUSE_MIN_NS: u64 = 2_000_000;
/// Its longest: what `finish` may have to drain at the end, and how stale a live observer gets.
const POLL_PAUSE_MAX_NS: u64 = 50_000_000;

/// The pause before the next poll: halved (down to 2 ms) when the fullest queue was more than
/// a quarter full, doubled (up to 50 ms) when it was under an eighth, so that the recorder
/// wakes as rarely as its queues allow (a 1 kHz topic's 256 samples: every 32–64 ms) and never
/// lets one overflow; with nothing to record, the longest.
fn next_pause(pause: u64, fill: f64, nothing: bool) -> u64 {
    if nothing {
        POLL_PAUSE_MAX_NS
    } else if fill > 0.25 {
        (pause / 2).max(POLL_PAUSE_MIN_NS)
    } else if fill < 1.0 / 8.0 {
        (pause * 2).min(POLL_PAUSE_MAX_NS)
    } else {
        pause
    }
}

/// The reading side of one recorded topic.
struct Tap {
    reader: RawReader,
    topic: String,
    type_name: String,
    rows: u64,
    /// Samples its subscriber queue holds before the oldest is lost.
    capacity: usize,
}

/// The writing side of one recorded topic: its CSV file and MCAP channel.
struct TapFile {
    topic: String,
    layout: MessageLayout,
    csv: BufWriter<File>,
    channel: u16,
    line: String,
    json: String,
    json_text: crate::msg::JsonText,
}

type Mcap = mcap::Writer<BufWriter<File>>;

/// Every file of a recording: one CSV per topic and the MCAP file. Formats and writes one
/// sample at a time, on the thread that polls or on a writer thread of its own.
struct Sink {
    files: Vec<TapFile>,
    mcap: Option<Mcap>,
    mcap_error: Option<String>,
}

impl Sink {
    fn write(&mut self, tap: usize, bytes: &[u8]) {
        let TapFile {
            layout,
            csv,
            channel,
            line,
            json,
            json_text,
            ..
        } = &mut self.files[tap];
        line.clear();
        csv_row(layout, bytes, line);
        let _ = csv.write_all(line.as_bytes());
        if let Some(w) = self.mcap.as_mut() {
            let h = crate::bus::header_of(bytes);
            json.clear();
            json_text.write(bytes, json);
            let header = mcap::records::MessageHeader {
                channel_id: *channel,
                sequence: h.seq as u32,
                log_time: h.logical_ns,
                publish_time: h.publish_ns,
            };
            if let Err(e) = w.write_to_known_channel(&header, json.as_bytes()) {
                self.mcap_error.get_or_insert_with(|| e.to_string());
            }
        }
    }

    /// Writes a batch of `[u16 tap][u32 length][bytes]` records, in order.
    fn write_batch(&mut self, mut batch: &[u8]) {
        while batch.len() >= 6 {
            let tap = u16::from_ne_bytes([batch[0], batch[1]]) as usize;
            let len = u32::from_ne_bytes(batch[2..6].try_into().unwrap()) as usize;
            self.write(tap, &batch[6..6 + len]);
            batch = &batch[6 + len..];
        }
    }

    /// Flushes and closes every file: the first error, if any.
    fn close(mut self, mcap_path: &str) -> Option<String> {
        let mut error = self.mcap_error.take().map(|e| format!("{mcap_path}: {e}"));
        for f in self.files.iter_mut() {
            if let Err(e) = f.csv.flush() {
                error.get_or_insert_with(|| format!("{}.csv: {e}", f.topic));
            }
        }
        if let Some(mut w) = self.mcap.take() {
            if let Err(e) = w.finish() {
                error.get_or_insert_with(|| format!("{mcap_path}: {e}"));
            }
        }
        error
    }
}

/// Samples handed to a writer thread in batches of about this many bytes.
const BATCH_BYTES: usize = 1 << 18;
/// Batches in flight to the writer thread before the poller waits for it (bounds the memory).
const BATCHES_IN_FLIGHT: usize = 16;

/// Where polled samples go: formatted and written at once, or batched to a writer thread.
enum Output {
    Inline(Sink),
    Thread {
        batch: Vec<u8>,
        tx: mpsc::SyncSender<Vec<u8>>,
        writer: JoinHandle<Sink>,
    },
}

impl Output {
    #[inline]
    fn write(&mut self, tap: usize, bytes: &[u8]) {
        match self {
            Output::Inline(sink) => sink.write(tap, bytes),
            Output::Thread { batch, tx, .. } => {
                batch.extend_from_slice(&(tap as u16).to_ne_bytes());
                batch.extend_from_slice(&(bytes.len() as u32).to_ne_bytes());
                batch.extend_from_slice(bytes);
                if batch.len() >= BATCH_BYTES {
                    let full = std::mem::replace(batch, Vec::with_capacity(BATCH_BYTES + 4096));
                    let _ = tx.send(full);
                }
            }
        }
    }

    fn into_sink(self) -> Sink {
        match self {
            Output::Inline(sink) => sink,
            Output::Thread { batch, tx, writer } => {
                let _ = tx.send(batch);
                drop(tx);
                writer
                    .join()
                    .unwrap_or_else(|_| panic!("the recording's writer thread panicked"))
            }
        }
    }
}

/// Taps on a set of topics, polled by whoever owns them (the recorder thread, or the lockstep
/// runner after every tick).
pub struct Taps {
    _bus: Bus,
    taps: Vec<Tap>,
    out: Output,
    mcap_path: String,
}

fn open_tap(
    bus: &Bus,
    mcap: &mut Mcap,
    topic: &str,
    layout: &MessageLayout,
    dir: &Path,
) -> Result<(Tap, TapFile), String> {
    let mut reader = bus
        .raw_reader(topic, layout, qos::MAX_BUFFER)
        .map_err(|e| e.to_string())?;
    if crate::bus::is_receipt_topic(topic) {
        reader.accept_equal_logical_times();
    }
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
    Ok((
        Tap {
            reader,
            topic: topic.to_string(),
            type_name: layout.type_name.clone(),
            rows: 0,
            capacity: qos::MAX_BUFFER.min(qos::depth(layout.size).max_buffer),
        },
        TapFile {
            topic: topic.to_string(),
            layout: layout.clone(),
            csv,
            channel,
            line: String::with_capacity(256),
            json: String::with_capacity(512),
            json_text: layout.json_text(),
        },
    ))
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
    let h = crate::bus::header_of(bytes);
    let mut int = itoa::Buffer::new();
    for (i, v) in [
        h.logical_ns,
        h.seq,
        h.flags as u64,
        h.origin_ns,
        h.publish_ns,
    ]
    .into_iter()
    .enumerate()
    {
        if i > 0 {
            line.push(',');
        }
        line.push_str(int.format(v));
    }
    layout.write_csv_payload(bytes, line);
    line.push('\n');
}

impl Taps {
    /// Opens a reader per topic, `DIR/<topic>.csv` for each, and the MCAP file `mcap_path`.
    /// Samples are formatted and written by whoever polls.
    pub fn open(
        domain: &Domain,
        node: &str,
        topics: &[(String, MessageLayout)],
        dir: &Path,
        mcap_path: &Path,
    ) -> Result<Self, String> {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let bus = Bus::open(domain, node).map_err(|e| e.to_string())?;
        let file = File::create(mcap_path).map_err(|e| format!("{}: {e}", mcap_path.display()))?;
        let mut mcap = mcap::WriteOptions::new()
            .compression(None)
            .profile("skybus")
            .create(BufWriter::with_capacity(1 << 22, file))
            .map_err(|e| format!("{}: {e}", mcap_path.display()))?;
        let mut taps = Vec::new();
        let mut files = Vec::new();
        for (topic, layout) in topics {
            let (tap, file) = open_tap(&bus, &mut mcap, topic, layout, dir)?;
            taps.push(tap);
            files.push(file);
        }
        Ok(Self {
            _bus: bus,
            taps,
            out: Output::Inline(Sink {
                files,
                mcap: Some(mcap),
                mcap_error: None,
            }),
            mcap_path: mcap_path.display().to_string(),
        })
    }

    /// Attaches `(name, JSON bytes)` to the MCAP file (what the recording was flown with, see
    /// [`super::recording`]). Call before [`Taps::with_writer_thread`].
    pub fn with_attachment(mut self, (name, data): (String, Vec<u8>)) -> Result<Self, String> {
        let Output::Inline(sink) = &mut self.out else {
            return Err("attach before the writer thread starts".into());
        };
        if let Some(w) = sink.mcap.as_mut() {
            w.attach(&mcap::Attachment {
                log_time: 0,
                create_time: 0,
                name,
                media_type: "application/json".into(),
                data: std::borrow::Cow::Owned(data),
            })
            .map_err(|e| format!("{}: {e}", self.mcap_path))?;
        }
        Ok(self)
    }

    /// Moves the formatting and writing to a thread of its own: the poller only copies each
    /// sample's bytes into a batch. What the lockstep runner does, so that a recorded run is
    /// not slowed by its own recording on a machine with a second core. The files are the
    /// same, byte for byte.
    pub fn with_writer_thread(mut self) -> Result<Self, String> {
        if matches!(self.out, Output::Thread { .. }) {
            return Ok(self);
        }
        let Output::Inline(mut sink) = std::mem::replace(
            &mut self.out,
            Output::Inline(Sink {
                files: vec![],
                mcap: None,
                mcap_error: None,
            }),
        ) else {
            unreachable!("checked above")
        };
        let (tx, rx) = mpsc::sync_channel::<Vec<u8>>(BATCHES_IN_FLIGHT);
        let writer = std::thread::Builder::new()
            .name("record-writer".into())
            .spawn(move || {
                for batch in rx {
                    sink.write_batch(&batch);
                }
                sink
            })
            .map_err(|e| format!("cannot start the recording's writer thread: {e}"))?;
        self.out = Output::Thread {
            batch: Vec::with_capacity(BATCH_BYTES + 4096),
            tx,
            writer,
        };
        Ok(self)
    }

    /// Takes every new sample of every tapped topic (never blocks), hands each to `obs`, and queues it for the file.
    /// Takes every sample waiting; returns the fullest queue's fill before it (samples taken
    /// over what the queue holds; 0 with no taps).
    pub fn poll(&mut self, obs: &mut dyn Observer) -> f64 {
        let mut fullest = 0.0f64;
        for i in 0..self.taps.len() {
            let before = self.taps[i].rows;
            self.poll_tap(i, obs);
            let taken = (self.taps[i].rows - before) as f64;
            fullest = fullest.max(taken / self.taps[i].capacity.max(1) as f64);
        }
        fullest
    }

    /// Polls only the taps `which` (indices from [`Taps::index_of`]) — in lockstep, the topics
    /// whose writers released this tick; every other tap is empty.
    pub fn poll_taps(&mut self, which: &[usize], obs: &mut dyn Observer) {
        for &i in which {
            self.poll_tap(i, obs);
        }
    }

    /// The tap index of `topic`, if it is recorded.
    pub fn index_of(&self, topic: &str) -> Option<usize> {
        self.taps.iter().position(|t| t.topic == topic)
    }

    fn poll_tap(&mut self, i: usize, obs: &mut dyn Observer) {
        let Self { taps, out, .. } = self;
        let Tap {
            reader,
            topic,
            type_name,
            rows,
            ..
        } = &mut taps[i];
        reader.poll_with(|_, bytes| {
            out.write(i, bytes);
            *rows += 1;
            obs.observe(topic, type_name, bytes);
        });
    }

    /// Drains, flushes and closes every file, and says what was kept.
    pub fn finish(mut self, obs: &mut dyn Observer) -> RecordingReport {
        self.poll(obs);
        let error = self.out.into_sink().close(&self.mcap_path);
        let topics = self
            .taps
            .iter()
            .map(|t| {
                let s = t.reader.stats();
                RecordedTopic {
                    topic: t.topic.clone(),
                    type_name: t.type_name.clone(),
                    messages: t.rows,
                    lost: s.dropped + s.rejected + s.receive_errors,
                }
            })
            .collect();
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
        attachment: (String, Vec<u8>),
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
                    match Taps::open(&domain, "launcher.recorder", &topics, &dir, &mcap_path)
                        .and_then(|t| t.with_attachment(attachment))
                    {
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
                let mut pause = POLL_PAUSE_MIN_NS;
                while !stop_c.load(Ordering::Relaxed) {
                    let fill = taps.poll(&mut obs);
                    pause = next_pause(pause, fill, taps.taps.is_empty());
                    std::thread::sleep(std::time::Duration::from_nanos(pause));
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{Header, Message};

    /// The recorder backs off to what its queues allow and never lets one fill: a 1 kHz topic's
    /// 256-sample queue settles at 32–64 ms, a 1 MiB frame's 4-sample queue at 2 ms.
    #[test]
    fn the_recorder_polls_as_rarely_as_its_queues_allow() {
        let settle = |rate_per_ms: f64, capacity: f64| {
            let mut pause = POLL_PAUSE_MIN_NS;
            let mut worst: f64 = 0.0;
            for _ in 0..50 {
                let fill = (pause as f64 / 1e6 * rate_per_ms / capacity).min(1.0);
                worst = worst.max(fill);
                pause = next_pause(pause, fill, false);
            }
            (pause, worst)
        };
        let (pause, worst) = settle(1.0, 256.0);
        assert!((32_000_000..=64_000_000).contains(&pause), "{pause}");
        assert!(worst <= 0.25, "{worst}");
        let (pause, worst) = settle(1.0, 4.0);
        assert_eq!(pause, POLL_PAUSE_MIN_NS);
        assert!(worst <= 0.5, "{worst}");
        assert_eq!(next_pause(POLL_PAUSE_MIN_NS, 0.0, true), POLL_PAUSE_MAX_NS);
        // A burst halves it at once.
        assert_eq!(next_pause(32_000_000, 0.6, false), 16_000_000);
    }

    crate::message! {
        #[type_name("test.Direction.v1")]
        /// A direction estimate with arrays and integers, as the recorder must write them.
        pub struct SunEstimate {
            pub direction: [f64; 3] = 2.0,
            pub used_mask: u64,
            pub residual_rms: f64 = 10.0,
        }
    }

    /// Records the same samples twice — formatted by the poller, and by the writer thread in
    /// batches — and gets the same files, byte for byte, and the same counts.
    #[test]
    fn the_writer_thread_writes_what_the_poller_would() {
        let base = std::env::temp_dir().join(format!("skybus-rec-{}", std::process::id()));
        let topics = vec![("sun.estimate".to_string(), SunEstimate::layout())];
        let mut texts = vec![];
        for threaded in [false, true] {
            let domain = Domain::new_for_this_process().unwrap();
            let bus = Bus::open(&domain, "test.writer").unwrap();
            let mut w = bus.writer::<SunEstimate>("sun.estimate").unwrap();
            let dir = base.join(if threaded { "thread" } else { "inline" });
            let mut taps = Taps::open(
                &domain,
                "test.recorder",
                &topics,
                &dir,
                &dir.join("record.mcap"),
            )
            .unwrap();
            if threaded {
                taps = taps.with_writer_thread().unwrap();
            }
            w.connect();
            // Enough samples for several batches, each polled at once.
            for k in 0..3000u64 {
                let mut m = SunEstimate::default();
                m.direction = [0.6, -0.8 + k as f64 * 1e-9, -0.0];
                m.residual_rms = 1.0 / (k + 1) as f64;
                m.used_mask = k;
                m.header = Header {
                    logical_ns: 1_000_000 * (k + 1),
                    ..Default::default()
                };
                w.publish(m).unwrap();
                taps.poll(&mut ());
            }
            let report = taps.finish(&mut ());
            assert!(report.complete, "{:?}", report.error);
            assert_eq!(report.topics[0].messages, 3000, "{:?}", report.topics);
            let csv = std::fs::read_to_string(dir.join("sun.estimate.csv")).unwrap();
            // The wall-clock columns (origin, publish) differ between the two runs.
            let csv: Vec<String> = csv
                .lines()
                .map(|l| {
                    let c: Vec<&str> = l.split(',').collect();
                    [&c[..3], &c[5..]].concat().join(",")
                })
                .collect();
            let mcap = super::super::mcap_file::read(&dir.join("record.mcap")).unwrap();
            let samples = &mcap["sun.estimate"].samples;
            assert_eq!(samples.len(), 3000);
            // A reader that keeps a topic gets exactly what `read` gets; one that keeps none
            // gets nothing (and decodes nothing).
            let path = dir.join("record.mcap");
            let kept = super::super::mcap_file::read_matching(&path, |t, l| {
                t == "sun.estimate" && l.type_name == SunEstimate::TYPE_NAME
            })
            .unwrap();
            assert_eq!(&kept["sun.estimate"].samples, samples);
            let none = super::super::mcap_file::read_matching(&path, |_, _| false).unwrap();
            assert!(none.is_empty());
            let payloads: Vec<(u64, Vec<u8>)> = samples
                .iter()
                .map(|(t, b)| (*t, b[std::mem::size_of::<Header>()..].to_vec()))
                .collect();
            texts.push((csv, payloads));
            drop((w, bus));
            domain.remove_all();
        }
        let _ = std::fs::remove_dir_all(&base);
        assert!(texts[0] == texts[1]);
        assert_eq!(texts[0].0.len(), 3001);
    }
}

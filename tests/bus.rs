//! The bus over real iceoryx2 shared memory, in-process: single writer, history for late
//! readers, LET reads, validation, stale detection, safe overflow, domain isolation and cleanup.

use crate::common::shared;
use skybus::bus::{Bus, BusError, Domain};
use skybus::msg::{flags, Header, Reject};
use skybus_flight::msg::GyroSample;

fn sample(logical_ns: u64, rate: f64) -> GyroSample {
    GyroSample {
        header: Header {
            logical_ns,
            origin_ns: skybus::exec::clock::monotonic_ns(),
            ..Default::default()
        },
        roll_rate_rad_s: rate,
        yaw_rate_rad_s: 0.0,
    }
}

fn domain() -> Domain {
    Domain::new_for_this_process().unwrap()
}

#[test]
fn a_second_writer_is_refused() {
    let _turn = shared();
    let d = domain();
    let a = Bus::open(&d, "a").unwrap();
    let b = Bus::open(&d, "b").unwrap();
    let _w = a.writer::<GyroSample>("imu.gyro").unwrap();
    match b.writer::<GyroSample>("imu.gyro") {
        Err(BusError::SecondWriter { topic }) => assert_eq!(topic, "imu.gyro"),
        other => panic!("expected SecondWriter, got {:?}", other.err()),
    }
    drop((a, b, _w));
    d.remove_all();
}

#[test]
fn a_late_reader_gets_the_last_value_and_reads_follow_let() {
    let _turn = shared();
    let d = domain();
    let bus = Bus::open(&d, "n").unwrap();
    let mut w = bus.writer::<GyroSample>("t").unwrap();
    for k in 1..=5u64 {
        w.publish(sample(k * 1000, k as f64 * 0.01)).unwrap();
    }
    // Created after all five were sent: history delivers the last one.
    let mut r = bus.reader::<GyroSample>("t", 1000, 32).unwrap();
    w.connect();
    let got = r.read_at(10_000);
    assert_eq!(
        got.value.unwrap().header.logical_ns,
        5000,
        "history gives the newest sample"
    );
    // LET: a sample valid from 7000 is invisible at 6999 and visible at 7000.
    w.publish(sample(7000, 0.07)).unwrap();
    let before = r.read_at(6999);
    assert_eq!(before.value.unwrap().header.logical_ns, 5000);
    assert!(!before.fresh, "already consumed");
    let at = r.read_at(7000);
    assert_eq!(at.value.unwrap().header.logical_ns, 7000);
    assert!(at.fresh);
    assert_eq!(at.age_ns, 0);
    drop((w, r, bus));
    d.remove_all();
}

#[test]
fn invalid_samples_are_rejected_counted_and_never_returned() {
    let _turn = shared();
    let d = domain();
    let bus = Bus::open(&d, "n").unwrap();
    let mut w = bus.writer::<GyroSample>("t").unwrap();
    let mut r = bus.reader::<GyroSample>("t", 10_000, 32).unwrap();
    w.connect();
    w.publish(sample(1000, 0.1)).unwrap();
    // The writer refuses to send a NaN ...
    match w.publish(sample(2000, f64::NAN)) {
        Err(BusError::Refused {
            reject: Reject::NonFinite { field },
            ..
        }) => assert_eq!(field, "roll_rate_rad_s"),
        other => panic!("expected Refused, got {other:?}"),
    }
    assert_eq!(w.stats().refused, 1);
    // ... and a reader rejects what a faulty writer puts on the wire anyway.
    let mut bad = |logical, v| {
        let mut s = sample(logical, v);
        s.header.flags = flags::VALID;
        w.publish_unvalidated(s).unwrap();
    };
    bad(3000, f64::NAN);
    bad(4000, f64::INFINITY);
    bad(5000, f64::NEG_INFINITY);
    bad(6000, 1.0e3);
    let mut no_flags = sample(7000, 0.2);
    no_flags.header.flags = 0;
    w.publish_unvalidated(no_flags).unwrap();
    // A sample whose logical time goes backwards is a replay.
    w.publish(sample(500, 0.3)).unwrap();
    let got = r.read_at(u64::MAX / 2);
    assert_eq!(
        got.value.unwrap().roll_rate_rad_s,
        0.1,
        "only the valid sample is ever returned"
    );
    let st = r.stats();
    assert_eq!(st.rejected, 6, "{st:?}");
    assert!(matches!(
        st.last_reject,
        Some(Reject::LogicalTimeBackwards { .. })
    ));
    drop((w, r, bus));
    d.remove_all();
}

#[test]
fn staleness_is_the_age_of_the_newest_usable_sample() {
    let _turn = shared();
    let d = domain();
    let bus = Bus::open(&d, "n").unwrap();
    let mut w = bus.writer::<GyroSample>("t").unwrap();
    let mut r = bus.reader::<GyroSample>("t", 1_000_000, 32).unwrap();
    w.connect();
    assert!(r.read_at(0).stale, "no value yet is stale");
    w.publish(sample(1_000_000, 0.0)).unwrap();
    assert!(
        !r.read_at(2_000_000).stale,
        "age = one period: fresh enough"
    );
    let s = r.read_at(2_000_001);
    assert!(
        s.stale && s.age_ns == 1_000_001,
        "older than one producer period: stale"
    );
    // A held output (producer's own inputs stale) counts as stale for the consumer.
    let mut held = sample(3_000_000, 0.0);
    held.header.flags = flags::HOLD;
    w.publish(held).unwrap();
    assert!(r.read_at(3_000_000).stale);
    assert_eq!(r.stats().stale_episodes, 2);
    drop((w, r, bus));
    d.remove_all();
}

#[test]
fn overflow_drops_the_oldest_and_counts_the_gap() {
    let _turn = shared();
    let d = domain();
    let bus = Bus::open(&d, "n").unwrap();
    let mut w = bus.writer::<GyroSample>("t").unwrap();
    let mut r = bus.reader::<GyroSample>("t", u64::MAX, 8).unwrap();
    w.connect();
    for k in 1..=100u64 {
        w.publish(sample(k, 0.0)).unwrap(); // never blocks on the slow reader
    }
    let got = r.read_at(1000);
    assert_eq!(
        got.value.unwrap().header.logical_ns,
        100,
        "the newest survives"
    );
    let st = r.stats();
    assert_eq!(st.received, 8, "the queue kept its 8 newest");
    assert_eq!(st.dropped, 0, "the first sample seen sets the baseline");
    for k in 101..=120u64 {
        w.publish(sample(k, 0.0)).unwrap();
    }
    r.poll();
    assert_eq!(
        r.stats().dropped,
        12,
        "20 sent, 8 kept: a gap of 12 sequence numbers"
    );
    drop((w, r, bus));
    d.remove_all();
}

#[test]
fn domains_are_isolated_and_cleaned() {
    let _turn = shared();
    let (d1, d2) = (domain(), domain());
    let b1 = Bus::open(&d1, "n").unwrap();
    let b2 = Bus::open(&d2, "n").unwrap();
    let mut w1 = b1.writer::<GyroSample>("same.name").unwrap();
    // The same topic in another domain is another topic: its own single writer is fine.
    let _w2 = b2.writer::<GyroSample>("same.name").unwrap();
    let mut r2 = b2.reader::<GyroSample>("same.name", u64::MAX, 8).unwrap();
    w1.publish(sample(1, 0.0)).unwrap();
    assert!(
        r2.read_at(10).value.is_none(),
        "no cross-talk between domains"
    );
    assert!(!d1.leftovers().is_empty());
    drop((w1, _w2, r2, b1, b2));
    d1.remove_all();
    d2.remove_all();
    assert!(d1.leftovers().is_empty() && d2.leftovers().is_empty());
}

#[test]
fn leftovers_of_a_dead_owner_are_removed_on_the_next_start() {
    let _turn = shared();
    // A domain whose owner pid is dead: a child that has exited and been reaped.
    let mut child = std::process::Command::new("true").spawn().unwrap();
    let dead = child.id();
    child.wait().unwrap();
    let stale = Domain::with_prefix(&format!("skybus{dead}xdead0_")).unwrap();
    {
        let bus = Bus::open(&stale, "n").unwrap();
        let w = bus.writer::<GyroSample>("t").unwrap();
        // Simulate a crash: the files stay behind.
        std::mem::forget(w);
        std::mem::forget(bus);
    }
    assert!(!stale.leftovers().is_empty());
    let fresh = domain();
    assert!(fresh.remove_leftovers() > 0);
    assert!(
        stale.leftovers().is_empty(),
        "left: {:?}",
        stale.leftovers()
    );
}

/// Raw ports (the recorder's and gateways') exchange the very bytes typed ports do, in both
/// directions, and keep the single-writer rule and validation.
#[test]
fn raw_ports_speak_to_typed_ports_both_ways() {
    let _turn = shared();
    use skybus::msg::Message;
    let d = domain();
    let bus = Bus::open(&d, "raw").unwrap();
    let layout = GyroSample::layout();
    // Typed writer -> raw reader: the bytes are the struct.
    let mut raw_r = bus.raw_reader("imu.gyro", &layout, 32).unwrap();
    let mut w = bus.writer::<GyroSample>("imu.gyro").unwrap();
    w.connect();
    w.publish(sample(1000, 0.25)).unwrap();
    let mut got = Vec::new();
    raw_r.poll_with(|h, bytes| got.push((*h, bytes.to_vec())));
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].0.logical_ns, 1000);
    let m: GyroSample = unsafe { std::ptr::read_unaligned(got[0].1.as_ptr() as *const GyroSample) };
    assert_eq!(m.roll_rate_rad_s, 0.25);
    // A second writer, raw or typed, is refused.
    assert!(matches!(
        bus.raw_writer("imu.gyro", &layout),
        Err(BusError::SecondWriter { .. })
    ));
    drop(w);

    // Raw writer -> typed reader: accepted and validated as any sample.
    let mut typed_r = bus.reader::<GyroSample>("gyro.raw", u64::MAX, 32).unwrap();
    let mut raw_w = bus.raw_writer("gyro.raw", &layout).unwrap();
    raw_w.connect();
    let mut msg = sample(2000, -0.5);
    let bytes = unsafe {
        std::slice::from_raw_parts_mut(
            &mut msg as *mut GyroSample as *mut u8,
            std::mem::size_of::<GyroSample>(),
        )
    };
    raw_w.publish(bytes).unwrap();
    let r = typed_r.read_at(5000);
    let v = r.value.expect("the raw writer's sample arrives");
    assert_eq!((v.header.logical_ns, v.header.seq), (2000, 0));
    assert_eq!(v.roll_rate_rad_s, -0.5);
    assert_eq!(v.header.flags & flags::VALID, flags::VALID);
    // A non-finite field is refused before it is sent, and the wrong size too.
    msg.roll_rate_rad_s = f64::NAN;
    let bytes = unsafe {
        std::slice::from_raw_parts_mut(
            &mut msg as *mut GyroSample as *mut u8,
            std::mem::size_of::<GyroSample>(),
        )
    };
    match raw_w.publish(bytes) {
        Err(BusError::Refused { reject, .. }) => {
            assert_eq!(
                reject,
                Reject::NonFinite {
                    field: "roll_rate_rad_s"
                }
            )
        }
        other => panic!("expected Refused, got {other:?}"),
    }
    assert!(raw_w.publish(&mut [0u8; 8]).is_err());
    assert_eq!(raw_w.stats().published, 1);
    assert_eq!(raw_w.stats().refused, 2);
    assert!(typed_r.read_at(9000).value.unwrap().header.logical_ns == 2000);
    drop((raw_r, raw_w, typed_r, bus));
    d.remove_all();
}

/// A rejected sample never displaces an accepted one, even when the reader's ring is full.
#[test]
fn a_rejected_sample_evicts_nothing_from_a_full_ring() {
    let _turn = shared();
    let d = domain();
    let bus = Bus::open(&d, "ring").unwrap();
    let mut w = bus.writer::<GyroSample>("t").unwrap();
    let mut r = bus.reader::<GyroSample>("t", u64::MAX, 256).unwrap();
    w.connect();
    // Fill the ring (and more) with valid samples at logical 1000 … 40 000.
    for k in 1..=40u64 {
        w.publish(sample(k * 1000, 0.01)).unwrap();
    }
    r.poll();
    // Then a burst of bad samples, all later in logical time.
    for k in 41..=80u64 {
        let _ = w.publish_unvalidated(sample(k * 1000, f64::NAN));
    }
    let got = r.read_at(u64::MAX);
    let v = got.value.expect("the newest valid sample is still there");
    assert_eq!(v.header.logical_ns, 40_000);
    assert!(v.roll_rate_rad_s.is_finite());
    assert_eq!(r.stats().rejected, 40);
    // The oldest sample the ring still holds is valid too.
    let old = r.read_at(40_000 - (skybus::bus::qos::RING as u64 - 1) * 1000);
    assert!(old.value.unwrap().roll_rate_rad_s.is_finite());
    drop((w, r, bus));
    d.remove_all();
}

/// A queuing read hands out every sample valid at its release exactly once, oldest first; one
/// not yet valid waits for a later drain (the LET timeline); a rejected one is counted and
/// never handed out; more than the queue holds between drains is counted as dropped.
#[test]
fn a_queuing_read_hands_out_every_valid_sample_once_in_order() {
    let _turn = shared();
    let d = domain();
    let bus = Bus::open(&d, "q").unwrap();
    let mut w = bus.writer::<GyroSample>("queue").unwrap();
    let mut r = bus.reader::<GyroSample>("queue", 1_000, 256).unwrap();
    w.connect();
    // 100 samples between two drains: more than the sampling ring's 32.
    for k in 1..=100u64 {
        w.publish(sample(k * 1000, k as f64 * 1e-3)).unwrap();
    }
    let mut got = Vec::new();
    let n = r.drain_at(60_000, |s| got.push(s.header.logical_ns));
    assert_eq!(n, 60);
    assert_eq!(got, (1..=60).map(|k| k * 1000).collect::<Vec<_>>());
    // Nothing new is valid at the same time; the 61st waits in the reader, not lost.
    assert_eq!(r.drain_at(60_500, |_| panic!("handed out twice")), 0);
    // An invalid sample on the wire is refused and skipped.
    let mut bad = sample(100_500, 0.0);
    bad.roll_rate_rad_s = f64::NAN;
    w.publish_unvalidated(bad).unwrap();
    w.publish(sample(101_000, 0.1)).unwrap();
    got.clear();
    assert_eq!(r.drain_at(200_000, |s| got.push(s.header.logical_ns)), 41);
    assert_eq!(got.first(), Some(&61_000));
    assert_eq!(got.last(), Some(&101_000));
    assert!(got.windows(2).all(|p| p[0] < p[1]), "in order");
    assert_eq!(r.stats().rejected, 1);
    assert_eq!(r.stats().dropped, 0);
    // The latest-value read still works beside it.
    assert_eq!(r.read_at(200_000).value.unwrap().header.logical_ns, 101_000);
    // 300 samples into a 256-deep queue: the oldest 44 are gone, and counted.
    for k in 0..300u64 {
        w.publish(sample(200_000 + (k + 1) * 1000, 0.0)).unwrap();
    }
    got.clear();
    assert_eq!(r.drain_at(u64::MAX, |s| got.push(s.header.logical_ns)), 256);
    assert_eq!(r.stats().dropped, 44);
    assert_eq!(got.last(), Some(&500_000));
    drop((w, r, bus));
    d.remove_all();
}

skybus::message! {
    #[type_name("test.Frame.v1")]
    /// A 1 MiB camera frame: an exposure time and 1 MiB − 48 bytes of pixels.
    pub struct Frame {
        pub exposure_s: f64 = 1.0,
        pub pixels: [[[[u8; 32]; 32]; 32]; 31],
        pub more: [[[u8; 32]; 32]; 31],
        pub tail: [[u8; 32]; 30],
        pub last: [u8; 16],
    }
}

/// The shared-memory mapping (`/proc/self/maps`) that holds address `at`, if one does.
fn shared_mapping_of(at: usize) -> Option<String> {
    std::fs::read_to_string("/proc/self/maps")
        .unwrap()
        .lines()
        .find_map(|l| {
            let mut parts = l.split_whitespace();
            let (lo, hi) = parts.next()?.split_once('-')?;
            let (lo, hi) = (
                usize::from_str_radix(lo, 16).ok()?,
                usize::from_str_radix(hi, 16).ok()?,
            );
            let path = parts.nth(4).unwrap_or("");
            (lo <= at && at < hi).then(|| path.to_string())
        })
        .filter(|p| p.starts_with("/dev/shm/"))
}

/// A 1 MiB frame is built in the writer's loaned sample and read where it lies: the reader's
/// reference points into the iceoryx2 segment in /dev/shm, not into a copy; the topic gets the
/// shallower queue and ring its size allows; a frame the writer's validation refuses is not sent.
#[test]
fn a_large_frame_is_read_in_place_from_shared_memory() {
    let _turn = shared();
    assert_eq!(core::mem::size_of::<Frame>(), 1 << 20);
    let depth = skybus::bus::qos::depth(1 << 20);
    assert_eq!((depth.max_buffer, depth.ring), (4, 2));
    let d = domain();
    let bus = Bus::open(&d, "frames").unwrap();
    let mut w = bus.writer::<Frame>("camera.frame").unwrap();
    let mut r = bus.reader::<Frame>("camera.frame", u64::MAX, 32).unwrap();
    assert_eq!(r.depth(), 2);
    w.connect();
    for k in 1..=10u64 {
        w.publish_with(|f| {
            f.header.logical_ns = k * 1000;
            f.exposure_s = 1e-3;
            f.pixels[30][31][31][31] = k as u8;
            f.last[15] = 0xa5;
        })
        .unwrap();
        let got = r.read_ref_at(k * 1000);
        let frame = got.value.expect("the frame just sent");
        assert_eq!(frame.header.logical_ns, k * 1000);
        assert_eq!(
            (frame.pixels[30][31][31][31], frame.last[15]),
            (k as u8, 0xa5)
        );
        let at = frame as *const Frame as usize;
        let map = shared_mapping_of(at);
        assert!(
            map.is_some(),
            "frame {k} at {at:#x} is not in a /dev/shm mapping"
        );
        // The whole frame lies in that mapping: the last byte too.
        assert_eq!(shared_mapping_of(at + (1 << 20) - 1), map);
    }
    // The ring keeps two frames: the one before the newest is still readable, not older ones.
    assert_eq!(r.read_ref_at(9_000).value.unwrap().header.logical_ns, 9_000);
    assert!(r.read_ref_at(8_000).value.is_none());
    // Writing more frames than the queue holds between two reads loses the oldest, counted.
    for k in 11..=30u64 {
        w.publish_with(|f| f.header.logical_ns = k * 1000).unwrap();
    }
    let newest = r.read_ref_at(u64::MAX).value.unwrap().header.logical_ns;
    assert_eq!(newest, 30_000);
    assert_eq!(r.stats().dropped, 20 - 4, "a queue of 4 between the reads");
    // Validation runs on the frame in place: a NaN exposure is refused and never sent.
    let refused = w.publish_with(|f| {
        f.header.logical_ns = 31_000;
        f.exposure_s = f64::NAN;
    });
    assert!(
        matches!(refused, Err(BusError::Refused { .. })),
        "{refused:?}"
    );
    assert_eq!(
        r.read_ref_at(u64::MAX).value.unwrap().header.logical_ns,
        30_000
    );
    drop((w, r, bus));
    d.remove_all();
}

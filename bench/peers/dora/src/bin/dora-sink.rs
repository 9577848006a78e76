//! Sink: records filter → sink and source → sink latency, and gaps in the sequence.
use dora_bench::*;
use dora_node_api::{DoraNode, Event};

fn main() -> eyre::Result<()> {
    let (_node, mut events) = DoraNode::init_from_env()?;
    let (mut hop, mut e2e) = (Vec::with_capacity(1 << 20), Vec::with_capacity(1 << 20));
    let (mut next, mut lost, mut received) = (None::<u64>, 0u64, 0u64);
    while let Some(event) = events.recv() {
        match event {
            Event::Input { id, data, .. } if id.as_str() == "in" => {
                let now = now_ns();
                let b: &[u8] = (&data).try_into()?;
                let seq = word(b, SEQ);
                if let Some(e) = next {
                    lost += seq.saturating_sub(e);
                }
                next = Some(seq + 1);
                received += 1;
                hop.push(now.saturating_sub(word(b, FILTER_NS)));
                e2e.push(now.saturating_sub(word(b, SRC_NS)));
            }
            Event::Stop(_) => break,
            _ => {}
        }
    }
    write_samples(
        "sink",
        &[("hop_ns", &hop), ("e2e_ns", &e2e)],
        &[("received", received), ("lost", lost)],
    );
    Ok(())
}

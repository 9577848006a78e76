//! Source: at every 1 ms timer tick, a 64-byte message stamped with its send time; records the
//! interval between ticks.
use dora_bench::*;
use dora_node_api::{dora_core::config::DataId, DoraNode, Event};

fn main() -> eyre::Result<()> {
    let (mut node, mut events) = DoraNode::init_from_env()?;
    let out = DataId::from("out".to_owned());
    let mut seq: u64 = 0;
    let mut buf = [0u8; 64];
    let mut intervals = Vec::with_capacity(1 << 20);
    let mut last = None;
    while let Some(event) = events.recv() {
        match event {
            Event::Input { id, .. } if id.as_str() == "tick" => {
                let now = now_ns();
                if let Some(l) = last {
                    intervals.push(now - l);
                }
                last = Some(now);
                buf[SEQ..SEQ + 8].copy_from_slice(&seq.to_le_bytes());
                buf[SRC_NS..SRC_NS + 8].copy_from_slice(&now_ns().to_le_bytes());
                node.send_output_bytes(out.clone(), Default::default(), buf.len(), &buf)?;
                seq += 1;
            }
            Event::Stop(_) => break,
            _ => {}
        }
    }
    write_samples("src", &[("interval_ns", &intervals)], &[("sent", seq)]);
    Ok(())
}

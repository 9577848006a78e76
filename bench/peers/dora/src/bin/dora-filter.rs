//! Filter: forwards each message at once, stamped; records source → filter latency.
use dora_bench::*;
use dora_node_api::{dora_core::config::DataId, DoraNode, Event};

fn main() -> eyre::Result<()> {
    let (mut node, mut events) = DoraNode::init_from_env()?;
    let out = DataId::from("out".to_owned());
    let mut buf = [0u8; 64];
    let mut hop = Vec::with_capacity(1 << 20);
    while let Some(event) = events.recv() {
        match event {
            Event::Input { id, data, .. } if id.as_str() == "in" => {
                let now = now_ns();
                let bytes: &[u8] = (&data).try_into()?;
                eyre::ensure!(bytes.len() == 64, "expected 64 B, got {}", bytes.len());
                buf.copy_from_slice(bytes);
                hop.push(now.saturating_sub(word(&buf, SRC_NS)));
                buf[FILTER_NS..FILTER_NS + 8].copy_from_slice(&now_ns().to_le_bytes());
                node.send_output_bytes(out.clone(), Default::default(), buf.len(), &buf)?;
            }
            Event::Stop(_) => break,
            _ => {}
        }
    }
    write_samples("filter", &[("hop_ns", &hop)], &[]);
    Ok(())
}

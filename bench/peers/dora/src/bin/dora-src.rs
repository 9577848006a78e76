use dora_node_api::{DoraNode, Event, dora_core::config::DataId};
use std::time::{SystemTime, UNIX_EPOCH};

fn now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

fn main() -> eyre::Result<()> {
    let (mut node, mut events) = DoraNode::init_from_env()?;
    let out = DataId::from("out".to_owned());
    // optional: stop by count instead of --stop-after (0 = unlimited)
    let limit: u64 = std::env::var("BENCH_COUNT").ok().and_then(|s| s.parse().ok()).unwrap_or(0);
    let mut seq: u64 = 0;
    let mut buf = [0u8; 64];

    while let Some(event) = events.recv() {
        match event {
            Event::Input { id, .. } if id.as_str() == "tick" => {
                buf[0..8].copy_from_slice(&seq.to_le_bytes());
                buf[8..16].copy_from_slice(&now_ns().to_le_bytes());
                node.send_output_bytes(out.clone(), Default::default(), buf.len(), &buf)?;
                seq += 1;
                if limit != 0 && seq >= limit {
                    break; // node exits -> downstream inputs close -> dataflow ends
                }
            }
            Event::Stop(_) => break,
            _ => {}
        }
    }
    eprintln!("src: sent {seq} messages");
    Ok(())
}

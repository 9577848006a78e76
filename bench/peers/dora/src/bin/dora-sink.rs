use dora_node_api::{DoraNode, Event};
use std::time::{SystemTime, UNIX_EPOCH};

fn now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

fn main() -> eyre::Result<()> {
    let (_node, mut events) = DoraNode::init_from_env()?;
    let mut lat_ns: Vec<u64> = Vec::with_capacity(1 << 20);
    let mut next_seq: Option<u64> = None;
    let mut lost: u64 = 0;

    while let Some(event) = events.recv() {
        match event {
            Event::Input { id, data, .. } if id.as_str() == "in" => {
                let t = now_ns();
                let bytes: &[u8] = (&data).try_into()?;
                let seq = u64::from_le_bytes(<[u8; 8]>::try_from(&bytes[0..8])?);
                let stamp = u64::from_le_bytes(<[u8; 8]>::try_from(&bytes[8..16])?);
                if let Some(e) = next_seq {
                    lost += seq.saturating_sub(e);
                }
                next_seq = Some(seq + 1);
                lat_ns.push(t.saturating_sub(stamp));
            }
            Event::Stop(_) => break,
            _ => {}
        }
    }
    report("dora", &mut lat_ns, lost);
    Ok(())
}

fn report(tag: &str, v: &mut [u64], lost: u64) {
    if v.is_empty() {
        println!("{tag}: no samples");
        return;
    }
    v.sort_unstable();
    let p = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
    println!(
        "{tag}: n={} lost={} lat_us p50={:.1} p90={:.1} p99={:.1} p99.9={:.1} max={:.1}",
        v.len(), lost, p(0.5), p(0.9), p(0.99), p(0.999), p(1.0)
    );
}

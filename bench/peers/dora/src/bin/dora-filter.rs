use dora_node_api::{DoraNode, Event, dora_core::config::DataId};

fn main() -> eyre::Result<()> {
    let (mut node, mut events) = DoraNode::init_from_env()?;
    let out = DataId::from("out".to_owned());
    let mut buf = [0u8; 64];

    while let Some(event) = events.recv() {
        match event {
            Event::Input { id, data, .. } if id.as_str() == "in" => {
                // DoraArray -> &[u8]: works because send_output_bytes/raw emit an Arrow UInt8 array
                let bytes: &[u8] = (&data).try_into()?;
                eyre::ensure!(bytes.len() == 64, "expected 64 B, got {}", bytes.len());
                buf.copy_from_slice(bytes);
                buf[16] = buf[16].wrapping_add(1); // trivial "filter" work
                node.send_output_raw(out.clone(), Default::default(), buf.len(), |o| {
                    o.copy_from_slice(&buf)
                })?;
            }
            Event::Stop(_) => break,
            _ => {}
        }
    }
    Ok(())
}

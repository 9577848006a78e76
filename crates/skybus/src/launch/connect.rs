//! `DIR/connect.json`: everything a process that skybus did not start needs to join a running
//! deployment — the iceoryx2 config of the run's domain, and per topic its iceoryx2 service name,
//! type name, size, alignment and field layout (header fields flattened as `header.seq` …).
//! Written as soon as the domain exists, before any service starts.

use crate::bus::{qos, service_name};
use crate::msg::MessageLayout;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Debug, Clone, Serialize)]
/// The contents of `connect.json`.
pub struct Connect {
    /// Load with iceoryx2's `Config::from_file` (Python: `iceoryx2.config.from_file`).
    pub iceoryx2_config: String,
    /// The deployment's name.
    pub deployment: String,
    /// The launcher's pid: the deployment runs while it lives.
    pub launcher_pid: u32,
    /// The QoS every skybus topic is created with (a topic's own `subscriber_max_buffer_size`
    /// and `subscriber_max_borrowed_samples` say what its payload's size gets); an opener must
    /// not ask for more.
    pub qos: ConnectQos,
    /// Every topic of the deployment, by name.
    pub topics: BTreeMap<String, ConnectTopic>,
}

#[derive(Debug, Clone, Serialize)]
/// The QoS of every skybus topic (iceoryx2 publish-subscribe service settings).
pub struct ConnectQos {
    /// Publishers per service.
    pub max_publishers: usize,
    /// Subscribers per service.
    pub max_subscribers: usize,
    /// Nodes per service.
    pub max_nodes: usize,
    /// Samples a late subscriber receives.
    pub history_size: usize,
    /// Samples a subscriber buffers (payloads up to about 29 KiB; see each topic's).
    pub subscriber_max_buffer_size: usize,
    /// Samples a subscriber may hold at once (payloads up to about 29 KiB; see each topic's).
    pub subscriber_max_borrowed_samples: usize,
    /// A full buffer drops its oldest sample instead of blocking the writer.
    pub enable_safe_overflow: bool,
}

#[derive(Debug, Clone, Serialize)]
/// One topic, as a foreign participant opens it.
pub struct ConnectTopic {
    /// The iceoryx2 service name.
    pub service_name: String,
    /// Who writes it (`service/task`).
    pub writer: String,
    /// Samples a subscriber of this topic may buffer (by its payload's size).
    pub subscriber_max_buffer_size: usize,
    /// Samples a subscriber of this topic may hold at once.
    pub subscriber_max_borrowed_samples: usize,
    #[serde(flatten)]
    /// Type name, size, alignment and fields.
    pub layout: MessageLayout,
}

impl Connect {
    /// What a foreign participant needs to join deployment `d` on the domain configured by `iceoryx2_config`.
    pub fn new(
        d: &crate::config::Deployment,
        catalog: &crate::config::Catalog,
        iceoryx2_config: &Path,
    ) -> Self {
        let topics = d
            .topics(catalog)
            .into_iter()
            .map(|(name, info)| {
                let depth = qos::depth(info.layout.size);
                (
                    name.clone(),
                    ConnectTopic {
                        service_name: service_name(&name),
                        writer: format!("{}/{}", info.writer.0, info.writer.1),
                        subscriber_max_buffer_size: depth.max_buffer,
                        subscriber_max_borrowed_samples: depth.borrowed(),
                        layout: info.layout,
                    },
                )
            })
            .collect();
        Self {
            iceoryx2_config: iceoryx2_config.display().to_string(),
            deployment: d.name.clone(),
            launcher_pid: std::process::id(),
            qos: ConnectQos {
                max_publishers: 1,
                max_subscribers: qos::MAX_SUBSCRIBERS,
                max_nodes: qos::MAX_NODES,
                history_size: qos::HISTORY,
                subscriber_max_buffer_size: qos::depth(0).max_buffer,
                subscriber_max_borrowed_samples: qos::depth(0).borrowed(),
                enable_safe_overflow: true,
            },
            topics,
        }
    }
}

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
pub struct Connect {
    /// Load with iceoryx2's `Config::from_file` (Python: `iceoryx2.config.from_file`).
    pub iceoryx2_config: String,
    pub deployment: String,
    /// The launcher's pid: the deployment runs while it lives.
    pub launcher_pid: u32,
    /// The QoS every skybus topic is created with; an opener must not ask for more.
    pub qos: ConnectQos,
    pub topics: BTreeMap<String, ConnectTopic>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ConnectQos {
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub max_nodes: usize,
    pub history_size: usize,
    pub subscriber_max_buffer_size: usize,
    pub enable_safe_overflow: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct ConnectTopic {
    pub service_name: String,
    /// Who writes it (`service/task`).
    pub writer: String,
    #[serde(flatten)]
    pub layout: MessageLayout,
}

impl Connect {
    pub fn new(
        d: &crate::config::Deployment,
        catalog: &crate::config::Catalog,
        iceoryx2_config: &Path,
    ) -> Self {
        let topics = d
            .topics(catalog)
            .into_iter()
            .map(|(name, info)| {
                (
                    name.clone(),
                    ConnectTopic {
                        service_name: service_name(&name),
                        writer: format!("{}/{}", info.writer.0, info.writer.1),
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
                subscriber_max_buffer_size: qos::MAX_BUFFER,
                enable_safe_overflow: true,
            },
            topics,
        }
    }
}

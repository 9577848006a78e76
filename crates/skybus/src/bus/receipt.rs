//! Receipts: what a foreign participant's topic looked like to one consumer.
//!
//! A foreign writer (a console, a Python rig) has no logical clock, so its consumer stamps each
//! sample with the logical time of the release that first sees it
//! ([`super::Reader::set_stamp_on_receipt`]). That stamp depends on when the sample arrived in
//! wall-clock time, which no replay can know. So the consumer republishes every sample it
//! accepts, as stamped, on a receipt topic of its own ([`receipt_topic`]); the recorder records
//! it, and a replay feeds each consumer its receipts at their logical times. Two consumers of
//! one foreign topic each get theirs: they may have seen a sample at different releases.

use super::BusError;
use crate::msg::Message;
use iceoryx2::prelude::*;

/// The topic on which task `task` of service `service` logs the samples of the foreign topic
/// `topic` it accepted: `<topic>@<service>.<task>`.
pub fn receipt_topic(topic: &str, service: &str, task: &str) -> String {
    format!("{topic}@{service}.{task}")
}

/// Whether `topic` is a receipt topic (a topic name never holds '@').
pub fn is_receipt_topic(topic: &str) -> bool {
    topic.contains('@')
}

/// The publisher of one consumer's receipts of a foreign topic. It claims no status-page slot
/// (it is the consumer's bookkeeping, not a port of the deployment).
pub struct ReceiptLog<T: Message> {
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>,
    _service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    seq: u64,
    failed: u64,
}

impl<T: Message> ReceiptLog<T> {
    /// The log on the receipt topic `topic` (see [`receipt_topic`]), whose service is `service`.
    pub(crate) fn new(
        service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<
            ipc::Service,
            T,
            (),
        >,
        topic: &str,
    ) -> Result<Self, BusError> {
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(|e| super::writer_error(topic, "receipt log", e))?;
        Ok(Self {
            publisher,
            _service: service,
            seq: 0,
            failed: 0,
        })
    }

    /// Sends `msg` as the consumer stamped it, numbered in the log's own sequence (so a reader
    /// of the receipts counts no gap for a sample the consumer refused). One loan and one send:
    /// no allocation of skybus's, no lock, no syscall.
    pub fn log(&mut self, msg: &T) {
        let mut m = *msg;
        m.header_mut().seq = self.seq;
        let sent = self
            .publisher
            .loan_uninit()
            .map(|s| s.write_payload(m))
            .map_err(|_| ())
            .and_then(|s| s.send().map_err(|_| ()));
        match sent {
            Ok(_) => self.seq += 1,
            Err(()) => self.failed += 1,
        }
    }

    /// Receipts that could not be sent (none in a healthy run).
    pub fn failed(&self) -> u64 {
        self.failed
    }
}

//! # skybus
//!
//! Zero-copy shared-memory real-time middleware for avionics. Every service runs as its own
//! deterministic process; processes exchange fixed-size typed messages over iceoryx2 shared
//! memory ([`bus`]); each process's tasks are released by a rate-monotonic executor ([`exec`])
//! on a fixed core under logical execution time; latency histograms ([`metrics`]) prove every
//! deadline. This crate is the middleware alone: it knows no task kind, no message type and no
//! flight quantity. Bundles of services (the flight bundle is one) are crates on its public API
//! and plug in as processes.
//!
//! Layout (one concern per module; see `docs/DESIGN.md`):
//! - [`msg`] — `#[repr(C)]` payloads with one [`msg::Header`], their layouts and validation;
//! - [`bus`] — single-writer topics, latest-value LET reads, queues, stale detection, domains;
//! - [`time`] — CLOCK_MONOTONIC reads and absolute sleeps (below the bus and the executor);
//! - [`status`] — live status pages in shared memory (what `skybus top` and health read);
//! - [`exec`] — SCHED_FIFO task threads, absolute releases, per-release histograms;
//! - [`sched`] — priority assignment, Liu–Layland, exact response-time analysis, chains;
//! - [`metrics`] — fixed-bounds latency histograms and percentiles;
//! - [`config`] — deployments (strict TOML), the catalog of kinds, the plan;
//! - [`component`] — the public service API: a registry of task kinds with typed ports, for any
//!   crate's service binary, and the bundle side (deployment sections, evaluation);
//! - [`gateway`] — task kinds that map topics to the outside world (UDP datagrams);
//! - [`launch`] — the launcher: spawning, supervising and stopping service processes, the
//!   recorder, lockstep and replay, and the service runtime every binary's `main` calls;
//! - [`report`] — report.json, the deadline table, HdrHistogram logs, plots.

#![warn(missing_docs)]

pub mod bus;
pub mod component;
pub mod config;
pub mod exec;
pub mod gateway;
pub mod launch;
pub mod metrics;
pub mod msg;
pub mod report;
pub mod sched;
pub mod status;
pub mod time;

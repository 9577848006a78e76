//! # skybus
//!
//! Zero-copy shared-memory real-time middleware for avionics. Every flight algorithm runs as its
//! own deterministic service process; processes exchange fixed-size typed messages over iceoryx2
//! shared memory ([`bus`]); each process's tasks are released by a rate-monotonic executor
//! ([`exec`]) on a fixed core; latency histograms ([`metrics`]) prove every deadline.
//!
//! Layout (one concern per module; see `docs/DESIGN.md`):
//! - [`msg`] — `#[repr(C)]` payloads with one [`msg::Header`], and their validation;
//! - [`bus`] — single-writer topics, latest-value LET reads, stale detection, isolated domains;
//! - [`time`] — CLOCK_MONOTONIC reads and absolute sleeps (below the bus and the executor);
//! - [`status`] — live status pages in shared memory (what `skybus top` and health checks read);
//! - [`exec`] — SCHED_FIFO task threads, absolute releases, per-release histograms;
//! - [`sched`] — priority assignment, Liu–Layland, exact response-time analysis, partitioning;
//! - [`config`] — deployments (strict TOML) and their validation;
//! - [`component`] — the public service API: a registry of task kinds with typed ports, for any
//!   crate's service binary;
//! - [`gateway`] — task kinds that map topics to the outside world (UDP datagrams), on the
//!   public service API;
//! - [`launch`] — spawning, supervising and stopping service processes; the service runtime;
//! - [`top`] — `skybus top`: the live view of a running deployment, from its status pages;
//! - [`report`] — report.json, the deadline table, HdrHistogram logs;
//! - [`flight`] — the flight bundle on that API: its messages, kinds, deployment sections, task
//!   bodies and scoring (the core above knows none of it);
//! - [`algo`] — the seven papers' algorithms, pure and allocation-free per step;
//! - [`sim`] — plants and sensors.

pub mod algo;
pub mod analyze;
pub mod bus;
pub mod component;
pub mod config;
pub mod exec;
pub mod flight;
pub mod gateway;
pub mod launch;
pub mod metrics;
pub mod msg;
pub mod report;
pub mod sched;
pub mod sim;
pub mod status;
pub mod time;
pub mod top;

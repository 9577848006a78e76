//! The integration tests of skybus's binaries, one module per concern (each file beside this
//! one), in one test binary: cargo builds and links it once. Its tests take turns on the
//! machine (`common::exclusive`, `common::shared`): a real-time deployment flies alone, and
//! tests that fly nothing in real time (checks, lockstep, analyses, the book) run beside each
//! other but never beside one that does, so no verdict depends on what else the suite runs.
//!
//! `hot_path_alloc` is a binary of its own: it installs a counting global allocator.

#[path = "common/mod.rs"]
mod common;

#[path = "analyze.rs"]
mod analyze;
#[path = "book.rs"]
mod book;
#[path = "bus.rs"]
mod bus;
#[path = "check.rs"]
mod check;
#[path = "component.rs"]
mod component;
#[path = "datalink.rs"]
mod datalink;
#[path = "default_run.rs"]
mod default_run;
#[path = "determinism.rs"]
mod determinism;
#[path = "doctor.rs"]
mod doctor;
#[path = "expect.rs"]
mod expect;
#[path = "faults.rs"]
mod faults;
#[path = "flight.rs"]
mod flight;
#[path = "foreign.rs"]
mod foreign;
#[path = "gateway.rs"]
mod gateway;
#[path = "health.rs"]
mod health;
#[path = "health_table.rs"]
mod health_table;
#[path = "hostile.rs"]
mod hostile;
#[path = "jsbsim.rs"]
mod jsbsim;
#[path = "lanes.rs"]
mod lanes;
#[path = "layering.rs"]
mod layering;
#[path = "lockdown.rs"]
mod lockdown;
#[path = "machine.rs"]
mod machine;
#[path = "partitioning.rs"]
mod partitioning;
#[path = "properties.rs"]
mod properties;
#[path = "replay.rs"]
mod replay;
#[path = "restart.rs"]
mod restart;
#[path = "sensing.rs"]
mod sensing;
#[path = "systemd.rs"]
mod systemd;
#[path = "top.rs"]
mod top;
#[path = "unprivileged.rs"]
mod unprivileged;
#[path = "zenoh.rs"]
mod zenoh;

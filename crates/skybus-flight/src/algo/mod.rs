//! The seven papers' algorithms (`docs/papers.md`): pure, deterministic, no allocation per step.

pub mod closed_loop;
pub mod datalink;
pub mod identification;
pub mod ins_session;
pub mod memory;
pub mod mems_filter;
pub mod roll_autopilot;
pub mod sideslip;
pub mod stability;
pub mod sun_sensor;
pub mod wings_level;

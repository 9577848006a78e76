//! The seed papers' algorithms: pure, deterministic, no allocation per step.

pub mod mems_filter;
pub mod roll_autopilot;
pub mod sideslip;
pub mod closed_loop;
pub mod datalink;
pub mod stability;
pub mod identification;
pub mod ins_session;
pub mod sun_sensor;

//! Gateways: task kinds that connect topics to the world outside the bus (devices, simulators,
//! other networks), written on the public service API like any user's service.

pub mod udp;
pub mod wire;

//! The `roll-autopilot` service process. All logic lives in the library; see `skybus_flight::tasks`.
fn main() -> std::process::ExitCode {
    skybus_flight::service_main(skybus_flight::TaskKind::RollAutopilot)
}

//! The `longitudinal-plant` service process. All logic lives in the library; see `skybus::flight::tasks`.
fn main() -> std::process::ExitCode {
    skybus::flight::service_main(skybus::flight::TaskKind::LongitudinalPlant)
}

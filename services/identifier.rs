//! The `identifier` service process. All logic lives in the library; see `skybus::tasks`.
fn main() -> std::process::ExitCode {
    skybus::launch::service::service_main(skybus::config::TaskKind::Identifier)
}

//! `skybus-analyze`: the flight bundle's `analyze` command (`skybus analyze …` runs it).
fn main() -> std::process::ExitCode {
    skybus_flight::cli::analyze::main()
}

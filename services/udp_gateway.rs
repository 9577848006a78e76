//! The `udp-gateway` service binary: the gateway kind on the public service API, exactly as a
//! user's service binary is written (see `skybus::gateway::udp`).
fn main() -> std::process::ExitCode {
    skybus::component::Registry::new()
        .kind(skybus::gateway::udp::kind())
        .main()
}

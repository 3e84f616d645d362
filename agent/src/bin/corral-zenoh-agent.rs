//! `corral-zenoh-agent rID RUN < CONFIG.json`: one robot's process over Zenoh, started by
//! `corral run --transport zenoh` and `corral node` (the session's options in `CORRAL_ZENOH`).

fn main() -> std::process::ExitCode {
    broker_free_net::zenoh::session::logs_from_env();
    corral_agent::process::agent_main("corral-zenoh-agent", corral_agent::process::zenoh::run)
}

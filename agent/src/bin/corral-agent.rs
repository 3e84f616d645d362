//! `corral-agent rID RUN < CONFIG.json`: one robot's process over iceoryx2, started by `corral run`
//! (over Zenoh, `corral-zenoh-agent` is the robot).

fn main() -> std::process::ExitCode {
    corral_agent::process::agent_main("corral-agent", corral_agent::process::run)
}

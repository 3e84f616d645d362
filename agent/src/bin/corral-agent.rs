//! `corral-agent rID RUN < CONFIG.json`: one robot's process, started by `corral run`.

fn main() -> std::process::ExitCode {
    corral_agent::process::agent_main("corral-agent", corral_agent::process::run)
}

//! `corral-agent RUN < CONFIG.json`: one robot's process, started by `corral run`.

use std::io::Read;
use std::process::ExitCode;

use corral_agent::config::AgentConfig;

fn main() -> ExitCode {
    broker_free_net::iceoryx::quiet_logs();
    let Some(run) = std::env::args().nth(1) else {
        eprintln!("usage: corral-agent RUN < CONFIG.json");
        return ExitCode::from(2);
    };
    let mut text = String::new();
    let config: AgentConfig = match std::io::stdin()
        .read_to_string(&mut text)
        .map_err(|e| e.to_string())
        .and_then(|_| serde_json::from_str(&text).map_err(|e| e.to_string()))
    {
        Ok(config) => config,
        Err(e) => {
            eprintln!("corral-agent: configuration on stdin: {e}");
            return ExitCode::from(2);
        }
    };
    let id = config.id;
    match corral_agent::process::run(&run, config) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("corral-agent {id}: {e}");
            ExitCode::FAILURE
        }
    }
}

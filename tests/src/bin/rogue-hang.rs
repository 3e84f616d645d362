//! `rogue-hang rID RUN < CONFIG.json`: a robot that connects to run RUN like a real agent and then
//! never answers a tick. It blocks until a signal ends it (SIGTERM's default action does). With
//! `CORRAL_ROGUE_QUIT` set (see `rogue-quit`) it instead ends on its own, with an error, as soon as
//! the first tick arrives: a robot whose process dies mid-run without any fault.

use std::convert::Infallible;
use std::process::ExitCode;
use std::time::Duration;

use broker_free_net::broadcast::ClockSegment;
use broker_free_net::iceoryx::RunNamespace;
use broker_free_net::iceoryx::clock::AgentPorts;
use broker_free_net::iceoryx::namespace::agent_node_name;
use broker_free_net::iceoryx::peer::PeerLinks;
use broker_free_net::localization::Localization;
use corral_agent::config::AgentConfig;
use corral_agent::process::{agent_main, heard_whole, peer_sizing};

/// Set by `rogue-quit`: end at the first tick instead of hanging.
const QUIT: &str = "CORRAL_ROGUE_QUIT";

/// Connects as robot `config.id` (its peer service and its tick ports, so the world counts it as
/// connected) and blocks for good, or with `CORRAL_ROGUE_QUIT` until the first tick; returns
/// only an error.
fn connect_and_hang(run: &str, config: &AgentConfig) -> Result<Infallible, String> {
    let ns = RunNamespace::new(run).map_err(|e| e.to_string())?;
    let node = ns
        .node(&agent_node_name(config.id))
        .map_err(|e| e.to_string())?;
    let _links = PeerLinks::new(
        &node,
        &ns,
        config.id,
        &[],
        heard_whole(&config.team, config.id),
        peer_sizing(&config.team),
    )
    .map_err(|e| e.to_string())?;
    let robots = config.team.robots();
    let clock = ClockSegment::inherited(robots).map_err(|e| e.to_string())?;
    let mut ports =
        AgentPorts::new(&node, &ns, config.id, robots, clock).map_err(|e| e.to_string())?;
    if std::env::var_os(QUIT).is_some() {
        let mut loc = Localization::default();
        ports
            .wait_tick(&mut loc, Duration::from_secs(60))
            .map_err(|e| e.to_string())?;
        return Err("quits at its first tick, as asked".into());
    }
    loop {
        std::thread::park();
    }
}

fn main() -> ExitCode {
    agent_main("rogue-hang", |run, config| {
        connect_and_hang(run, &config).map(|never| match never {})
    })
}

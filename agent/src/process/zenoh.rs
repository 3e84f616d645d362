//! The agent as its own process over Zenoh (`corral-zenoh-agent`): the same robot as
//! [`super::run`], a peer of the run's Zenoh session, possibly on another host than the world.
//! Its packets, the tick and its answers go over the network, and no clock segment is
//! inherited. The launcher (`corral run --transport zenoh`, `corral node`) passes the session's
//! options in [`ZENOH_VAR`].

use std::time::Duration;

use broker_free_net::localization::{Localization, SpatialGrid};
use broker_free_net::message::{ControlMsg, RobotId};
use broker_free_net::zenoh::clock::ZenohAgent;
use broker_free_net::zenoh::keys::RunKeys;
use broker_free_net::zenoh::peer::ZenohPeer;
use broker_free_net::zenoh::session::{self, SessionOptions};

use super::{AgentProcessError, serve};
use crate::config::AgentConfig;
use crate::runner::AgentRunner;

/// The environment variable that carries a robot's Zenoh session: its [`SessionOptions`] as
/// JSON (set by `corral run --transport zenoh` and `corral node`).
pub const ZENOH_VAR: &str = "CORRAL_ZENOH";

/// How long a robot on Zenoh waits for its handshake, and a tick for the packets of the tick
/// before (see [`broker_free_net::zenoh::peer::PeerInbox::wait_for_round`]).
const ZENOH_PATIENCE: Duration = Duration::from_secs(10);

/// The Zenoh session options that [`ZENOH_VAR`] carries (`None`: the variable is not set).
fn session_options(value: Option<String>) -> Result<SessionOptions, AgentProcessError> {
    let text = value.ok_or_else(|| {
        AgentProcessError::ZenohSettings(
            "not set (corral run --transport zenoh and corral node set it)".into(),
        )
    })?;
    serde_json::from_str(&text).map_err(|e| AgentProcessError::ZenohSettings(e.to_string()))
}

/// [`serve`] over Zenoh, then closes the session (the last answer goes out first).
fn serve_over_zenoh(
    mut ports: ZenohAgent,
    me: RobotId,
    answer: impl FnMut(&Localization) -> Result<ControlMsg, AgentProcessError>,
) -> Result<(), AgentProcessError> {
    let outcome = serve(&mut ports, me, answer);
    ports.close();
    outcome
}

/// Runs robot `config.id` in run `run` over Zenoh until the world stops the run. The runner's
/// subscriptions are made before the handshake, so that every process of the run holds the
/// robot's subscriber before its first tick.
pub fn run(run: &str, config: AgentConfig) -> Result<(), AgentProcessError> {
    let options = session_options(std::env::var(ZENOH_VAR).ok())?;
    let (me, robots) = (config.id, config.team.robots());
    let keys = RunKeys::new(run)?;
    let session = session::open(&options)?;
    let links = ZenohPeer::new(&session, &keys, me, robots)?;
    let inbox = links.inbox();
    let mut runner = AgentRunner::new(config, links)?;
    let ports = ZenohAgent::new(&session, &keys, (me, robots), inbox, ZENOH_PATIENCE)?;
    let grid = SpatialGrid::scanning();
    serve_over_zenoh(ports, me, |loc| Ok(runner.step(loc, &grid)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_or_malformed_session_settings_are_refused_naming_the_variable() {
        let missing = session_options(None).unwrap_err().to_string();
        assert!(missing.starts_with("CORRAL_ZENOH: not set"), "{missing}");
        let malformed = session_options(Some("{\"listen\": 5".into()))
            .unwrap_err()
            .to_string();
        assert!(malformed.starts_with("CORRAL_ZENOH: "), "{malformed}");
        assert!(malformed.contains("line 1"), "{malformed}");
        let options = SessionOptions::default();
        let text = serde_json::to_string(&options).unwrap();
        assert_eq!(session_options(Some(text)).unwrap(), options);
    }
}

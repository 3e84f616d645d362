//! The agent as its own process: one robot over iceoryx2, woken by the world's tick.
//!
//! Lifecycle: read the configuration, open the peer links and the tick channel (the controls
//! publisher last: the world counts it as "connected"), then per tick: wait for the world,
//! step the runner, reply. A stop from the world ends the loop cleanly, and the agent prints its
//! peak resident set for the launcher; a robot the world shows as stopped does nothing.

use std::time::Duration;

use broker_free_net::iceoryx::clock::{AgentPorts, TickWait};
use broker_free_net::iceoryx::namespace::agent_node_name;
use broker_free_net::iceoryx::peer::{PeerLinks, PeerSizing};
use broker_free_net::iceoryx::{IceoryxError, RunNamespace};
use broker_free_net::localization::{Localization, SpatialGrid};
use broker_free_net::message::{RobotId, Role};
use broker_free_net::peak_rss::{own_peak_rss_kib, report_line};

use crate::config::{AgentConfig, Team};
use crate::runner::{AgentRunner, RunnerError};

/// Why an agent process ended with an error.
#[derive(Debug, thiserror::Error)]
pub enum AgentProcessError {
    /// iceoryx2 failed.
    #[error(transparent)]
    Iceoryx(#[from] IceoryxError),
    /// The agent could not start.
    #[error(transparent)]
    Runner(#[from] RunnerError),
    /// Nothing came from the world for too long.
    #[error("no tick from the world for {0:?}")]
    WorldSilent(Duration),
}

/// How long an agent waits for the next tick before it gives up on the world.
const WORLD_SILENCE: Duration = Duration::from_secs(60);

/// The sizing every robot of a run gives the peer services.
pub fn peer_sizing(team: &Team) -> PeerSizing {
    PeerSizing {
        partition_len: team.leaders,
        max_subscribers: team.leaders + 4,
        max_readers: team.robots() + 4,
        max_publishers: 4,
    }
}

/// The peers whose whole packets robot `me` hears: a leader needs its fellow leaders' GRAPE
/// messages; everyone else (and a leader hearing a target) needs states alone, which the
/// runner would otherwise strip before any check.
pub fn heard_whole(team: &Team, me: RobotId) -> std::ops::Range<RobotId> {
    match team.role_of(me) {
        Some(Role::Leader) => {
            let first = team.targets.len() as RobotId;
            first..first + team.leaders as RobotId
        }
        _ => 0..0,
    }
}

/// Writes `line` to the launcher (standard output). A launcher that does not listen loses
/// nothing the run needs.
fn tell_launcher(line: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{line}").and_then(|()| out.flush());
}

/// Runs robot `config.id` in run `run` until the world stops the run.
pub fn run(run: &str, config: AgentConfig) -> Result<(), AgentProcessError> {
    let ns = RunNamespace::new(run)?;
    let node = ns.node(&agent_node_name(config.id))?;
    let me = config.id;
    let robots = config.team.robots();
    let links = PeerLinks::new(
        &node,
        &ns,
        me,
        &[],
        heard_whole(&config.team, me),
        peer_sizing(&config.team),
    )?;
    let mut runner = AgentRunner::new(config, links)?;
    let mut ports = AgentPorts::new(&node, &ns, me, robots)?;
    // Tell a launcher that waits (a robot started mid-run) that the next tick will reach us.
    tell_launcher("ready");
    let mut loc = Localization::default();
    // Two neighbour queries a tick: scanning N bodies beats indexing them.
    let grid = SpatialGrid::scanning();
    loop {
        match ports.wait_tick(&mut loc, WORLD_SILENCE)? {
            TickWait::Tick(_) => {
                if loc.stopped.get(me as usize).copied().unwrap_or(true) {
                    continue;
                }
                let control = runner.step(&loc, &grid)?;
                ports.reply(&control)?;
            }
            TickWait::Stop => {
                // The launcher's wait4 would count its own pages from before our exec.
                if let Some(kib) = own_peak_rss_kib() {
                    tell_launcher(&report_line(kib));
                }
                return Ok(());
            }
            TickWait::TimedOut => return Err(AgentProcessError::WorldSilent(WORLD_SILENCE)),
        }
    }
}

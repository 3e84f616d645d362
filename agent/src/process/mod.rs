//! The agent as its own process: one robot over iceoryx2, woken by the world's tick through the
//! run's clock segment (inherited from the launcher, see [`broker_free_net::broadcast`]).
//!
//! Lifecycle: read the configuration, open the peer links and the tick channel (the controls
//! publisher last: the world counts it as "connected"), then per tick: wait for the world,
//! step the runner, reply. A stop from the world ends the loop cleanly, and the agent prints its
//! memory (peak resident set and proportional set) for the launcher; a robot the world shows as
//! stopped does nothing.
//!
//! Over Zenoh the same robot is another program, `corral-zenoh-agent` ([`zenoh`]): an agent
//! over iceoryx2 links none of Zenoh, so its executable is a fifth the size and the pages it
//! touches, shared by the run's hundreds of agents but counted in each one's resident set, are
//! fewer (docs/clock.md, agent memory).
//!
//! [`run_idle`] is the same process without the robot: it opens only the tick channel and
//! answers every tick with a zero control, so that a benchmark can time a run's skeleton (world,
//! localization, recording and replies) apart from what the robots compute.

pub mod zenoh;

use std::time::Duration;

use broker_free_net::broadcast::{ClockError, ClockSegment};
use broker_free_net::iceoryx::clock::AgentPorts;
use broker_free_net::iceoryx::namespace::agent_node_name;
use broker_free_net::iceoryx::peer::{PeerLinks, PeerSizing};
use broker_free_net::iceoryx::{IceoryxError, RunNamespace};
use broker_free_net::localization::{Localization, SpatialGrid};
use broker_free_net::memory::MemoryReport;
use broker_free_net::message::{ControlMsg, RobotId, Role};
use broker_free_net::tick::{AgentEnd, TickWait};
use broker_free_net::zenoh::ZenohError;

use crate::config::{AgentConfig, Team};
use crate::runner::{AgentRunner, RunnerError};

/// Why an agent process ended with an error.
#[derive(Debug, thiserror::Error)]
pub enum AgentProcessError {
    /// iceoryx2 failed.
    #[error(transparent)]
    Iceoryx(#[from] IceoryxError),
    /// Zenoh failed.
    #[error(transparent)]
    Zenoh(#[from] ZenohError),
    /// The Zenoh settings in the environment are missing or do not parse.
    #[error("{var}: {0}", var = zenoh::ZENOH_VAR)]
    ZenohSettings(String),
    /// The run's clock segment is missing or not the run's.
    #[error(transparent)]
    Clock(#[from] ClockError),
    /// The agent could not start.
    #[error(transparent)]
    Runner(#[from] RunnerError),
    /// Nothing came from the world for too long.
    #[error("no tick from the world for {0:?}")]
    WorldSilent(Duration),
}

/// How long an agent waits for the next tick before it gives up on the world.
const WORLD_SILENCE: Duration = Duration::from_secs(60);

/// The sizing every robot of a run gives the peer services. Boards are read by followers (each
/// reads the robots in its sensing range), and a target's board by every leader as well (see
/// [`heard_whole`]); the 4 spare readers are for the ports of a restarted robot's earlier
/// process, kept until iceoryx2 has removed them.
pub fn peer_sizing(team: &Team) -> PeerSizing {
    PeerSizing {
        partition_len: team.leaders,
        max_subscribers: team.leaders + 4,
        max_readers: team.followers + 4,
        wide_boards: team.targets.len() as RobotId,
        extra_readers: team.leaders,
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
    let clock = ClockSegment::inherited(config.team.robots())?;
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
    let mut ports = AgentPorts::new(&node, &ns, me, robots, clock)?;
    // Two neighbour queries a tick: scanning N bodies beats indexing them.
    let grid = SpatialGrid::scanning();
    serve(&mut ports, me, |loc| Ok(runner.step(loc, &grid)?))
}

/// Runs robot `config.id`'s place in run `run` without the robot: no peer links, no runner,
/// a zero control ([`ControlMsg::idle`]) for every tick until the world stops the run.
pub fn run_idle(run: &str, config: AgentConfig) -> Result<(), AgentProcessError> {
    let (me, robots) = (config.id, config.team.robots());
    let role = config.team.role_of(me).unwrap_or(Role::Follower);
    let answer = |loc: &Localization| Ok(ControlMsg::idle(me, role, loc.tick));
    let clock = ClockSegment::inherited(robots)?;
    let ns = RunNamespace::new(run)?;
    let node = ns.node(&agent_node_name(me))?;
    let mut ports = AgentPorts::new(&node, &ns, me, robots, clock)?;
    serve(&mut ports, me, answer)
}

/// The tick loop of robot `me`: waits for each tick and replies with `answer`'s control, unless
/// the world shows the robot as stopped; ends on the world's stop.
fn serve<P: AgentEnd>(
    ports: &mut P,
    me: RobotId,
    mut answer: impl FnMut(&Localization) -> Result<ControlMsg, AgentProcessError>,
) -> Result<(), AgentProcessError>
where
    AgentProcessError: From<P::Error>,
{
    // Tell a launcher that waits (a robot started mid-run) that the next tick will reach us.
    tell_launcher("ready");
    let mut loc = Localization::default();
    loop {
        match ports.wait_tick(&mut loc, WORLD_SILENCE)? {
            TickWait::Tick(_) => {
                if loc.stopped.get(me as usize).copied().unwrap_or(true) {
                    continue;
                }
                ports.reply(&answer(&loc)?)?;
            }
            TickWait::Stop => {
                // The launcher's wait4 would count its own pages from before our exec.
                if let Some(memory) = MemoryReport::own() {
                    tell_launcher(&memory.line());
                }
                return Ok(());
            }
            TickWait::TimedOut => return Err(AgentProcessError::WorldSilent(WORLD_SILENCE)),
        }
    }
}

/// The argument by which an agent's command line names its robot: `r5` for robot 5, as in
/// `corral-agent r5 RUN`, so that `ps` tells which process is which robot.
pub fn robot_arg(id: RobotId) -> String {
    format!("r{id}")
}

/// The process name (`/proc/PID/comm`, what `top` and `ps -o comm` show) an agent program
/// gives itself: `corral-r5` for robot 5. The kernel keeps 15 bytes of it; this form stays
/// within them for every robot id a scenario may have (`corral-r65534` is 13), where
/// `corral-agent-r5` would be cut short from robot 10 on.
pub fn process_name(id: RobotId) -> String {
    format!("corral-{}", robot_arg(id))
}

/// Sets this process's name (`PR_SET_NAME`; the kernel keeps its first 15 bytes). A name it
/// cannot take (one with a NUL byte) is left unset: the name only helps a person find the
/// process.
fn set_process_name(name: &str) {
    if let Ok(name) = std::ffi::CString::new(name) {
        // SAFETY: PR_SET_NAME reads a NUL-terminated string, which `name` outlives the call as.
        unsafe { libc::prctl(libc::PR_SET_NAME, name.as_ptr() as libc::c_ulong, 0, 0, 0) };
    }
}

/// The `main` of an agent program, `PROGRAM rID RUN < CONFIG.json` (corral's own and the test
/// peers that stand in for one; `rID` is [`robot_arg`] of the configuration's id): reads the
/// configuration, names the process after its robot ([`process_name`]) and runs `body` (e.g.
/// [`run`]); exits with 2 on bad arguments or configuration, 1 if `body` fails.
pub fn agent_main<E: std::fmt::Display>(
    program: &str,
    body: impl FnOnce(&str, AgentConfig) -> Result<(), E>,
) -> std::process::ExitCode {
    use std::io::Read;
    use std::process::ExitCode;
    broker_free_net::iceoryx::quiet_logs();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [robot, run] = args.as_slice() else {
        eprintln!("usage: {program} rID RUN < CONFIG.json");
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
            eprintln!("{program}: configuration on stdin: {e}");
            return ExitCode::from(2);
        }
    };
    let id = config.id;
    if *robot != robot_arg(id) {
        eprintln!(
            "{program}: the command line names robot {robot}, the configuration on stdin robot {}",
            robot_arg(id)
        );
        return ExitCode::from(2);
    }
    set_process_name(&process_name(id));
    match body(run, config) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{program} {id}: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_robots_process_name_fits_the_kernels_15_bytes_for_every_robot_id() {
        assert_eq!(robot_arg(5), "r5");
        assert_eq!(process_name(5), "corral-r5");
        // The largest id a scenario may have (deploy's MAX_ROBOTS is u16::MAX robots).
        let longest = process_name(u32::from(u16::MAX) - 1);
        assert_eq!(longest, "corral-r65534");
        assert!(longest.len() <= 15, "{longest}");
    }
}

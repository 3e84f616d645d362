//! `rogue-vanish RUN < CONFIG.json`: a robot that answers every tick with a control of
//! [`SPEED`] m/s along x until tick [`VANISH_TICK`], where it SIGKILLs itself at the worst
//! moment for the lockstep clock:
//!
//! - by default, once every other robot the tick expects has counted its answer, without
//!   answering: the world and every other robot are asleep on the clock segment's futex words
//!   when it dies;
//! - with `CORRAL_ROGUE_UNCOUNTED` set (see `rogue-uncounted`), after it sent its control and
//!   before it counted it: the world has the answer, but the count never completes.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use broker_free_net::broadcast::ClockSegment;
use broker_free_net::iceoryx::RunNamespace;
use broker_free_net::iceoryx::clock::{AgentPorts, TickWait};
use broker_free_net::iceoryx::namespace::agent_node_name;
use broker_free_net::localization::Localization;
use broker_free_net::message::{ControlMsg, Role};
use corral_agent::config::AgentConfig;
use corral_agent::process::agent_main;

/// Set by `rogue-uncounted`: die between sending the control and counting it.
const UNCOUNTED: &str = "CORRAL_ROGUE_UNCOUNTED";
/// The tick at which the robot dies.
const VANISH_TICK: u64 = 50;
/// The robot's speed along x until it dies (m/s): its answers are told apart from a stopped
/// body's in the trace.
const SPEED: f64 = 0.5;
/// How long it waits for the others to count their answers before it dies anyway.
const PATIENCE: Duration = Duration::from_secs(30);
/// Pause between two looks at the count while it waits for the others.
const LOOK_EVERY: Duration = Duration::from_millis(1);

/// Answers ticks until [`VANISH_TICK`], then dies; returns only an error.
fn answer_then_vanish(run: &str, config: &AgentConfig) -> Result<(), String> {
    let robots = config.team.robots();
    let clock = ClockSegment::inherited(robots).map_err(|e| e.to_string())?;
    let ns = RunNamespace::new(run).map_err(|e| e.to_string())?;
    let node = ns
        .node(&agent_node_name(config.id))
        .map_err(|e| e.to_string())?;
    let me = config.id;
    let role = config.team.role_of(me).unwrap_or(Role::Follower);
    let mut ports = AgentPorts::new(&node, &ns, me, robots, clock).map_err(|e| e.to_string())?;
    let uncounted = std::env::var_os(UNCOUNTED).is_some();
    let mut loc = Localization::default();
    loop {
        let tick = match ports.wait_tick(&mut loc, PATIENCE) {
            Ok(TickWait::Tick(header)) => header.tick,
            Ok(TickWait::Stop) => return Err("the run ended before the robot vanished".into()),
            Ok(TickWait::TimedOut) => return Err("no tick from the world".into()),
            Err(e) => return Err(e.to_string()),
        };
        let control = ControlMsg {
            control: [SPEED, 0.0],
            ..ControlMsg::idle(me, role, tick)
        };
        if tick < VANISH_TICK {
            ports.reply(&control).map_err(|e| e.to_string())?;
            continue;
        }
        if uncounted {
            ports.send_control(&control).map_err(|e| e.to_string())?;
        } else {
            let since = Instant::now();
            loop {
                let (counted, expected) = ports.segment().answers();
                if counted + 1 >= expected || since.elapsed() > PATIENCE {
                    break;
                }
                std::thread::sleep(LOOK_EVERY);
            }
        }
        // SAFETY: signalling this very process.
        unsafe { libc::kill(libc::getpid(), libc::SIGKILL) };
    }
}

fn main() -> ExitCode {
    agent_main("rogue-vanish", |run, config| {
        answer_then_vanish(run, &config)
    })
}

//! `corral-rogue RUN ROBOTS LEADER_SLOTS TARGETS`: a stranger inside run RUN that publishes
//! malformed packets on every robot's `peer/<id>` service until it is killed. `corral stress
//! rogue` starts it beside the robots (as `corral run --extra-program` does for any program).
//! The packets are [`corral::rogue::garbage_for`]'s.

use std::convert::Infallible;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use broker_free_net::iceoryx::RunNamespace;
use broker_free_net::iceoryx::peer::{PacketHeader, PeerSizing};
use broker_free_net::message::RobotId;
use corral::rogue::{Garbage, garbage_for};
use corral_agent::config::{TargetInfo, Team};
use corral_agent::process::peer_sizing;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::{Node, ipc};

/// How long the robots' services may take to appear (agents create them as they start).
const OPEN_PATIENCE: Duration = Duration::from_secs(30);
/// Pause between two attempts to open a service that is not there yet.
const OPEN_RETRY: Duration = Duration::from_millis(5);
/// Pause between bursts, so the flood is continuous without taking a core for itself.
const PACING: Duration = Duration::from_millis(1);
/// Packets per service and burst: what a receiver's buffer holds per publisher, so nothing sent
/// is overwritten before the receiver could look at it.
const BURST: usize = 4;

type PeerPublisher = Publisher<ipc::Service, [u16], PacketHeader>;

/// The run as the launcher describes it on the command line.
struct RunShape {
    run: String,
    team: Team,
}

fn parse_args() -> Result<RunShape, String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [run, robots, leaders, targets] = args.as_slice() else {
        return Err("usage: corral-rogue RUN ROBOTS LEADER_SLOTS TARGETS".into());
    };
    let number = |name: &str, s: &str| {
        s.parse::<usize>()
            .map_err(|_| format!("{name} is not a count: {s:?}"))
    };
    let (robots, leaders, targets) = (
        number("ROBOTS", robots)?,
        number("LEADER_SLOTS", leaders)?,
        number("TARGETS", targets)?,
    );
    let followers = robots
        .checked_sub(leaders + targets)
        .ok_or("ROBOTS is smaller than LEADER_SLOTS + TARGETS")?;
    // Only the counts matter here: the team answers who has which role.
    let target = TargetInfo {
        position: [0.0; 2],
        importance: 1.0,
        formation: None,
        physical: false,
    };
    Ok(RunShape {
        run: run.clone(),
        team: Team {
            targets: vec![target; targets],
            leaders,
            followers,
        },
    })
}

/// Opens robot `id`'s service (retrying while it does not exist yet) and adds a publisher.
fn open_publisher(
    node: &Node<ipc::Service>,
    ns: &RunNamespace,
    id: RobotId,
    sizing: PeerSizing,
    deadline: Instant,
) -> Result<PeerPublisher, String> {
    let name = ns
        .service_name(&["peer", &id.to_string()])
        .map_err(|e| e.to_string())?;
    let service = loop {
        // The settings are checked against the existing service: the flood uses the robots' own.
        let opened = node
            .service_builder(&name)
            .publish_subscribe::<[u16]>()
            .user_header::<PacketHeader>()
            .max_publishers(sizing.max_publishers)
            .max_subscribers(sizing.max_subscribers)
            .max_nodes(sizing.max_publishers + sizing.max_subscribers)
            .enable_safe_overflow(true)
            .open();
        match opened {
            Ok(service) => break service,
            Err(e) if Instant::now() >= deadline => {
                return Err(format!("opening {name} failed: {e:?}"));
            }
            Err(_) => std::thread::sleep(OPEN_RETRY),
        }
    };
    service
        .publisher_builder()
        .initial_max_slice_len(2 * sizing.partition_len + 1)
        .create()
        .map_err(|e| format!("creating a publisher on {name} failed: {e:?}"))
}

fn publish(publisher: &PeerPublisher, packet: &Garbage) -> Result<(), String> {
    let mut sample = publisher
        .loan_slice_uninit(packet.slice.len())
        .map_err(|e| format!("loan: {e:?}"))?;
    *sample.user_header_mut() = packet.header;
    sample
        .write_from_fn(|i| packet.slice[i])
        .send()
        .map(drop)
        .map_err(|e| format!("send: {e:?}"))
}

fn flood(shape: &RunShape) -> Result<Infallible, String> {
    let ns = RunNamespace::new(&shape.run).map_err(|e| e.to_string())?;
    let node = ns.node("corral-rogue").map_err(|e| e.to_string())?;
    let team = &shape.team;
    let sizing = peer_sizing(team);
    let deadline = Instant::now() + OPEN_PATIENCE;
    let mut targets = Vec::with_capacity(team.robots());
    for id in 0..team.robots() as RobotId {
        let publisher = open_publisher(&node, &ns, id, sizing, deadline)?;
        targets.push((publisher, garbage_for(id, team)));
    }
    let mut next = 0usize;
    let mut failures = 0u64;
    loop {
        for (publisher, garbage) in &targets {
            for k in 0..BURST {
                let packet = &garbage[(next + k) % garbage.len()];
                // Receivers come and go; a flood goes on regardless and only says how often
                // iceoryx2 refused a sample.
                if let Err(e) = publish(publisher, packet) {
                    failures += 1;
                    if failures.is_power_of_two() {
                        eprintln!("corral-rogue: {failures} samples failed, the last: {e}");
                    }
                }
            }
        }
        next = next.wrapping_add(BURST);
        std::thread::sleep(PACING);
    }
}

fn main() -> ExitCode {
    broker_free_net::iceoryx::quiet_logs();
    match parse_args().and_then(|shape| flood(&shape)) {
        Err(e) => {
            eprintln!("corral-rogue: {e}");
            ExitCode::FAILURE
        }
        Ok(never) => match never {},
    }
}

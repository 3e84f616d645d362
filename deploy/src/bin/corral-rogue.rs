//! `corral-rogue RUN ROBOTS LEADER_SLOTS TARGETS`: a stranger inside run RUN that publishes
//! malformed packets on every robot's `peer/<id>` service until it is killed. `corral stress
//! rogue` starts it beside the robots (as `corral run --extra-program` does for any program).
//!
//! Every packet breaks exactly one rule a receiver checks (an id out of range, a NaN, an unknown
//! role, a wrong partition, a forged sender, …), and every packet is stamped with the last
//! possible tick, so one that slipped through the structural checks would still be refused as
//! coming from the future and could never reach a robot's controller.

use std::convert::Infallible;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use broker_free_net::iceoryx::RunNamespace;
use broker_free_net::iceoryx::peer::{PacketHeader, PeerSizing};
use broker_free_net::message::{NO_CLUSTER, RobotId};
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

/// A packet as it goes on the wire: the header and the slice behind it.
struct Garbage {
    header: PacketHeader,
    slice: Vec<u16>,
}

/// The malformed packets sent on robot `id`'s service.
fn garbage_for(id: RobotId, team: &Team) -> Vec<Garbage> {
    let robots = team.robots() as RobotId;
    let leaders = team.leaders;
    let targets = team.targets.len();
    let role = |r: RobotId| team.role_of(r).map_or(u8::MAX, |r| r as u8);
    // Well formed but for its tick: what robot `id` would send, stamped at the end of time.
    let mut base = PacketHeader::default();
    base.state.sender = id;
    base.state.role = role(id);
    base.state.cluster = NO_CLUSTER;
    base.state.tick = u64::MAX;
    base.state.position = [1.0, -1.0];
    base.grape.sender = id;
    base.grape.stamp = 0.5;
    base.grape.tick = u64::MAX;
    let state = |edit: &dyn Fn(&mut PacketHeader)| {
        let mut header = base;
        edit(&mut header);
        Garbage {
            header,
            slice: Vec::new(),
        }
    };
    let grape = |edit: &dyn Fn(&mut PacketHeader), slice: Vec<u16>| {
        let mut header = base;
        header.has_grape = 1;
        edit(&mut header);
        Garbage { header, slice }
    };
    let none = vec![u16::MAX; leaders];
    // Someone else, claiming a role that robot does not have, on `id`'s service.
    let other = if id == 0 { 1 } else { 0 };
    let wrong_role = role(other).wrapping_add(1) % 3;
    let mut all = vec![
        state(&|h| h.state.sender = robots + 1000),
        state(&|h| h.state.sender = RobotId::MAX),
        state(&|h| h.state.position[1] = f64::NAN),
        state(&|h| h.state.offset[0] = f64::INFINITY),
        state(&|h| h.state.role = 7),
        state(&|h| h.state.cluster = targets as i32),
        state(&|h| h.state.cluster = i32::MIN),
        state(&|h| {
            h.state.sender = other;
            h.state.role = wrong_role;
        }),
        grape(&|_| {}, vec![u16::MAX; leaders + 1]),
        grape(&|h| h.grape.stamp = f64::NAN, none.clone()),
        grape(&|h| h.grape.sender = other, none.clone()),
        // Liveness ages one short of the partition (the partition itself is complete).
        grape(&|h| h.has_liveness = 1, {
            let mut s = none.clone();
            s.extend(std::iter::repeat_n(0, leaders.saturating_sub(1)));
            s
        }),
        // The only rule this one breaks is its tick.
        state(&|_| {}),
    ];
    if leaders > 0 {
        let beyond = targets.min(u16::MAX as usize - 1) as u16;
        all.push(grape(&|_| {}, vec![beyond; leaders]));
    }
    all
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

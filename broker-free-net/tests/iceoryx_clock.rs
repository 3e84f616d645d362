//! The lockstep clock over iceoryx2: a world and three agent threads run 100 ticks, every answer
//! belongs to its tick, a silent agent is reported late exactly at the deadline, and the stop flag
//! ends the agents.

mod iceoryx_common;

use std::time::{Duration, Instant};

use broker_free_net::broadcast::ClockSegment;
use broker_free_net::iceoryx::clock::{
    AgentPorts, CONTROL_SHARD, TickHeader, TickWait, WorldPorts,
};
use broker_free_net::iceoryx::{IceoryxError, RunNamespace};
use broker_free_net::localization::Localization;
use broker_free_net::message::{ControlMsg, RobotId, Role};
use iceoryx_common::TestRun;

const AGENTS: usize = 3;
const TICKS: u64 = 100;
/// At this tick agent 2 answers for the previous tick instead: a stale reply, so it is late.
const SILENT_TICK: u64 = TICKS;
/// A generous bound for one lockstep tick on a loaded 2-core machine; only a broken wake-up
/// reaches it.
const TICK_DEADLINE: Duration = Duration::from_secs(5);
/// How long the world waits for the silent agent; long enough that agent 2 reads the silent
/// tick before the next one replaces it, even on a loaded machine.
const SHORT_DEADLINE: Duration = Duration::from_millis(200);

/// The world's localization for `tick`: body i at (tick, i); every third body stopped at odd ticks.
fn localization(tick: u64) -> Localization {
    Localization {
        tick,
        positions: (0..AGENTS).map(|i| [tick as f64, i as f64]).collect(),
        stopped: (0..AGENTS).map(|i| tick % 2 == 1 && i % 3 == 0).collect(),
    }
}

fn answer(me: RobotId, tick: u64) -> ControlMsg {
    ControlMsg {
        control: [tick as f64, me as f64],
        ..ControlMsg::idle(me, Role::Follower, tick)
    }
}

/// An agent: answers every tick until the stop flag; returns the ticks it saw.
fn agent(ns: RunNamespace, clock: ClockSegment, me: RobotId) -> Result<Vec<u64>, String> {
    let node = ns.node(&format!("agent-{me}")).map_err(|e| e.to_string())?;
    let mut ports = AgentPorts::new(&node, &ns, me, AGENTS, clock).map_err(|e| e.to_string())?;
    let mut loc = Localization::default();
    let mut seen = Vec::new();
    loop {
        match ports
            .wait_tick(&mut loc, TICK_DEADLINE * 2)
            .map_err(|e| e.to_string())?
        {
            TickWait::Tick(header) => {
                if loc != localization(header.tick) || header.robots as usize != AGENTS {
                    return Err(format!(
                        "agent {me}: wrong localization {loc:?} for {header:?}"
                    ));
                }
                seen.push(header.tick);
                match (me, header.tick) {
                    (2, SILENT_TICK) => ports.reply(&answer(me, SILENT_TICK - 1)),
                    (_, t) => ports.reply(&answer(me, t)),
                }
                .map_err(|e| e.to_string())?;
            }
            TickWait::Stop => return Ok(seen),
            TickWait::TimedOut => return Err(format!("agent {me}: no tick after {seen:?}")),
        }
    }
}

#[test]
fn lockstep_ticks_reach_every_agent_and_back() {
    let run = TestRun::new("clock");
    let ns = &run.ns;
    {
        let start = Instant::now();
        let node = ns.node("world").unwrap();
        let mut world = WorldPorts::new(&node, ns, AGENTS, run.clock(AGENTS)).unwrap();
        let agents: Vec<_> = (0..AGENTS as RobotId)
            .map(|me| {
                let ns = ns.clone();
                let clock = run.clock(AGENTS);
                std::thread::spawn(move || agent(ns, clock, me))
            })
            .collect();
        world
            .wait_for_agents(AGENTS, Duration::from_secs(10), || false)
            .unwrap();
        let startup = start.elapsed();
        assert_eq!(world.connected_agents(), vec![0, 1, 2]);

        let awaited = [true; AGENTS];
        let mut answers = [None; AGENTS];
        let ticking = Instant::now();
        for tick in 0..TICKS {
            world.publish_tick(&localization(tick), 0).unwrap();
            let got = world
                .collect(tick, &awaited, Instant::now() + TICK_DEADLINE, &mut answers)
                .unwrap();
            assert_eq!(
                (got.answered, got.late.as_slice(), got.dropped),
                (AGENTS, &[][..], 0),
                "tick {tick}"
            );
            for (me, a) in answers.iter().enumerate() {
                assert_eq!(*a, Some(answer(me as RobotId, tick)), "tick {tick}");
            }
        }
        let per_tick = ticking.elapsed() / TICKS as u32;
        println!(
            "iceoryx2 clock, {AGENTS} agent threads: startup {startup:?}, {per_tick:?} per lockstep tick"
        );

        // Agent 2 answers the silent tick with a stale reply: it is late at the deadline, and
        // its reply is dropped, by this collect or, if it came after the deadline, by the next
        // (agent 2's later answer travels behind it, so the next collect sees it first).
        let before = Instant::now();
        world.publish_tick(&localization(SILENT_TICK), 0).unwrap();
        let silent = world
            .collect(SILENT_TICK, &awaited, before + SHORT_DEADLINE, &mut answers)
            .unwrap();
        let waited = before.elapsed();
        assert_eq!((silent.answered, silent.late.as_slice()), (2, &[2][..]));
        assert!(answers[2].is_none());
        assert!(
            waited >= SHORT_DEADLINE,
            "returned after {waited:?}, before the deadline"
        );
        let tick = SILENT_TICK + 1;
        world.publish_tick(&localization(tick), 0).unwrap();
        let next = world
            .collect(tick, &awaited, Instant::now() + TICK_DEADLINE, &mut answers)
            .unwrap();
        assert_eq!((next.answered, next.late.as_slice()), (AGENTS, &[][..]));
        assert_eq!(silent.dropped + next.dropped, 1);

        world
            .publish_tick(&localization(tick + 1), TickHeader::FLAG_STOP)
            .unwrap();
        for (me, handle) in agents.into_iter().enumerate() {
            let seen = handle.join().expect("agent thread").expect("agent ran");
            assert_eq!(seen, (0..=tick).collect::<Vec<_>>(), "agent {me}");
        }
    }
    run.finish();
}

#[test]
fn a_world_without_agents_times_out() {
    let run = TestRun::new("noagent");
    let ns = &run.ns;
    {
        let node = ns.node("world").unwrap();
        let mut world = WorldPorts::new(&node, ns, 2, run.clock(2)).unwrap();
        let agent_node = ns.node("agent-1").unwrap();
        let _one = AgentPorts::new(&agent_node, ns, 1, 2, run.clock(2)).unwrap();
        assert!(world.wait_for_agents(1, Duration::ZERO, || false).is_ok());
        let before = Instant::now();
        let err = world
            .wait_for_agents(2, SHORT_DEADLINE, || false)
            .unwrap_err();
        assert!(before.elapsed() >= SHORT_DEADLINE);
        assert!(err.to_string().contains("connected: [1]"), "{err}");
        // A localization that does not cover the run is refused, not sent.
        assert!(world.publish_tick(&localization(0), 0).is_err());
    }
    run.finish();
}

#[test]
fn a_world_waiting_for_agents_gives_up_when_told_to() {
    // The world's SIGTERM may arrive between two waits, where it interrupts nothing: the wait
    // must still end soon after, not at its 30 s connect timeout.
    let run = TestRun::new("giveup");
    let ns = &run.ns;
    {
        let node = ns.node("world").unwrap();
        let mut world = WorldPorts::new(&node, ns, 2, run.clock(2)).unwrap();
        let stop = std::sync::atomic::AtomicBool::new(false);
        let before = Instant::now();
        let err = std::thread::scope(|s| {
            s.spawn(|| {
                std::thread::sleep(Duration::from_millis(100));
                stop.store(true, std::sync::atomic::Ordering::SeqCst);
            });
            world
                .wait_for_agents(2, Duration::from_secs(30), || {
                    stop.load(std::sync::atomic::Ordering::SeqCst)
                })
                .unwrap_err()
        });
        assert!(matches!(err, IceoryxError::Interrupted { .. }), "{err}");
        assert!(
            before.elapsed() < Duration::from_secs(5),
            "{:?}",
            before.elapsed()
        );
    }
    run.finish();
}

#[test]
fn replies_are_filtered_by_tick_and_sender() {
    let run = TestRun::new("filter");
    let ns = &run.ns;
    {
        let node = ns.node("world").unwrap();
        let mut world = WorldPorts::new(&node, ns, 2, run.clock(2)).unwrap();
        let agent_node = ns.node("agent-1").unwrap();
        let agent = AgentPorts::new(&agent_node, ns, 1, 2, run.clock(2)).unwrap();

        // Lockstep: wrong tick, foreign sender and a repeat are dropped; the deadline has passed
        // already, so collect only drains.
        for msg in [answer(1, 6), answer(9, 7), answer(1, 7), answer(1, 7)] {
            agent.reply(&msg).unwrap();
        }
        let mut answers = [None; 2];
        let got = world
            .collect(7, &[true, true], Instant::now(), &mut answers)
            .unwrap();
        assert_eq!(
            got,
            broker_free_net::iceoryx::clock::Collected {
                answered: 1,
                late: vec![0],
                dropped: 3
            }
        );
        assert_eq!(answers, [None, Some(answer(1, 7))]);

        // A robot that is not awaited does not hold the tick up: collect returns as soon as
        // every awaited robot answered, long before its deadline.
        agent.reply(&answer(1, 8)).unwrap();
        let before = Instant::now();
        let deadline = before + Duration::from_secs(5);
        let got = world
            .collect(8, &[false, true], deadline, &mut answers)
            .unwrap();
        assert_eq!((got.answered, got.late.as_slice()), (1, &[][..]));
        assert!(Instant::now() < deadline);

        // Realtime: the newest answer per robot is kept, older ones and foreign senders dropped.
        for msg in [answer(1, 5), answer(1, 3), answer(2, 5), answer(0, 4)] {
            agent.reply(&msg).unwrap();
        }
        let mut latest = [None; 2];
        let drained = world.collect_available(&mut latest).unwrap();
        assert_eq!((drained.stored, drained.dropped), (2, 2));
        assert_eq!(latest, [Some(answer(0, 4)), Some(answer(1, 5))]);
        agent.reply(&answer(1, 6)).unwrap();
        assert_eq!(world.collect_available(&mut latest).unwrap().stored, 1);
        assert_eq!(latest[1], Some(answer(1, 6)));
    }
    run.finish();
}

#[test]
fn replies_travel_through_their_senders_shard_only() {
    // 70 robots: shards 0..32, 32..64 and 64..70; one agent in each.
    let robots = 2 * CONTROL_SHARD + 6;
    let members: [RobotId; 3] = [5, 40, 69];
    let run = TestRun::new("shards");
    let ns = &run.ns;
    {
        let node = ns.node("world").unwrap();
        let mut world = WorldPorts::new(&node, ns, robots, run.clock(robots)).unwrap();
        let nodes: Vec<_> = members
            .iter()
            .map(|me| ns.node(&format!("agent-{me}")).unwrap())
            .collect();
        let agents: Vec<AgentPorts> = members
            .iter()
            .zip(&nodes)
            .map(|(&me, node)| AgentPorts::new(node, ns, me, robots, run.clock(robots)).unwrap())
            .collect();
        world
            .wait_for_agents(members.len(), Duration::from_secs(5), || false)
            .unwrap();
        assert_eq!(world.connected_agents(), members);

        let mut awaited = vec![false; robots];
        for &me in &members {
            awaited[me as usize] = true;
        }
        // Agent 40 also answers, first, for robot 69, who is in a shard drained after its own:
        // refused, and robot 69's own answer is the one kept.
        let forged = ControlMsg {
            control: [-1.0, -1.0],
            ..answer(69, 3)
        };
        agents[1].reply(&forged).unwrap();
        for (agent, &me) in agents.iter().zip(&members) {
            agent.reply(&answer(me, 3)).unwrap();
        }
        let mut answers = vec![None; robots];
        let deadline = Instant::now() + TICK_DEADLINE;
        let got = world.collect(3, &awaited, deadline, &mut answers).unwrap();
        assert_eq!((got.answered, got.dropped), (3, 1));
        assert!(got.late.is_empty());
        for &me in &members {
            assert_eq!(answers[me as usize], Some(answer(me, 3)));
        }
    }
    run.finish();
}

/// Two robots at the origin, both moving, at `tick`.
fn two_moving(tick: u64) -> Localization {
    Localization {
        tick,
        positions: vec![[0.0; 2]; 2],
        stopped: vec![false; 2],
    }
}

/// Blocks until thread `tid` of this process sleeps in a futex wait (the world waiting on the
/// clock segment), at most 10 s: the next step then happens while it sleeps, not before.
fn until_asleep_in_futex(tid: libc::pid_t) {
    let path = format!("/proc/self/task/{tid}/wchan");
    let since = Instant::now();
    while since.elapsed() < Duration::from_secs(10) {
        let wchan = std::fs::read_to_string(&path).unwrap_or_default();
        if wchan.contains("futex") {
            return;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    panic!("thread {tid} never slept in a futex wait");
}

#[test]
fn an_answer_sent_but_never_counted_is_found_at_the_deadline() {
    // Robot 1 sends its control and dies before counting it: the count never completes, so the
    // world sleeps until the deadline, and then finds robot 1's answer with robot 0's.
    let run = TestRun::new("uncounted");
    let ns = &run.ns;
    {
        let node = ns.node("world").unwrap();
        let mut world = WorldPorts::new(&node, ns, 2, run.clock(2)).unwrap();
        let nodes = [ns.node("agent-0").unwrap(), ns.node("agent-1").unwrap()];
        let zero = AgentPorts::new(&nodes[0], ns, 0, 2, run.clock(2)).unwrap();
        let one = AgentPorts::new(&nodes[1], ns, 1, 2, run.clock(2)).unwrap();
        world.publish_tick(&two_moving(4), 0).unwrap();
        zero.reply(&answer(0, 4)).unwrap();
        one.send_control(&answer(1, 4)).unwrap();
        let before = Instant::now();
        let mut answers = [None; 2];
        let got = world
            .collect(4, &[true, true], before + SHORT_DEADLINE, &mut answers)
            .unwrap();
        assert!(before.elapsed() >= SHORT_DEADLINE, "{:?}", before.elapsed());
        assert_eq!((got.answered, got.late.as_slice()), (2, &[][..]));
        assert_eq!(answers, [Some(answer(0, 4)), Some(answer(1, 4))]);
    }
    run.finish();
}

#[test]
fn a_count_complete_before_the_answers_wakes_the_world_again_for_each_later_answer() {
    // An answer to an older tick counted after the world's reset completes the count while robot
    // 1's control is still missing: the world wakes, finds robot 0's alone and sleeps again, and
    // robot 1's answer, which pushes the count past the robots expected, must wake it again.
    let run = TestRun::new("overcount");
    let ns = &run.ns;
    {
        let node = ns.node("world").unwrap();
        let mut world = WorldPorts::new(&node, ns, 2, run.clock(2)).unwrap();
        let zero_node = ns.node("agent-0").unwrap();
        let zero = AgentPorts::new(&zero_node, ns, 0, 2, run.clock(2)).unwrap();
        world.publish_tick(&two_moving(9), 0).unwrap();
        zero.count_answer().unwrap();
        zero.reply(&answer(0, 9)).unwrap();
        // SAFETY: gettid has no preconditions.
        let world_thread = unsafe { libc::gettid() };
        let (ns_one, clock_one) = (ns.clone(), run.clock(2));
        let (ready, made) = std::sync::mpsc::channel();
        let late = std::thread::spawn(move || {
            let node = ns_one.node("agent-1").unwrap();
            let one = AgentPorts::new(&node, &ns_one, 1, 2, clock_one).unwrap();
            // As in a run (the world waits for every agent's ports before its first tick): robot
            // 1's publisher exists before the world collects.
            ready.send(()).unwrap();
            until_asleep_in_futex(world_thread);
            one.reply(&answer(1, 9)).unwrap();
        });
        made.recv().expect("robot 1's ports are made");
        let before = Instant::now();
        let deadline = before + TICK_DEADLINE;
        let mut answers = [None; 2];
        let got = world
            .collect(9, &[true, true], deadline, &mut answers)
            .unwrap();
        late.join().expect("robot 1's thread");
        assert_eq!((got.answered, got.late.as_slice()), (2, &[][..]));
        assert!(
            Instant::now() < deadline,
            "the world slept until the deadline"
        );
    }
    run.finish();
}

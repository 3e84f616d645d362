//! Parameters that are each in range but together cannot work: a heartbeat timeout that news of
//! a live leader cannot beat across the leaders' graph, and robots that start inside each other.

use std::collections::VecDeque;

use broker_free_net::graph::{CompiledSchedule, Graph};
use broker_free_net::link::{Jitter, LinkParams};
use broker_free_net::net_config::{NetConfig, TargetLinks};

use super::Scenario;
use super::placement::Layout;
use crate::input_error::InputError;

/// Up to this many leaders the graph's diameter is found exactly (a search from every leader);
/// beyond, one search from leader 0 gives its eccentricity, a lower bound of the diameter.
const EXACT_DIAMETER_UP_TO: usize = 2_000;

/// A normal jitter counts at this many standard deviations as the largest extra delay.
const NORMAL_JITTER_SIGMAS: f64 = 3.0;

fn invalid(file: &str, field: impl Into<String>, message: impl Into<String>) -> InputError {
    InputError::Invalid {
        file: file.into(),
        field: field.into(),
        message: message.into(),
    }
}

/// How many hops separate the farthest two leaders of `graph`, if it is connected and its edges
/// do not depend on positions (a disk graph's do); see [`EXACT_DIAMETER_UP_TO`].
fn hops_across(graph: &Graph) -> Option<usize> {
    let n = graph.node_count();
    if n < 2 {
        return Some(0);
    }
    if graph.is_complete() {
        return Some(1);
    }
    let lists: Vec<Vec<usize>> = (0..n)
        .map(|i| graph.neighbours_static(i))
        .collect::<Option<_>>()?;
    let sources = if n <= EXACT_DIAMETER_UP_TO { n } else { 1 };
    let mut widest = 0;
    for source in 0..sources {
        let mut hops = vec![usize::MAX; n];
        hops[source] = 0;
        let mut queue = VecDeque::from([source]);
        while let Some(i) = queue.pop_front() {
            for &j in &lists[i] {
                if hops[j] == usize::MAX {
                    hops[j] = hops[i] + 1;
                    queue.push_back(j);
                }
            }
        }
        widest = widest.max(*hops.iter().max()?);
        if widest == usize::MAX {
            return None;
        }
    }
    Some(widest)
}

/// The longest delay of a link with values `params`, in ticks of `dt`: the delay plus the
/// largest jitter, at least one tick.
fn longest_delay_ticks(params: &LinkParams, dt: f64) -> f64 {
    let jitter = match params.jitter {
        Jitter::None {} => 0.0,
        Jitter::Uniform { half_width_s } => half_width_s,
        Jitter::Normal { std_s } => NORMAL_JITTER_SIGMAS * std_s,
    };
    ((params.delay_s + jitter) / dt).round().max(1.0)
}

/// How fast news of a leader travels, in ticks (Remark 7): the slowest leader link's delay d
/// (jitter included, at least a tick), a gossip round every g = T / 10 and the heartbeat
/// timeout T. The links are those GRAPE's messages travel on: a leader notes a peer alive on
/// its GRAPE messages, and the gossip rides on them.
#[derive(Clone, Copy, Debug)]
pub(crate) struct NewsTiming {
    /// d: the largest delay of a link between two leaders (ticks).
    pub delay: f64,
    /// g: the gossip period (ticks).
    pub gossip: f64,
    /// T: the heartbeat timeout (ticks).
    pub timeout: f64,
}

impl NewsTiming {
    /// d + (D − 1)(d + g): how old news of a leader D hops away may be when it arrives (ticks).
    pub(crate) fn age(&self, hops: usize) -> f64 {
        self.delay + hops.saturating_sub(1) as f64 * (self.delay + self.gossip)
    }
}

impl Scenario {
    /// The link delay, gossip period and heartbeat timeout of this scenario, in ticks. The
    /// delay is that of the links between leaders that carry GRAPE's messages
    /// ([`Scenario::leader_links`]): with `[net.link.grape]` GRAPE's own links, whose delays
    /// may differ from the states'.
    pub(crate) fn news_timing(&self) -> NewsTiming {
        let dt = self.world.dt;
        let timeout = (self.agent.heartbeat_timeout_s / dt).ceil();
        NewsTiming {
            delay: self.longest_leader_delay(),
            gossip: (timeout / 10.0).floor().max(1.0),
            timeout,
        }
    }

    /// The longest delay (ticks) of any link between two leaders (joining ones included) for
    /// GRAPE's messages, overrides applied ([`Scenario::leader_links`]).
    fn longest_leader_delay(&self) -> f64 {
        (self.leader_links().iter())
            .map(|params| longest_delay_ticks(params, self.world.dt))
            .fold(1.0, f64::max)
    }

    /// The parameters of the links between leaders (joining ones included) that carry GRAPE's
    /// messages, and with them the heartbeats and the gossip, where they can differ: the state
    /// links (`[[net.link.overrides]]` applied), or with `[net.link.grape]` GRAPE's own links
    /// (its fields and `[[net.link.grape.overrides]]` applied on top). Two leaders that no
    /// override names have links alike, so the links among the leaders the overrides name and
    /// two they do not stand for all.
    pub(crate) fn leader_links(&self) -> Vec<LinkParams> {
        let link = &self.net.link;
        let first = self.targets.len() as u32;
        let leaders = first..first + self.leaders_over_the_run() as u32;
        let named: Vec<u32> = (link.named_robots().into_iter())
            .filter(|id| leaders.contains(id))
            .collect();
        let unnamed = leaders.clone().filter(|id| !named.contains(id)).take(2);
        let ids: Vec<u32> = named.iter().copied().chain(unnamed).collect();
        let pairs = ids
            .iter()
            .flat_map(|&a| ids.iter().filter(move |&&b| b != a).map(move |&b| (a, b)));
        let kind = link.grape_kind();
        pairs.map(|(a, b)| link.resolve_for(kind, a, b)).collect()
    }

    /// The leaders' graphs over the run (joining leaders included), if they compile.
    fn leader_schedule(&self) -> Option<CompiledSchedule> {
        let leaders = self.leaders_over_the_run();
        self.net.topology().compile(leaders, self.world.dt).ok()
    }
}

/// The diameter (hops) of the last graph of `net`'s schedule over `leaders` leaders with ticks
/// of `dt` s, if it is known (see [`hops_across`]); `net` with its flapping written out.
pub(crate) fn final_leader_hops(net: &NetConfig, leaders: usize, dt: f64) -> Option<usize> {
    hops_across(&final_leader_graph(net, leaders, dt)?)
}

/// The leaders' graph `net` has in force at the end of a run, among `leaders` leaders with
/// ticks of `dt`, if it compiles.
pub(crate) fn final_leader_graph(net: &NetConfig, leaders: usize, dt: f64) -> Option<Graph> {
    net.topology()
        .compile(leaders, dt)
        .ok()?
        .graphs()
        .last()
        .cloned()
}

/// The connected components of the nodes `alive` (indices into `graph`) in the graph they span
/// alone, each in increasing order, by their smallest node.
pub(crate) fn components_among(graph: &Graph, alive: &[usize]) -> Vec<Vec<usize>> {
    let mut seen = vec![false; graph.node_count()];
    let live = |i: usize| alive.contains(&i) && i < graph.node_count();
    let mut parts = Vec::new();
    let mut starts: Vec<usize> = alive.iter().copied().filter(|&i| live(i)).collect();
    starts.sort_unstable();
    for start in starts {
        if seen[start] {
            continue;
        }
        seen[start] = true;
        let (mut part, mut stack) = (Vec::new(), vec![start]);
        while let Some(i) = stack.pop() {
            part.push(i);
            for j in graph.neighbours_static(i).unwrap_or_default() {
                if live(j) && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        part.sort_unstable();
        parts.push(part);
    }
    parts
}

impl Scenario {
    /// A leader takes another for gone after `agent.heartbeat_timeout_s` without news of it
    /// (Remark 7). News comes directly from a neighbour, a link delay d after it was sent, or
    /// gossiped, every tenth of the timeout (g), one hop at a time: from a leader D hops away it
    /// is up to d + (D − 1)(d + g) old. If that is more than the timeout, live leaders far
    /// apart take each other for gone and edit each other out of the partition: refused, for
    /// every graph of the schedule whose diameter D is known (not a disk graph, connected on
    /// its own), unless the run is no longer than the timeout (then nobody can time out). The
    /// delay d is that of the slowest link between two leaders for GRAPE's messages, which carry
    /// the heartbeats and the gossip: with `[net.link.grape]`, GRAPE's own links, not the
    /// states'. Loss and congestion are not counted: they delay news further, by chance.
    pub(super) fn check_heartbeat(&self, file: &str) -> Result<(), InputError> {
        let dt = self.world.dt;
        let news = self.news_timing();
        let (timeout, delay, gossip) = (news.timeout, news.delay, news.gossip);
        if self.duration_ticks() <= timeout {
            return Ok(());
        }
        let Some(schedule) = self.leader_schedule() else {
            // check_leader_graph has reported it.
            return Ok(());
        };
        for (i, graph) in schedule.graphs().enumerate() {
            let Some(hops) = hops_across(graph) else {
                continue;
            };
            let age = news.age(hops);
            if hops > 0 && age > timeout {
                let place = match i {
                    0 => "net.graph".to_string(),
                    i => format!("net.schedule[{}].graph", i - 1),
                };
                // The gossip period grows with the timeout T: T is enough once
                // d D + (D - 1) T / 10 <= T, i.e. T >= d D / (1 - (D - 1) / 10).
                let room = 1.0 - hops.saturating_sub(1) as f64 / 10.0;
                let expected = if room > 0.0 {
                    format!(
                        "expected a timeout of at least {:.2} s (or a run no longer than the timeout)",
                        delay * hops as f64 / room * dt
                    )
                } else {
                    "no timeout is enough over more than 10 hops (each may wait a tenth of it): \
                     expected a graph of smaller diameter, or a run no longer than the timeout"
                        .to_string()
                };
                return Err(invalid(
                    file,
                    "agent.heartbeat_timeout_s",
                    format!(
                        "news that a leader is alive takes up to d + (D - 1)(d + g) = {:.2} s to \
                         cross {place} (diameter D = {hops} hops, link delay d = {:.2} s, \
                         gossip every g = {:.2} s, a tenth of the timeout), more than the \
                         timeout of {} s, so live leaders would take each other for gone: \
                         {expected}",
                        age * dt,
                        delay * dt,
                        gossip * dt,
                        self.agent.heartbeat_timeout_s
                    ),
                ));
            }
        }
        Ok(())
    }

    /// With `agent.target_relay`, a leader that does not hear its target is pinned to the
    /// estimate its neighbours relay, which ages from the target's own send tick: it reaches a
    /// leader D hops from one that hears the target d_t + D·d after the target sent it (d_t the
    /// slowest target link's delay, d the slowest leader link's, jitter included; a delivered
    /// state is relayed at the tick it arrives). If that is more than the heartbeat timeout, the
    /// estimate ages out before it arrives and the leader is never pinned: refused, for every
    /// graph of the schedule whose diameter D (an upper bound of the hops from the leader that
    /// hears the target) is known, unless the run is no longer than the timeout. With
    /// `net.target_links = "all"`, D = 0. Loss is not counted: it ages estimates further, by
    /// chance.
    pub(super) fn check_target_relay(&self, file: &str) -> Result<(), InputError> {
        let dt = self.world.dt;
        let timeout = (self.agent.heartbeat_timeout_s / dt).ceil();
        if !self.agent.target_relay || self.duration_ticks() <= timeout {
            return Ok(());
        }
        let Some(schedule) = self.leader_schedule() else {
            return Ok(());
        };
        let p = self.targets.len() as u32;
        let leaders: Vec<u32> = (p..p + self.leaders_over_the_run() as u32).collect();
        let slowest = |from: &[u32], to: &[u32]| {
            let link = &self.net.link;
            (from.iter().flat_map(|&a| to.iter().map(move |&b| (a, b))))
                .filter(|(a, b)| a != b)
                .map(|(a, b)| longest_delay_ticks(&link.resolve(a, b), dt))
                .fold(1.0, f64::max)
        };
        let targets: Vec<u32> = (0..p).collect();
        let (from_target, between_leaders) =
            (slowest(&targets, &leaders), slowest(&leaders, &leaders));
        for (i, graph) in schedule.graphs().enumerate() {
            let hops = match self.net.target_links {
                TargetLinks::All => Some(0),
                TargetLinks::One => hops_across(graph),
            };
            let Some(hops) = hops else { continue };
            let age = from_target + hops as f64 * between_leaders;
            if age > timeout {
                let place = match i {
                    0 => "net.graph".to_string(),
                    i => format!("net.schedule[{}].graph", i - 1),
                };
                return Err(invalid(
                    file,
                    "agent.heartbeat_timeout_s",
                    format!(
                        "a relayed target estimate reaches a leader up to d_t + D·d = {:.2} s \
                         after the target sent it (target link delay d_t = {:.2} s, D = {hops} \
                         hops of {place}, leader link delay d = {:.2} s), more than the timeout \
                         of {} s it counts for, so leaders far from the target would never be \
                         pinned to it: expected a timeout of at least {:.2} s, or \
                         agent.target_relay = false",
                        age * dt,
                        from_target * dt,
                        between_leaders * dt,
                        self.agent.heartbeat_timeout_s,
                        age * dt
                    ),
                ));
            }
        }
        Ok(())
    }

    /// No two robots with a body start within a robot diameter of each other: the drawn
    /// positions keep clear of each other ([`Scenario::layout`]), so this refuses listed
    /// positions that overlap, or a draw that found no free place.
    pub(super) fn check_spacing(
        &self,
        file: &str,
        seed: u64,
        layout: &Layout,
    ) -> Result<(), InputError> {
        let diameter = 2.0 * self.world.robot_radius;
        let p = self.targets.len();
        let leaders = layout.leaders.len();
        let joins = self.joins.len();
        // Every body with its robot id and the field it comes from.
        let label = |id: usize| -> String {
            let slot = id - p;
            match id {
                _ if id < p => format!("targets[{id}].position"),
                _ if slot < self.leaders.len() => format!("leaders[{slot}].position"),
                _ if slot < leaders => "spawn (leaders), with run.start_jitter".into(),
                _ if slot < leaders + joins => format!("joins[{}].position", slot - leaders),
                _ if slot - leaders - joins < self.followers.len() => {
                    format!("followers[{}].position", slot - leaders - joins)
                }
                _ => "spawn (followers)".into(),
            }
        };
        let bodies: Vec<(usize, [f64; 2])> = (self.targets.iter().enumerate())
            .filter(|(_, t)| t.physical)
            .map(|(k, t)| (k, t.position))
            .chain(layout.leaders.iter().enumerate().map(|(s, &q)| (p + s, q)))
            .chain((self.joins.iter().enumerate()).map(|(j, e)| (p + leaders + j, e.position)))
            .chain(
                (layout.followers.iter().enumerate()).map(|(f, &q)| (p + leaders + joins + f, q)),
            )
            .collect();
        let mut order: Vec<usize> = (0..bodies.len()).collect();
        order.sort_by(|&a, &b| bodies[a].1[0].total_cmp(&bodies[b].1[0]));
        // A sweep along x: only bodies within a diameter in x can clash.
        for (k, &a) in order.iter().enumerate() {
            for &b in &order[k + 1..] {
                let (pa, pb) = (bodies[a].1, bodies[b].1);
                if pb[0] - pa[0] >= diameter {
                    break;
                }
                let d = (pa[0] - pb[0]).hypot(pa[1] - pb[1]);
                if d < diameter {
                    let (first, second) =
                        (bodies[a].0.min(bodies[b].0), bodies[a].0.max(bodies[b].0));
                    return Err(invalid(
                        file,
                        label(second),
                        format!(
                            "robots {first} ({}) and {second} start {d:.3} m apart, closer than a \
                             robot diameter (2 × world.robot_radius = {diameter} m; placed with \
                             seed {seed}): expected starts at least a diameter apart",
                            label(first)
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use broker_free_net::graph::GraphSpec;

    #[test]
    fn hops_across_known_graphs() {
        let hops = |spec: GraphSpec, n| hops_across(&spec.compile(n).unwrap());
        assert_eq!(hops(GraphSpec::Complete {}, 10), Some(1));
        assert_eq!(hops(GraphSpec::Ring {}, 10), Some(5));
        assert_eq!(hops(GraphSpec::Harary { k: 1 }, 10), Some(9), "a line");
        assert_eq!(hops(GraphSpec::Disk { radius: 1.0 }, 10), None);
        let split = GraphSpec::Edges {
            edges: vec![[0, 1], [2, 3]],
        };
        assert_eq!(hops(split, 4), None, "not connected on its own");
        assert_eq!(hops(GraphSpec::Complete {}, 1), Some(0));
    }

    #[test]
    fn the_dead_cut_a_line_into_the_parts_the_living_span() {
        let line = GraphSpec::Edges {
            edges: vec![[0, 1], [1, 2], [2, 3], [3, 4]],
        }
        .compile(5)
        .unwrap();
        assert_eq!(
            components_among(&line, &[4, 0, 2, 3]),
            [vec![0], vec![2, 3, 4]]
        );
        assert_eq!(components_among(&line, &[0, 1, 2]), [vec![0, 1, 2]]);
        assert!(components_among(&line, &[]).is_empty());
    }
}

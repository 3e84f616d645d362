//! The observer: measures, from outside the team, what the paper promises.
//!
//! Per tick it takes the bodies' positions and every robot's [`ControlMsg`] and keeps whether the
//! leaders agree on one partition, the team's actual errors from the camera ([`TeamErrors`]:
//! ‖ξ_L‖ of eq. 15, the slot error, ‖ς_F‖ of eq. 23), the control effort ([`Effort`]) and safety
//! (closest pair, collisions, obstacle penetrations).

use std::collections::{BTreeMap, HashSet};

use broker_free_net::geometry::Obstacle;
use broker_free_net::graph::GraphError;
use broker_free_net::localization::{Localization, SpatialGrid};
use broker_free_net::message::{ControlMsg, NO_CLUSTER, Role};
use broker_free_net::partition::Partitions;
use serde::{Deserialize, Serialize};

use crate::config::WorldConfig;
use crate::effort::{Effort, EffortMeter};
use crate::events::Event;
use crate::hull::{convex_hull, inside_convex_hull};
use crate::team_error::{TeamErrorMeter, TeamErrorSpec, TeamErrors};

/// What the observer measured at one tick.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ErrorSample {
    /// Simulated time (s).
    pub t: f64,
    /// The team's errors from the camera.
    #[serde(flatten)]
    pub errors: TeamErrors,
    /// The control effort of the leaders and the active followers.
    pub effort: Effort,
}

/// Safety over a whole run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Safety {
    /// Smallest centre distance between two robots seen at any tick (m); robots further apart
    /// than the observer's search radius are not compared, so this is at most that radius.
    pub min_robot_distance: f64,
    /// Times two robots came closer than a robot diameter (each contact counted once).
    pub collisions: u64,
    /// Times a robot's body entered an obstacle (each entry counted once).
    pub obstacle_penetrations: u64,
}

/// Where a follower ended relative to its cluster's leaders.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FollowerOutcome {
    /// The follower's id.
    pub robot: u32,
    /// The cluster it chose, if any.
    pub cluster: Option<u32>,
    /// Whether it lies in the convex hull of that cluster's live leaders.
    pub inside_hull: bool,
}

/// A partition the leaders agreed on: its key (σ, τ bits), the first tick they did, and every
/// body's position then.
struct AgreedOn {
    key: (u32, u64),
    tick: u64,
    positions: Vec<[f64; 2]>,
}

/// The observer's state.
pub struct Observer {
    dt: f64,
    team_errors: TeamErrorMeter,
    effort: EffortMeter,
    robot_radius: f64,
    search_radius: f64,
    obstacles: Vec<Obstacle>,
    solid: Vec<bool>,
    samples: Vec<ErrorSample>,
    min_distance: f64,
    contacts: HashSet<(u32, u32)>,
    collisions: u64,
    inside_obstacle: HashSet<(u32, u32)>,
    penetrations: u64,
    agreement: Option<(u32, u64)>,
    /// The place in the schedule of the leaders' graph in force.
    graph: usize,
    /// The run's `[[net.partitions]]`, and the index of the one in force.
    partitions: Partitions,
    split: Option<usize>,
    agreed_since: Option<u64>,
    first_agreed: Option<u64>,
    /// Each partition the leaders agreed on, with the first tick they did and where every
    /// body was then (where the leaders stood when they last decided, Algorithm 1 using each
    /// one's own distance d_ik at its decision).
    agreed_on: Vec<AgreedOn>,
    grid: SpatialGrid,
}

impl Observer {
    /// An observer of the bodies `roles` in `world` among `obstacles`, sampling every dt, that
    /// measures the team's errors as `spec` says; only bodies marked in `solid` count for
    /// safety.
    pub fn new(
        world: &WorldConfig,
        (roles, solid): (&[Role], Vec<bool>),
        obstacles: Vec<Obstacle>,
        spec: &TeamErrorSpec,
    ) -> Result<Observer, GraphError> {
        let count = |role| roles.iter().filter(|&&r| r == role).count();
        let (dt, robot_radius) = (world.dt, world.robot_radius);
        let search_radius = (8.0 * robot_radius).max(1.0);
        Ok(Observer {
            dt,
            team_errors: TeamErrorMeter::new(spec, count(Role::Target), count(Role::Leader), dt)?,
            effort: EffortMeter::new(roles.len(), dt, world.actuator_limit),
            robot_radius,
            search_radius,
            obstacles,
            solid,
            samples: Vec::new(),
            min_distance: search_radius,
            contacts: HashSet::new(),
            collisions: 0,
            inside_obstacle: HashSet::new(),
            penetrations: 0,
            agreement: None,
            graph: 0,
            partitions: Partitions::compile(&spec.partitions, roles.len(), dt)?,
            split: None,
            agreed_since: None,
            first_agreed: None,
            agreed_on: Vec::new(),
            grid: SpatialGrid::default(),
        })
    }

    /// Records one tick: `controls[id]` is robot `id`'s answer, `None` if it gave none.
    pub fn record(
        &mut self,
        loc: &Localization,
        roles: &[Role],
        controls: &[Option<ControlMsg>],
        events: &mut Vec<Event>,
    ) {
        let t = loc.tick as f64 * self.dt;
        let (graph, spec) = self.team_errors.graph_at(loc.tick);
        if graph != self.graph {
            self.graph = graph;
            let spec = serde_json::to_string(spec).unwrap_or_default();
            events.push(Event::new(t, "switch", None).with_detail(format!(
                "the leaders' graph is now {spec} (net.schedule[{}])",
                graph - 1
            )));
        }
        self.track_split(loc.tick, t, events);
        self.track_agreement(loc, roles, controls, t, events);
        let agreed = self.agreement.is_some();
        self.samples.push(ErrorSample {
            t,
            errors: self.team_errors.measure(loc, roles, controls, agreed),
            effort: self.effort.measure(roles, &loc.stopped, controls),
        });
        self.track_safety(loc);
    }

    /// A `heal` event when the partition in force ends and a `split` event when one starts
    /// (both at one tick when one follows another at once).
    fn track_split(&mut self, tick: u64, t: f64, events: &mut Vec<Event>) {
        let split = self.partitions.active_at(tick);
        if split == self.split {
            return;
        }
        if let Some(i) = self.split {
            events.push(
                Event::new(t, "heal", None)
                    .with_detail(format!("net.partitions[{i}] ends: every link is back")),
            );
        }
        if let Some(i) = split {
            events.push(Event::new(t, "split", None).with_detail(format!(
                "net.partitions[{i}]: no link between the groups {:?}; robots in none are cut off",
                self.partitions.groups(i)
            )));
        }
        self.split = split;
    }

    fn track_agreement(
        &mut self,
        loc: &Localization,
        roles: &[Role],
        controls: &[Option<ControlMsg>],
        t: f64,
        events: &mut Vec<Event>,
    ) {
        let mut leaders = (0..roles.len()).filter(|&i| roles[i] == Role::Leader && !loc.stopped[i]);
        let key = |c: &ControlMsg| (c.evolution, c.stamp.to_bits());
        let first = leaders.next().and_then(|i| controls[i].as_ref().map(key));
        let agreed = first.filter(|f| leaders.all(|i| controls[i].as_ref().map(key) == Some(*f)));
        if agreed != self.agreement {
            self.agreement = agreed;
            self.agreed_since = agreed.map(|_| loc.tick);
            self.first_agreed = self.first_agreed.or(self.agreed_since);
            if let Some(key) = agreed.filter(|k| self.agreed_on.iter().all(|a| a.key != *k)) {
                self.agreed_on.push(AgreedOn {
                    key,
                    tick: loc.tick,
                    positions: loc.positions.clone(),
                });
            }
            if let Some((evolution, _)) = agreed {
                events.push(Event::new(t, "clustered", None).with_detail(format!(
                    "all leaders agree on the partition of evolution {evolution}"
                )));
            }
        }
    }

    fn track_safety(&mut self, loc: &Localization) {
        let pos = &loc.positions;
        self.grid.rebuild(pos, self.search_radius);
        let diameter = 2.0 * self.robot_radius;
        let mut now_touching = HashSet::new();
        // A body that has not joined yet is nowhere (NaN): it takes no part (the grid leaves
        // non-finite positions out of every query already).
        let solid = &self.solid;
        let present = |(i, p): &(usize, &[f64; 2])| solid[*i] && p.iter().all(|v| v.is_finite());
        for (i, p) in pos.iter().enumerate().filter(present) {
            let i = i as u32;
            self.grid.for_each_within(pos, *p, self.search_radius, |j| {
                if j <= i || !solid[j as usize] {
                    return;
                }
                let q = pos[j as usize];
                let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
                self.min_distance = self.min_distance.min(d);
                if d < diameter {
                    now_touching.insert((i, j));
                }
            });
        }
        self.collisions += now_touching.difference(&self.contacts).count() as u64;
        self.contacts = now_touching;
        let mut now_inside = HashSet::new();
        for (i, p) in pos.iter().enumerate().filter(present) {
            for (k, o) in self.obstacles.iter().enumerate() {
                if o.signed_distance(*p) < self.robot_radius {
                    now_inside.insert((i as u32, k as u32));
                }
            }
        }
        self.penetrations += now_inside.difference(&self.inside_obstacle).count() as u64;
        self.inside_obstacle = now_inside;
    }

    /// The tick length (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The error norms, one sample per recorded tick.
    pub fn samples(&self) -> &[ErrorSample] {
        &self.samples
    }

    /// Safety over the ticks recorded so far.
    pub fn safety(&self) -> Safety {
        Safety {
            min_robot_distance: self.min_distance,
            collisions: self.collisions,
            obstacle_penetrations: self.penetrations,
        }
    }

    /// The tick since which all live leaders agree on one partition, if they do now.
    pub fn agreed_since(&self) -> Option<u64> {
        self.agreed_since
    }

    /// The key (σ, τ bits) of the partition all live leaders agree on now, if they do.
    pub fn agreement(&self) -> Option<(u32, u64)> {
        self.agreement
    }

    /// The first tick at which all live leaders agreed on one partition.
    pub fn first_agreed(&self) -> Option<u64> {
        self.first_agreed
    }

    /// The first tick at which all live leaders agreed on the partition they agree on now, if
    /// they do: a tick at which some leader's answer is missing (a missed deadline) interrupts
    /// an agreement without starting another.
    pub fn agreed_on_now_since(&self) -> Option<u64> {
        self.agreed_now().map(|a| a.tick)
    }

    /// Every body's position at the first tick of [`Observer::agreed_on_now_since`]: where the
    /// leaders stood when they settled on the partition they agree on now.
    pub fn positions_when_agreed(&self) -> Option<&[[f64; 2]]> {
        self.agreed_now().map(|a| a.positions.as_slice())
    }

    fn agreed_now(&self) -> Option<&AgreedOn> {
        let now = self.agreement?;
        self.agreed_on.iter().find(|a| a.key == now)
    }

    /// The largest share dt·g_i·w_i of one explicit step any robot's law applied so far.
    pub fn max_step_share(&self) -> f64 {
        self.effort.max_step_share()
    }
}

/// The first time after which `series` stays below `tolerance` to its end, if it does so for
/// at least `hold` s (a series that dips below on its last samples has not settled). A missing
/// value (`None`) is not below.
pub fn settling_time(
    series: impl DoubleEndedIterator<Item = (f64, Option<f64>)>,
    tolerance: f64,
    hold: f64,
) -> Option<f64> {
    let mut series = series.rev().peekable();
    let end = series.peek()?.0;
    let mut settled = None;
    for (t, v) in series {
        if v.is_some_and(|v| v < tolerance) {
            settled = Some(t);
        } else {
            break;
        }
    }
    // A sample stands for the tick it starts: the stretch below lasts to the end of the last one.
    settled.filter(|&t| end - t >= hold - 1e-9)
}

/// Whether each active follower lies in the hull of the live leaders of the cluster it reports.
pub fn follower_outcomes(
    loc: &Localization,
    roles: &[Role],
    controls: &[Option<ControlMsg>],
    margin: f64,
) -> Vec<FollowerOutcome> {
    let cluster_of = |i: usize| {
        controls[i]
            .as_ref()
            .map(|c| c.cluster)
            .filter(|&c| c != NO_CLUSTER)
            .map(|c| c as u32)
    };
    // Each cluster's hull is built once, however many followers it holds.
    let mut members: BTreeMap<u32, Vec<[f64; 2]>> = BTreeMap::new();
    for j in (0..roles.len()).filter(|&j| roles[j] == Role::Leader && !loc.stopped[j]) {
        if let Some(k) = cluster_of(j) {
            members.entry(k).or_default().push(loc.positions[j]);
        }
    }
    let hulls: BTreeMap<u32, Vec<[f64; 2]>> = members
        .into_iter()
        .map(|(k, points)| (k, convex_hull(&points)))
        .collect();
    (0..roles.len())
        .filter(|&i| roles[i] == Role::Follower)
        .map(|i| {
            let cluster = cluster_of(i);
            let inside_hull = cluster
                .and_then(|k| hulls.get(&k))
                .is_some_and(|hull| inside_convex_hull(hull, loc.positions[i], margin));
            FollowerOutcome {
                robot: i as u32,
                cluster,
                inside_hull,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settling_time_is_the_start_of_a_final_run_below_tolerance_held_long_enough() {
        let s =
            [(0.0, 5.0), (1.0, 0.1), (2.0, 2.0), (3.0, 0.5), (4.0, 0.2)].map(|(t, v)| (t, Some(v)));
        assert_eq!(settling_time(s.iter().copied(), 1.0, 1.0), Some(3.0));
        assert_eq!(settling_time(s.iter().copied(), 1.0, 1.5), None);
        assert_eq!(settling_time(s.iter().copied(), 0.1, 0.0), None);
        let gap = [
            (0.0, Some(0.1)),
            (1.0, None),
            (2.0, Some(0.1)),
            (3.0, Some(0.1)),
        ];
        assert_eq!(settling_time(gap.iter().copied(), 1.0, 0.5), Some(2.0));
        assert_eq!(settling_time(std::iter::empty(), 1.0, 0.0), None);
    }

    #[test]
    fn collisions_are_counted_once_per_contact() {
        let roles = [Role::Leader, Role::Leader];
        let world = WorldConfig {
            dt: 0.1,
            ..WorldConfig::default()
        };
        let spec = TeamErrorSpec::default();
        let mut obs = Observer::new(&world, (&roles, vec![true; 2]), Vec::new(), &spec).unwrap();
        let mut events = Vec::new();
        let mut loc = Localization {
            tick: 0,
            positions: vec![[0.0, 0.0], [0.05, 0.0]],
            stopped: vec![false; 2],
        };
        for _ in 0..3 {
            obs.record(&loc, &roles, &[None, None], &mut events);
            loc.tick += 1;
        }
        loc.positions[1] = [1.0, 0.0];
        obs.record(&loc, &roles, &[None, None], &mut events);
        assert_eq!(obs.safety().collisions, 1);
        assert!((obs.safety().min_robot_distance - 0.05).abs() < 1e-12);
    }
}

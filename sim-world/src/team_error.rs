//! The team's actual errors, measured by the world from the camera's positions and the agreed
//! partition rather than from what the robots report of their own (delayed) view:
//!
//! - ‖ξ_L‖ as eq. (15) defines it, over every live leader of every cluster, with the leaders'
//!   graph in force (a_ij; node = leader slot) and the target links of `net.target_links`
//!   (a_ik);
//! - the slot error: the RMS distance of each live leader to its formation slot x_k + h_i,
//!   graph-free, with h_i the slot the leader reports and x_k its cluster's target, or the
//!   centroid of the targets merged with it (Remark 5, by the camera's positions);
//! - ‖ς_F‖ as eq. (23) defines it, over every active follower, with the live leaders and the
//!   active followers of its cluster within the sensing range (Assumption 4).
//!
//! The leaders' errors exist only while all live leaders agree on one partition (before that
//! there is no cluster to measure against); the followers' while any follower is active.

use broker_free_net::graph::{CompiledSchedule, Graph, GraphError, GraphSchedule, GraphSpec};
use broker_free_net::localization::{Localization, SpatialGrid};
use broker_free_net::message::{ControlMsg, NO_CLUSTER, Role, StateMsg};
use broker_free_net::net_config::TargetLinks;
use broker_free_net::partition::Partition;
use broker_free_net::target_groups::TargetGroups;
use serde::{Deserialize, Serialize};

/// What the world needs of the scenario to measure the team's errors.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TeamErrorSpec {
    /// The leaders' communication graph and its switches (a_ij of eq. 15).
    pub leader_graph: GraphSchedule,
    /// A follower senses leaders and followers within this range (m; a_ij of eq. 23).
    pub sensing_range: f64,
    /// Remark 5: targets closer than this (m) act as one, at their centroid.
    pub merge_distance: Option<f64>,
    /// Which leaders hear which target (a_ik of eq. 15).
    pub target_links: TargetLinks,
    /// `[[net.partitions]]`, for the observer's `split` and `heal` events.
    #[serde(default)]
    pub partitions: Vec<Partition>,
}

/// The team's errors at one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TeamErrors {
    /// ‖ξ_L‖ of eq. (15) from the camera (m); `None` while the leaders do not agree.
    pub formation: Option<f64>,
    /// RMS distance of the live leaders to their slots (m); `None` while they do not agree.
    pub slot: Option<f64>,
    /// ‖ς_F‖ of eq. (23) from the camera (m); `None` while no follower is active.
    pub containment: Option<f64>,
}

/// The world's measurement of the team's errors.
pub struct TeamErrorMeter {
    leader_graph: CompiledSchedule,
    /// The graphs as written, in the order they come into force.
    graph_specs: Vec<GraphSpec>,
    sensing_range: f64,
    merge_distance: Option<f64>,
    target_links: TargetLinks,
    groups: TargetGroups,
    /// For each graph of the schedule, how a leader's neighbours are found.
    adjacency: Vec<Adjacency>,
    grid: SpatialGrid,
    /// Scratch: the live leaders of each cluster, and the targets' positions.
    members: Vec<Vec<usize>>,
    targets: Vec<Option<[f64; 2]>>,
}

impl TeamErrorMeter {
    /// A meter for `spec` over a team with `targets` targets and `leaders` leader slots.
    pub fn new(
        spec: &TeamErrorSpec,
        targets: usize,
        leaders: usize,
        dt: f64,
    ) -> Result<Self, GraphError> {
        let leader_graph = spec.leader_graph.compile(leaders, dt)?;
        let adjacency = leader_graph.graphs().map(Adjacency::of).collect();
        let schedule = &spec.leader_graph;
        let later = schedule.schedule.iter().map(|s| s.graph.clone());
        Ok(TeamErrorMeter {
            graph_specs: std::iter::once(schedule.graph.clone())
                .chain(later)
                .collect(),
            leader_graph,
            sensing_range: spec.sensing_range,
            merge_distance: spec.merge_distance,
            target_links: spec.target_links,
            groups: TargetGroups::new(targets),
            adjacency,
            grid: SpatialGrid::default(),
            members: vec![Vec::new(); targets],
            targets: Vec::with_capacity(targets),
        })
    }

    /// Measures one tick: the bodies, every robot's answer (`None`: none this tick) and whether
    /// all live leaders agree on one partition.
    pub fn measure(
        &mut self,
        loc: &Localization,
        roles: &[Role],
        answers: &[Option<ControlMsg>],
        agreed: bool,
    ) -> TeamErrors {
        let p = self.members.len();
        self.targets.clear();
        self.targets.extend(
            (0..p).map(|k| Some(loc.positions[k]).filter(|x| x.iter().all(|v| v.is_finite()))),
        );
        if let Some(distance) = self.merge_distance {
            self.groups.observe(&self.targets, distance);
        }
        let (formation, slot) = if agreed {
            self.leaders(loc, roles, answers)
        } else {
            (None, None)
        };
        TeamErrors {
            formation,
            slot,
            containment: self.followers(loc, roles, answers),
        }
    }

    /// The leaders' graph in force at `tick` (as written in the scenario) and its place in the
    /// schedule (0: the initial graph).
    pub fn graph_at(&self, tick: u64) -> (usize, &GraphSpec) {
        let index = self.leader_graph.index_at(tick);
        (index, &self.graph_specs[index])
    }

    /// ‖ξ_L‖ and the RMS slot error over the live leaders in a cluster.
    fn leaders(
        &mut self,
        loc: &Localization,
        roles: &[Role],
        answers: &[Option<ControlMsg>],
    ) -> (Option<f64>, Option<f64>) {
        let p = self.members.len();
        self.members.iter_mut().for_each(Vec::clear);
        for id in (0..roles.len()).filter(|&i| roles[i] == Role::Leader && !loc.stopped[i]) {
            let cluster = answers[id].as_ref().map_or(NO_CLUSTER, |c| c.cluster);
            if (0..p as i32).contains(&cluster) {
                self.members[cluster as usize].push(id);
            }
        }
        let graph = self.leader_graph.graph_at(loc.tick);
        let adjacency = &self.adjacency[self.leader_graph.index_at(loc.tick)];
        let (mut xi2, mut slot2, mut counted) = (0.0, 0.0, 0usize);
        for (k, members) in self.members.iter().enumerate() {
            let root = self.groups.root(k);
            let Some(x_k) = self.groups.centroid(root, &self.targets) else {
                continue;
            };
            let z: Vec<[f64; 2]> = members
                .iter()
                .map(|&id| {
                    let h = answers[id].as_ref().map_or([0.0; 2], |c| c.offset);
                    sub(loc.positions[id], h)
                })
                .collect();
            let sum = z.iter().fold([0.0; 2], |s, &v| add(s, v));
            for (a, &i) in members.iter().enumerate() {
                // Σ_j a_ij (z_i − z_j) over the cluster's members i hears (eq. 15).
                let hears = |b: usize| {
                    let j = members[b];
                    let (ni, nj) = (i - p, j - p);
                    match adjacency {
                        Adjacency::Complete => true,
                        Adjacency::Lists(lists) => lists[ni].binary_search(&nj).is_ok(),
                        Adjacency::ByPosition => {
                            graph.connects(ni, nj, loc.positions[i], loc.positions[j])
                        }
                    }
                };
                let among = match adjacency {
                    Adjacency::Complete => sub(scale(z[a], members.len() as f64), sum),
                    _ => (0..members.len())
                        .filter(|&b| b != a && hears(b))
                        .fold([0.0; 2], |e, b| add(e, sub(z[a], z[b]))),
                };
                let off = sub(z[a], x_k);
                let leaders = graph.node_count();
                let hears_target = self.target_links.hears(k, i - p, leaders);
                let xi = if hears_target { add(among, off) } else { among };
                xi2 += norm2(xi);
                slot2 += norm2(off);
                counted += 1;
            }
        }
        if counted == 0 {
            return (None, None);
        }
        (Some(xi2.sqrt()), Some((slot2 / counted as f64).sqrt()))
    }

    /// ‖ς_F‖ over the active followers, if any.
    fn followers(
        &mut self,
        loc: &Localization,
        roles: &[Role],
        answers: &[Option<ControlMsg>],
    ) -> Option<f64> {
        let cluster_of = |id: usize| {
            answers[id]
                .as_ref()
                .map(|c| c.cluster)
                .filter(|&c| c != NO_CLUSTER && !loc.stopped[id])
        };
        let active = |id: usize| {
            roles[id] == Role::Follower
                && answers[id]
                    .as_ref()
                    .is_some_and(|c| c.flags & StateMsg::FLAG_ACTIVE != 0)
        };
        let followers: Vec<usize> = (0..roles.len())
            .filter(|&i| active(i) && cluster_of(i).is_some())
            .collect();
        if followers.is_empty() {
            return None;
        }
        let range = self.sensing_range;
        self.grid.rebuild(&loc.positions, range.max(1e-3));
        let mut total = 0.0;
        for &f in &followers {
            let k = cluster_of(f);
            let x = loc.positions[f];
            let mut e = [0.0; 2];
            let mut near = Vec::new();
            self.grid.for_each_within(&loc.positions, x, range, |j| {
                near.push(j as usize);
            });
            // In id order, whatever order the grid found them in.
            near.sort_unstable();
            for j in near {
                let counts =
                    j != f && cluster_of(j) == k && (roles[j] == Role::Leader || active(j));
                if counts {
                    e = add(e, sub(x, loc.positions[j]));
                }
            }
            total += norm2(e);
        }
        Some(total.sqrt())
    }
}

/// How the leaders' neighbours are found in one graph of the schedule.
enum Adjacency {
    /// Everyone hears everyone: Σ_j (z_i − z_j) = n z_i − Σ_j z_j over the cluster.
    Complete,
    /// Fixed edges: each node's sorted neighbours.
    Lists(Vec<Vec<usize>>),
    /// Edges that depend on where the leaders are (a disk graph).
    ByPosition,
}

impl Adjacency {
    fn of(graph: &Graph) -> Adjacency {
        if graph.is_complete() {
            return Adjacency::Complete;
        }
        let lists: Option<Vec<Vec<usize>>> = (0..graph.node_count())
            .map(|i| graph.neighbours_static(i))
            .collect();
        lists.map_or(Adjacency::ByPosition, Adjacency::Lists)
    }
}

fn add(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] + b[0], a[1] + b[1]]
}

fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

fn scale(a: [f64; 2], s: f64) -> [f64; 2] {
    [a[0] * s, a[1] * s]
}

fn norm2(a: [f64; 2]) -> f64 {
    a[0] * a[0] + a[1] * a[1]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A target at the origin and three leaders, ids 1–3, each answering with cluster 0 and the
    /// slot `offsets[i]`.
    fn team(
        positions: Vec<[f64; 2]>,
        offsets: [[f64; 2]; 3],
    ) -> (Localization, Vec<Role>, Vec<Option<ControlMsg>>) {
        let mut roles = vec![Role::Target, Role::Leader, Role::Leader, Role::Leader];
        let mut answers: Vec<Option<ControlMsg>> = (0..4)
            .map(|id| {
                let role = roles[id];
                let mut c = ControlMsg::idle(id as u32, role, 0);
                if id > 0 {
                    c.cluster = 0;
                    c.offset = offsets[id - 1];
                }
                Some(c)
            })
            .collect();
        if positions.len() > 4 {
            roles.push(Role::Follower);
            let mut c = ControlMsg::idle(4, Role::Follower, 0);
            c.cluster = 0;
            c.flags = StateMsg::FLAG_ACTIVE;
            answers.push(Some(c));
        }
        let n = positions.len();
        let loc = Localization {
            tick: 0,
            positions,
            stopped: vec![false; n],
        };
        (loc, roles, answers)
    }

    fn spec(graph: GraphSpec) -> TeamErrorSpec {
        TeamErrorSpec {
            leader_graph: GraphSchedule {
                graph,
                schedule: vec![],
            },
            sensing_range: 10.0,
            merge_distance: None,
            target_links: TargetLinks::All,
            partitions: Vec::new(),
        }
    }

    const SLOTS: [[f64; 2]; 3] = [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]];

    #[test]
    fn leaders_on_their_slots_have_no_error_and_none_before_agreement() {
        let (loc, roles, answers) =
            team(vec![[0.0; 2], [1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]], SLOTS);
        let mut meter = TeamErrorMeter::new(&spec(GraphSpec::Complete {}), 1, 3, 0.01).unwrap();
        let e = meter.measure(&loc, &roles, &answers, true);
        assert_eq!(
            (e.formation, e.slot, e.containment),
            (Some(0.0), Some(0.0), None)
        );
        let e = meter.measure(&loc, &roles, &answers, false);
        assert_eq!((e.formation, e.slot), (None, None));
    }

    #[test]
    fn one_displaced_leader_gives_eq15_and_the_rms_slot_error() {
        // Leader 1 is 0.3 m right of its slot: z_1 − x_k = (0.3, 0), others exact.
        let (loc, roles, answers) =
            team(vec![[0.0; 2], [1.3, 0.0], [-1.0, 0.0], [0.0, 1.0]], SLOTS);
        // Complete graph: ξ_1 = 2 (0.3, 0) + (0.3, 0) = (0.9, 0), ξ_2 = ξ_3 = (−0.3, 0).
        let mut meter = TeamErrorMeter::new(&spec(GraphSpec::Complete {}), 1, 3, 0.01).unwrap();
        let e = meter.measure(&loc, &roles, &answers, true);
        let expected = (0.81f64 + 0.09 + 0.09).sqrt();
        assert!((e.formation.unwrap() - expected).abs() < 1e-12, "{e:?}");
        assert!((e.slot.unwrap() - (0.09f64 / 3.0).sqrt()).abs() < 1e-12);
        // A line 1 – 2 – 3 (nodes 0 – 1 – 2): ξ_1 = (0.3) + (0.3), ξ_2 = (−0.3), ξ_3 = 0.
        let edges = GraphSpec::Edges {
            edges: vec![[0, 1], [1, 2]],
        };
        let mut meter = TeamErrorMeter::new(&spec(edges), 1, 3, 0.01).unwrap();
        let e = meter.measure(&loc, &roles, &answers, true);
        assert!(
            (e.formation.unwrap() - (0.36f64 + 0.09).sqrt()).abs() < 1e-12,
            "{e:?}"
        );
        // The same through the disk graph (every leader within 3 m of the others).
        let disk = GraphSpec::Disk { radius: 3.0 };
        let mut meter = TeamErrorMeter::new(&spec(disk), 1, 3, 0.01).unwrap();
        let e = meter.measure(&loc, &roles, &answers, true);
        assert!((e.formation.unwrap() - expected).abs() < 1e-12, "{e:?}");
    }

    #[test]
    fn an_active_follower_sums_its_sensed_cluster_members() {
        let positions = vec![[0.0; 2], [1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, 0.2]];
        let (loc, roles, answers) = team(positions, SLOTS);
        let mut meter = TeamErrorMeter::new(&spec(GraphSpec::Complete {}), 1, 3, 0.01).unwrap();
        // ς = (0,0.2)−(1,0) + (0,0.2)−(−1,0) + (0,0.2)−(0,1) = (0, −0.4); the target is no member.
        let e = meter.measure(&loc, &roles, &answers, false);
        assert!((e.containment.unwrap() - 0.4).abs() < 1e-12, "{e:?}");
    }
}

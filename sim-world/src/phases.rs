//! The mission's phases as the observer sees them from outside the team (Section IV): the
//! events `formed`/`reformed`, `detect`, `contained`, `merge` and `home` of the summary, each
//! once per occasion, in simulated time.
//!
//! - `formed`: all live leaders agree on one partition, each is in a cluster, and the slot error
//!   (the RMS distance of the live leaders to their slots, [`crate::team_error`]) has stayed
//!   below the formation tolerance for the hold window; the event is dated at the start of that
//!   stretch. Armed at the start and again by a merge, a join or a restart; after a leader's
//!   `kill` or `crashed` the next one is called `reformed` and waits for a partition first
//!   agreed at or after the tick of the loss (until the survivors notice, the old partition is
//!   still agreed and the error still small). A crash is noticed by the world some ticks after
//!   the robot died, but no partition can be agreed in between: the silent robot still counts
//!   as live and its missing answer is no agreement. So a partition first agreed on the tick the
//!   world stops the body is the survivors' own (they may have dropped the robot, or never heard
//!   of it, before the world noticed). A join or a restart arms `formed` the same way. A
//!   `split` (a `[[net.partitions]]` entry starting, see the observer) arms `reformed` the same
//!   way: the leaders lose each other as at a kill. A `heal` arms `formed` on any partition all
//!   leaders then agree on, the one from before the split included (if no leader noticed the
//!   split there is nothing to re-agree on).
//! - `detect`: a lost follower reports that an explorer found it.
//! - `contained`: a follower (once found, if lost) lies in its cluster's hull for the first time.
//! - `merge`: every live leader reports one more merge of targets (Remark 5) than before.
//! - `home`: the formation is complete (no `formed`/`reformed` pending), every follower is found
//!   and either inside its cluster's hull or stranded (no live leader of its cluster), and the
//!   leaders of every cluster holding a follower (every cluster, if there are none) have their
//!   centroid inside the home region.

use broker_free_net::localization::Localization;
use broker_free_net::message::{ControlMsg, NO_CLUSTER, Role, StateMsg};
use serde::{Deserialize, Serialize};

use crate::events::Event;
use crate::observer::{FollowerOutcome, Observer, follower_outcomes};

/// The base the rescue returns to.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HomeRegion {
    /// Centre (m).
    pub position: [f64; 2],
    /// Radius (m).
    pub radius: f64,
}

/// What the phases are judged by.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhaseSettings {
    /// A slot error below this counts as formed (m).
    pub formation_tolerance: f64,
    /// ... once it has stayed below for this long (s).
    pub settle_hold_s: f64,
    /// A follower within this distance of its leaders' hull counts as inside it (m).
    pub hull_margin: f64,
    /// The base, if the mission returns to one.
    pub home: Option<HomeRegion>,
    /// Followers are lost robots that count only once found (`detect`).
    pub lost_followers: bool,
}

/// The next `formed` or `reformed` event waiting to happen.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Armed {
    kind: &'static str,
    /// The tick of a loss, join or split: the next formation must be on a partition first
    /// agreed at or after it.
    agreed_from: Option<u64>,
    /// The tick since which the formation has held, if it holds now.
    holding_since: Option<u64>,
}

impl Armed {
    fn new(kind: &'static str, agreed_from: Option<u64>) -> Armed {
        Armed {
            kind,
            agreed_from,
            holding_since: None,
        }
    }
}

/// The phase tracker.
pub struct Phases {
    settings: PhaseSettings,
    armed: Option<Armed>,
    seen_events: usize,
    detected: Vec<bool>,
    contained: Vec<bool>,
    merges: u8,
    home: bool,
}

impl Phases {
    /// A tracker for `n` bodies.
    pub fn new(settings: PhaseSettings, n: usize) -> Phases {
        Phases {
            settings,
            armed: Some(Armed::new("formed", None)),
            seen_events: 0,
            detected: vec![false; n],
            contained: vec![false; n],
            merges: 0,
            home: false,
        }
    }

    /// Looks at one tick, after `observer` recorded it: the bodies, every robot's answer, the
    /// observer's agreement and ‖ξ_L‖. Appends what happened to `events`.
    pub fn record(
        &mut self,
        loc: &Localization,
        roles: &[Role],
        answers: &[Option<ControlMsg>],
        observer: &Observer,
        events: &mut Vec<Event>,
    ) {
        let dt = observer.dt();
        let t = loc.tick as f64 * dt;
        let agreement = observer.agreement();
        let slot_error = observer.samples().last().and_then(|s| s.errors.slot);
        self.note_changes(roles, loc.tick, events);
        let live_leaders = |f: &dyn Fn(&ControlMsg) -> bool| {
            (0..roles.len())
                .filter(|&i| roles[i] == Role::Leader && !loc.stopped[i])
                .all(|i| answers[i].as_ref().is_some_and(f))
        };
        let any_leader = (0..roles.len()).any(|i| roles[i] == Role::Leader && !loc.stopped[i]);
        let merges = (0..roles.len())
            .filter(|&i| roles[i] == Role::Leader && !loc.stopped[i])
            .filter_map(|i| answers[i].as_ref().map(|c| c.merges))
            .min();
        if let Some(m) = merges.filter(|&m| m > self.merges && any_leader)
            && live_leaders(&|c| c.merges == m)
        {
            self.merges = m;
            events.push(Event::new(t, "merge", None).with_detail(format!(
                "every live leader knows of {m} merge(s) of targets (Remark 5)"
            )));
            self.armed = Some(Armed::new("formed", None));
        }
        if let Some(armed) = &mut self.armed {
            let tolerance = self.settings.formation_tolerance;
            let holds = any_leader
                && agreement.is_some()
                && armed.agreed_from.is_none_or(|from| {
                    observer
                        .agreed_on_now_since()
                        .is_some_and(|since| since >= from)
                })
                && slot_error.is_some_and(|e| e < tolerance)
                && live_leaders(&|c| c.cluster != NO_CLUSTER);
            armed.holding_since = holds.then(|| armed.holding_since.unwrap_or(loc.tick));
            let held = armed.holding_since.filter(|&since| {
                (loc.tick + 1 - since) as f64 * dt >= self.settings.settle_hold_s - 1e-9
            });
            if let Some(since) = held {
                let start = since as f64 * dt;
                events.push(Event::new(start, armed.kind, None).with_detail(format!(
                    "slot error below {tolerance} m from t = {start:.2} s for {} s",
                    self.settings.settle_hold_s
                )));
                self.armed = None;
            }
        }
        self.note_followers(loc, roles, answers, t, events);
    }

    /// Arms `reformed` after a leader's kill, crash or a split and `formed` after a leader joins
    /// or restarts since the last tick, each waiting for a partition first agreed at or after
    /// `tick` (now), and `formed` after a heal, on any partition agreed from then on.
    fn note_changes(&mut self, roles: &[Role], tick: u64, events: &[Event]) {
        let fresh = &events[self.seen_events.min(events.len())..];
        for e in fresh {
            let of_leader = e
                .robot
                .is_some_and(|r| roles.get(r as usize) == Some(&Role::Leader));
            let (kind, agreed_from) = match e.kind.as_str() {
                "kill" | "crashed" if of_leader => ("reformed", Some(tick)),
                "join" | "restart" if of_leader => ("formed", Some(tick)),
                "split" => ("reformed", Some(tick)),
                "heal" => ("formed", None),
                _ => continue,
            };
            self.armed = Some(Armed::new(kind, agreed_from));
        }
    }

    fn note_followers(
        &mut self,
        loc: &Localization,
        roles: &[Role],
        answers: &[Option<ControlMsg>],
        t: f64,
        events: &mut Vec<Event>,
    ) {
        let followers: Vec<usize> = (0..roles.len())
            .filter(|&i| roles[i] == Role::Follower)
            .collect();
        for &f in &followers {
            let found = answers[f]
                .as_ref()
                .is_some_and(|c| c.flags & ControlMsg::FLAG_DETECTED != 0);
            if found && !self.detected[f] {
                self.detected[f] = true;
                events.push(
                    Event::new(t, "detect", Some(f as u32)).with_detail("found by an explorer"),
                );
            }
        }
        let pending = followers.iter().any(|&f| !self.contained[f]);
        let home_pending = self.settings.home.is_some() && !self.home && self.armed.is_none();
        if !(pending || home_pending) {
            self.seen_events = events.len();
            return;
        }
        let outcomes = follower_outcomes(loc, roles, answers, self.settings.hull_margin);
        for o in &outcomes {
            let f = o.robot as usize;
            let active = answers[f]
                .as_ref()
                .is_some_and(|c| c.flags & StateMsg::FLAG_ACTIVE != 0);
            if o.inside_hull && active && !self.contained[f] {
                self.contained[f] = true;
                let detail = format!("inside the hull of cluster {}", o.cluster.unwrap_or(0));
                events.push(Event::new(t, "contained", Some(f as u32)).with_detail(detail));
            }
        }
        if home_pending && self.at_home(loc, roles, answers, &outcomes) {
            self.home = true;
            events.push(
                Event::new(t, "home", None).with_detail("every rescued robot is at the base"),
            );
        }
        self.seen_events = events.len();
    }

    fn at_home(
        &self,
        loc: &Localization,
        roles: &[Role],
        answers: &[Option<ControlMsg>],
        outcomes: &[FollowerOutcome],
    ) -> bool {
        let Some(home) = &self.settings.home else {
            return false;
        };
        let cluster_of = |i: usize| {
            answers[i]
                .as_ref()
                .map(|c| c.cluster)
                .filter(|&c| c != NO_CLUSTER)
        };
        let leaders_of = |k: i32| -> Vec<[f64; 2]> {
            (0..roles.len())
                .filter(|&i| roles[i] == Role::Leader && !loc.stopped[i])
                .filter(|&i| cluster_of(i) == Some(k))
                .map(|i| loc.positions[i])
                .collect()
        };
        let mut clusters: Vec<i32> = Vec::new();
        for o in outcomes {
            let f = o.robot as usize;
            let stranded = o.cluster.is_none_or(|k| leaders_of(k as i32).is_empty());
            if self.settings.lost_followers && !self.detected[f] {
                return false;
            }
            if stranded {
                continue;
            }
            if !o.inside_hull {
                return false;
            }
            clusters.extend(o.cluster.map(|k| k as i32));
        }
        if outcomes.is_empty() {
            clusters = (0..roles.len()).filter_map(cluster_of).collect();
        }
        clusters.sort_unstable();
        clusters.dedup();
        !clusters.is_empty()
            && clusters.iter().all(|&k| {
                let pts = leaders_of(k);
                let n = pts.len() as f64;
                let c = pts
                    .iter()
                    .fold([0.0, 0.0], |s, p| [s[0] + p[0] / n, s[1] + p[1] / n]);
                let d = (c[0] - home.position[0]).hypot(c[1] - home.position[1]);
                !pts.is_empty() && d <= home.radius
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROLES: [Role; 5] = [
        Role::Target,
        Role::Leader,
        Role::Leader,
        Role::Leader,
        Role::Follower,
    ];

    struct Bench {
        observer: Observer,
        phases: Phases,
        loc: Localization,
        /// Robots whose process died unnoticed: no answer, not yet stopped.
        silent: Vec<bool>,
        events: Vec<Event>,
    }

    impl Bench {
        /// A bench whose formation must hold for `hold` s (ticks of 0.1 s).
        fn new(hold: f64) -> Bench {
            Bench::with(hold, &crate::team_error::TeamErrorSpec::default())
        }

        /// [`Bench::new`] with the network of `spec`.
        fn with(hold: f64, spec: &crate::team_error::TeamErrorSpec) -> Bench {
            let settings = PhaseSettings {
                formation_tolerance: 0.1,
                settle_hold_s: hold,
                hull_margin: 0.01,
                home: Some(HomeRegion {
                    position: [0.0, 0.0],
                    radius: 1.0,
                }),
                lost_followers: true,
            };
            let world = crate::config::WorldConfig {
                dt: 0.1,
                ..Default::default()
            };
            Bench {
                observer: Observer::new(&world, (&ROLES, vec![true; 5]), Vec::new(), spec).unwrap(),
                phases: Phases::new(settings, 5),
                loc: Localization {
                    tick: 0,
                    positions: vec![[0.0, 0.5], [-1.0, 0.0], [1.0, 0.0], [0.0, 1.5], [0.0, 0.0]],
                    stopped: vec![false; 5],
                },
                silent: vec![false; 5],
                events: Vec::new(),
            }
        }

        /// One tick: leaders on partition `evolution`, each `error` m from its slot (its
        /// reported h_i is off by that much), with `merges`, the follower found and active in
        /// cluster 0 if `found`. Returns the new event kinds.
        fn tick(&mut self, evolution: u32, error: f64, merges: u8, found: bool) -> Vec<String> {
            let before = self.events.len();
            let answers: Vec<Option<ControlMsg>> = (0..5u32)
                .map(|id| {
                    let mut c = ControlMsg::idle(id, ROLES[id as usize], self.loc.tick);
                    match ROLES[id as usize] {
                        Role::Leader => {
                            c.cluster = 0;
                            c.evolution = evolution;
                            c.stamp = 0.5;
                            let (x, target) =
                                (self.loc.positions[id as usize], self.loc.positions[0]);
                            c.offset = [x[0] - target[0] - error, x[1] - target[1]];
                            c.merges = merges;
                        }
                        Role::Follower if found => {
                            c.cluster = 0;
                            c.flags = StateMsg::FLAG_ACTIVE | ControlMsg::FLAG_DETECTED;
                        }
                        _ => {}
                    }
                    let id = id as usize;
                    (!self.loc.stopped[id] && !self.silent[id]).then_some(c)
                })
                .collect();
            self.observer
                .record(&self.loc, &ROLES, &answers, &mut self.events);
            self.phases.record(
                &self.loc,
                &ROLES,
                &answers,
                &self.observer,
                &mut self.events,
            );
            self.loc.tick += 1;
            self.events[before..]
                .iter()
                .map(|e| e.kind.clone())
                .collect()
        }
    }

    #[test]
    fn phases_come_once_each_and_a_kill_waits_for_a_new_agreement() {
        let mut b = Bench::new(0.0);
        assert_eq!(b.tick(1, 1.0, 0, false), ["clustered"]);
        assert_eq!(b.tick(1, 0.01, 0, false), ["formed"]);
        // Found, inside the hull, and the leaders' centroid (0, 0.5) is inside the base: home.
        assert_eq!(b.tick(1, 0.01, 0, true), ["detect", "contained", "home"]);
        assert!(b.tick(1, 0.01, 0, true).is_empty(), "nothing happens twice");
        // Leader 3 is killed: the survivors still hold the old partition with a small error,
        // which is no re-formation; a partition agreed after the kill is.
        b.loc.stopped[3] = true;
        b.events.push(Event::new(0.4, "kill", Some(3)));
        assert!(b.tick(1, 0.01, 0, true).is_empty());
        assert_eq!(b.tick(2, 0.5, 0, true), ["clustered"]);
        assert_eq!(b.tick(2, 0.01, 0, true), ["reformed"]);
        // Every live leader knows of one merge: a merge, then a new formation.
        assert_eq!(b.tick(3, 0.5, 1, true), ["clustered", "merge"]);
        assert_eq!(b.tick(3, 0.01, 1, true), ["formed"]);
    }

    #[test]
    fn a_crash_noticed_late_reforms_on_the_survivors_first_partition() {
        let mut b = Bench::new(0.0);
        assert_eq!(b.tick(1, 1.0, 0, false), ["clustered"]);
        // Leader 3 dies before the team formed: its missing answer leaves nothing agreed while
        // the survivors move to partition 2 without it.
        b.silent[3] = true;
        assert!(b.tick(2, 0.5, 0, false).is_empty());
        assert!(b.tick(2, 0.01, 0, false).is_empty());
        // The world notices: its body stops, and on that tick the survivors' partition is
        // agreed for the first time. It is the survivors' own: their formation is a
        // re-formation.
        b.loc.stopped[3] = true;
        b.events.push(Event::new(0.3, "crashed", Some(3)));
        assert_eq!(b.tick(2, 0.01, 0, false), ["clustered", "reformed"]);
        // A crash after the team formed: the partition agreed before it does not count, even
        // once the silent robot's answer no longer blocks the agreement.
        let mut b = Bench::new(0.0);
        assert_eq!(b.tick(1, 1.0, 0, false), ["clustered"]);
        assert_eq!(b.tick(1, 0.01, 0, false), ["formed"]);
        b.silent[3] = true;
        assert!(b.tick(1, 0.01, 0, false).is_empty());
        b.loc.stopped[3] = true;
        b.events.push(Event::new(0.3, "crashed", Some(3)));
        assert_eq!(b.tick(1, 0.01, 0, false), ["clustered"]);
        assert_eq!(b.tick(2, 0.01, 0, false), ["clustered", "reformed"]);
    }

    #[test]
    fn a_sparser_graph_is_no_formation() {
        // The leaders' graph loses every leader-to-leader link at 0.2 s: ‖ξ_L‖ of eq. (15)
        // then sums fewer terms, but `formed` waits for the slot error, which the graph does
        // not change.
        let spec = crate::team_error::TeamErrorSpec {
            leader_graph: broker_free_net::graph::GraphSchedule {
                graph: broker_free_net::graph::GraphSpec::Complete {},
                schedule: vec![broker_free_net::graph::Switch {
                    t: 0.2,
                    graph: broker_free_net::graph::GraphSpec::Edges { edges: Vec::new() },
                }],
            },
            ..Default::default()
        };
        let mut b = Bench::with(0.0, &spec);
        assert_eq!(b.tick(1, 0.5, 0, false), ["clustered"]);
        assert!(b.tick(1, 0.5, 0, false).is_empty());
        assert_eq!(b.tick(1, 0.5, 0, false), ["switch"]);
        assert!(b.tick(1, 0.5, 0, false).is_empty());
        assert_eq!(b.tick(1, 0.01, 0, false), ["formed"]);
    }

    #[test]
    fn formed_waits_for_the_hold_window_and_is_dated_at_its_start() {
        // Ticks of 0.1 s, a hold of 0.3 s: three ticks below the tolerance.
        let mut b = Bench::new(0.3);
        assert_eq!(b.tick(1, 1.0, 0, false), ["clustered"]);
        assert!(b.tick(1, 0.01, 0, false).is_empty());
        assert!(b.tick(1, 0.01, 0, false).is_empty());
        // A dip above the tolerance starts the window again.
        assert!(b.tick(1, 0.5, 0, false).is_empty());
        for _ in 0..2 {
            assert!(b.tick(1, 0.01, 0, false).is_empty());
        }
        assert_eq!(b.tick(1, 0.01, 0, false), ["formed"]);
        let formed = b.events.iter().find(|e| e.kind == "formed").unwrap();
        assert!((formed.t - 0.4).abs() < 1e-9, "{}", formed.t);
    }

    #[test]
    fn a_split_waits_for_a_new_agreement_and_a_heal_for_any() {
        // Ticks of 0.1 s: the target and leaders 1, 2 apart from leader 3 and the follower
        // over ticks [2, 4), then over [6, ...) for good.
        let groups = vec![vec![0, 1, 2], vec![3, 4]];
        let split = |t, until| broker_free_net::partition::Partition {
            t,
            until,
            groups: groups.clone(),
        };
        let spec = crate::team_error::TeamErrorSpec {
            partitions: vec![split(0.2, Some(0.4)), split(0.6, None)],
            ..Default::default()
        };
        let mut b = Bench::with(0.0, &spec);
        assert_eq!(b.tick(1, 1.0, 0, false), ["clustered"]);
        assert_eq!(b.tick(1, 0.01, 0, false), ["formed"]);
        // Until the leaders notice, the old partition is still agreed: no re-formation.
        assert_eq!(b.tick(1, 0.01, 0, false), ["split"]);
        assert!(b.tick(1, 0.01, 0, false).is_empty());
        // Healed: the partition from before the split is the team's again.
        assert_eq!(b.tick(1, 0.01, 0, false), ["heal", "formed"]);
        assert!(b.tick(1, 0.01, 0, false).is_empty());
        // Split for good: only a partition agreed after it re-forms the team.
        assert_eq!(b.tick(1, 0.01, 0, false), ["split"]);
        assert!(b.tick(1, 0.01, 0, false).is_empty());
        assert_eq!(b.tick(2, 0.01, 0, false), ["clustered", "reformed"]);
        let split_at: Vec<f64> = (b.events.iter())
            .filter(|e| e.kind == "split" || e.kind == "heal")
            .map(|e| e.t)
            .collect();
        assert_eq!(split_at.len(), 3);
        for (t, want) in split_at.iter().zip([0.2, 0.4, 0.6]) {
            assert!((t - want).abs() < 1e-9, "{t} != {want}");
        }
    }
}

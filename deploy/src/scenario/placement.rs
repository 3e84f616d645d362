//! Where the robots start: the listed positions, the `[[spawn]]` groups drawn from the seed,
//! and the leaders' start jitter, each drawn robot clear of the obstacles and of every body
//! placed before it.

use std::collections::HashMap;

use broker_free_net::geometry::Obstacle;
use broker_free_net::message::Role;
use broker_free_net::seeded::{Purpose, unit};

use super::Scenario;

/// How many draws a start position gets before the last one is kept (see
/// [`Scenario::layout`]).
const PLACEMENT_ATTEMPTS: u64 = 64;

/// The start of every robot with a body, by role, for one seed.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    /// Every leader at the start: the `[[leaders]]` entries, then the spawned ones, jittered.
    pub leaders: Vec<[f64; 2]>,
    /// Every follower: the `[[followers]]` entries, then the spawned ones.
    pub followers: Vec<[f64; 2]>,
    /// The `[[spawn]]` entry each spawned follower came from, in the order of `followers`
    /// after the listed ones.
    pub follower_groups: Vec<usize>,
}

/// The bodies placed so far, in square cells of a robot diameter, to find a clash in O(1).
struct Occupancy {
    diameter: f64,
    cells: HashMap<(i64, i64), Vec<[f64; 2]>>,
}

impl Occupancy {
    fn new(diameter: f64) -> Occupancy {
        Occupancy {
            diameter,
            cells: HashMap::new(),
        }
    }

    fn cell(&self, p: [f64; 2]) -> (i64, i64) {
        let c = |v: f64| (v / self.diameter).floor() as i64;
        (c(p[0]), c(p[1]))
    }

    /// Whether a body at `p` stays at least a diameter from every body placed.
    fn is_free(&self, p: [f64; 2]) -> bool {
        let (cx, cy) = self.cell(p);
        (cx - 1..=cx + 1).all(|x| {
            (cy - 1..=cy + 1).all(|y| {
                self.cells.get(&(x, y)).is_none_or(|bodies| {
                    bodies
                        .iter()
                        .all(|q| (p[0] - q[0]).hypot(p[1] - q[1]) >= self.diameter)
                })
            })
        })
    }

    fn place(&mut self, p: [f64; 2]) {
        let cell = self.cell(p);
        self.cells.entry(cell).or_default().push(p);
    }

    fn remove(&mut self, p: [f64; 2]) {
        let cell = self.cell(p);
        if let Some(bodies) = self.cells.get_mut(&cell)
            && let Some(i) = bodies.iter().position(|&q| q == p)
        {
            bodies.swap_remove(i);
        }
    }
}

impl Scenario {
    /// Whether a robot may start at `p`: inside the arena and more than a robot diameter from
    /// every obstacle.
    fn is_clear_start(&self, p: [f64; 2], obstacles: &[Obstacle]) -> bool {
        let a = &self.world.arena;
        (0..2).all(|i| (a.min[i]..=a.max[i]).contains(&p[i]))
            && obstacles
                .iter()
                .all(|o| o.signed_distance(p) > 2.0 * self.world.robot_radius)
    }

    /// Every robot's start for `seed`. The listed positions (physical targets, `[[leaders]]`,
    /// `[[followers]]`, `[[joins]]`) come first; then the spawned leaders and followers, each
    /// uniform in its `[[spawn]]` rectangle; then the leaders' jitter (`run.start_jitter`). A
    /// drawn position that is not a clear start ([`Scenario::is_clear_start`]) or lies within a
    /// robot diameter of a body placed before is drawn again, up to [`PLACEMENT_ATTEMPTS`]
    /// times (then the spawn keeps its last draw, the jitter its unmoved start, and
    /// [`Scenario::check_layout`] says what is wrong with them). The first draw keeps the keys
    /// of a placement without redraws.
    pub fn layout(&self, seed: u64) -> Layout {
        let obstacles = self.world.validate().unwrap_or_default();
        let mut taken = Occupancy::new(2.0 * self.world.robot_radius);
        let listed = (self
            .targets
            .iter()
            .filter(|t| t.physical)
            .map(|t| t.position))
        .chain(self.leaders.iter().map(|l| l.position))
        .chain(self.followers.iter().map(|f| f.position))
        .chain(self.joins.iter().map(|j| j.position));
        listed.for_each(|p| taken.place(p));
        let mut leaders: Vec<[f64; 2]> = self.leaders.iter().map(|l| l.position).collect();
        let spawned = self.spawned_by_entry(Role::Leader, seed, &obstacles, &mut taken);
        leaders.extend(spawned.into_iter().map(|(_, p)| p));
        let mut followers: Vec<[f64; 2]> = self.followers.iter().map(|f| f.position).collect();
        let spawned = self.spawned_by_entry(Role::Follower, seed, &obstacles, &mut taken);
        let follower_groups = spawned.iter().map(|&(g, _)| g).collect();
        followers.extend(spawned.into_iter().map(|(_, p)| p));
        let leaders = self.jittered(leaders, seed, &obstacles, &mut taken);
        Layout {
            leaders,
            followers,
            follower_groups,
        }
    }

    /// The robots of `role` placed by `[[spawn]]` for `seed`, each with the index of its entry
    /// (see [`Scenario::layout`]); each is added to `taken`.
    fn spawned_by_entry(
        &self,
        role: Role,
        seed: u64,
        obstacles: &[Obstacle],
        taken: &mut Occupancy,
    ) -> Vec<(usize, [f64; 2])> {
        let mut out = Vec::new();
        for (g, s) in self
            .spawn
            .iter()
            .enumerate()
            .filter(|(_, s)| s.role == role)
        {
            for i in 0..s.count as u64 {
                let place = |attempt: u64| {
                    let purpose = Purpose::Placement as u64;
                    let draw = |axis: u64| match attempt {
                        0 => unit(&[seed, purpose, g as u64, i, axis]),
                        _ => unit(&[seed, purpose, g as u64, i, axis, attempt]),
                    };
                    [
                        s.min[0] + (s.max[0] - s.min[0]) * draw(0),
                        s.min[1] + (s.max[1] - s.min[1]) * draw(1),
                    ]
                };
                let p = (0..PLACEMENT_ATTEMPTS)
                    .map(place)
                    .find(|&p| self.is_clear_start(p, obstacles) && taken.is_free(p))
                    .unwrap_or_else(|| place(PLACEMENT_ATTEMPTS - 1));
                taken.place(p);
                out.push((g, p));
            }
        }
        out
    }

    /// `starts` moved by up to `run.start_jitter` of the arena's extent on each axis, drawn from
    /// `seed` (see [`Scenario::layout`]); `taken` follows each move.
    fn jittered(
        &self,
        starts: Vec<[f64; 2]>,
        seed: u64,
        obstacles: &[Obstacle],
        taken: &mut Occupancy,
    ) -> Vec<[f64; 2]> {
        let j = self.run.start_jitter;
        if j == 0.0 {
            return starts;
        }
        let a = &self.world.arena;
        let extent = [a.max[0] - a.min[0], a.max[1] - a.min[1]];
        let purpose = Purpose::StartJitter as u64;
        let mut moved = Vec::with_capacity(starts.len());
        for (i, p) in starts.into_iter().enumerate() {
            taken.remove(p);
            let q = (0..PLACEMENT_ATTEMPTS)
                .map(|attempt| {
                    let d = |axis: u64| {
                        (2.0 * unit(&[seed, purpose, i as u64, attempt, axis]) - 1.0) * j
                    };
                    [p[0] + d(0) * extent[0], p[1] + d(1) * extent[1]]
                })
                .find(|&q| self.is_clear_start(q, obstacles) && taken.is_free(q))
                .unwrap_or(p);
            taken.place(q);
            moved.push(q);
        }
        moved
    }

    /// How many leaders take part over the run: those it starts with and the `[[joins]]`.
    pub fn leaders_over_the_run(&self) -> usize {
        self.team_size().0 + self.joins.len()
    }

    /// How many leaders and followers the run starts with (without the `[[joins]]`).
    pub fn team_size(&self) -> (usize, usize) {
        let spawned = |role| -> usize {
            (self.spawn.iter().filter(|s| s.role == role))
                .map(|s| s.count)
                .sum()
        };
        (
            self.leaders.len() + spawned(Role::Leader),
            self.followers.len() + spawned(Role::Follower),
        )
    }

    /// How many robots the run has: targets, leaders (joining ones included) and followers,
    /// spawned ones included; the ids are `0..` that.
    pub fn robot_count(&self) -> usize {
        let (leaders, followers) = self.team_size();
        self.targets.len() + leaders + self.joins.len() + followers
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn occupancy_finds_bodies_closer_than_a_diameter_across_cells() {
        let mut o = Occupancy::new(0.1);
        o.place([0.05, 0.05]);
        assert!(!o.is_free([0.12, 0.05]), "0.07 m away, in the next cell");
        assert!(o.is_free([0.16, 0.05]), "0.11 m away");
        o.remove([0.05, 0.05]);
        assert!(o.is_free([0.12, 0.05]));
    }
}

//! Where the robots start: the listed positions, the `[[spawn]]` groups drawn from the seed,
//! and the leaders' start jitter.

use broker_free_net::geometry::Obstacle;
use broker_free_net::message::Role;
use broker_free_net::seeded::{Purpose, unit};

use super::Scenario;

/// How many draws a start position gets before the last one is kept (see
/// [`Scenario::jittered`] and `[[spawn]]`).
const PLACEMENT_ATTEMPTS: u64 = 64;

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

    /// The robots of `role` placed by `[[spawn]]` for `seed`, each with the index of its entry:
    /// uniform in the entry's rectangle, a draw that is not a clear start
    /// ([`Scenario::is_clear_start`]) drawn again, up to [`PLACEMENT_ATTEMPTS`] times (then the
    /// last draw is kept, and [`Scenario::check_layout`] rejects it if no leader can reach it).
    pub(super) fn spawned_by_entry(
        &self,
        role: Role,
        seed: u64,
        obstacles: &[Obstacle],
    ) -> Vec<(usize, [f64; 2])> {
        let mut out = Vec::new();
        for (g, s) in self
            .spawn
            .iter()
            .enumerate()
            .filter(|(_, s)| s.role == role)
        {
            for i in 0..s.count as u64 {
                // The first attempt keeps the keys of a placement without redraws.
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
                    .find(|&p| self.is_clear_start(p, obstacles))
                    .unwrap_or_else(|| place(PLACEMENT_ATTEMPTS - 1));
                out.push((g, p));
            }
        }
        out
    }

    fn spawned(&self, role: Role, seed: u64) -> Vec<[f64; 2]> {
        let obstacles = self.world.validate().unwrap_or_default();
        let by_entry = self.spawned_by_entry(role, seed, &obstacles);
        by_entry.into_iter().map(|(_, p)| p).collect()
    }

    /// Every leader's initial position: the `[[leaders]]` entries, then the spawned ones.
    pub fn leader_positions(&self, seed: u64) -> Vec<[f64; 2]> {
        let mut v: Vec<[f64; 2]> = self.leaders.iter().map(|l| l.position).collect();
        v.extend(self.spawned(Role::Leader, seed));
        v
    }

    /// `starts` moved by up to `run.start_jitter` of the arena's extent on each axis, drawn from
    /// `seed`; a draw that is not a clear start ([`Scenario::is_clear_start`]) is drawn again (up
    /// to [`PLACEMENT_ATTEMPTS`] times, then the start is kept).
    pub fn jittered(&self, starts: Vec<[f64; 2]>, seed: u64) -> Vec<[f64; 2]> {
        let j = self.run.start_jitter;
        if j == 0.0 {
            return starts;
        }
        let obstacles = self.world.validate().unwrap_or_default();
        let a = &self.world.arena;
        let extent = [a.max[0] - a.min[0], a.max[1] - a.min[1]];
        let clear = |p: [f64; 2]| self.is_clear_start(p, &obstacles);
        let purpose = Purpose::StartJitter as u64;
        let moved = |(i, p): (usize, [f64; 2])| {
            (0..PLACEMENT_ATTEMPTS)
                .map(|attempt| {
                    let d = |axis: u64| {
                        (2.0 * unit(&[seed, purpose, i as u64, attempt, axis]) - 1.0) * j
                    };
                    [p[0] + d(0) * extent[0], p[1] + d(1) * extent[1]]
                })
                .find(|&q| clear(q))
                .unwrap_or(p)
        };
        starts.into_iter().enumerate().map(moved).collect()
    }

    /// Every follower's initial position: the `[[followers]]` entries, then the spawned ones.
    pub fn follower_positions(&self, seed: u64) -> Vec<[f64; 2]> {
        let mut v: Vec<[f64; 2]> = self.followers.iter().map(|f| f.position).collect();
        v.extend(self.spawned(Role::Follower, seed));
        v
    }
}

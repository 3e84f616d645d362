//! The checks a scenario passes before anything starts: every field in range, the team and its
//! graph consistent, every follower reachable. Each error names the file, the field and what
//! was expected.

use broker_free_net::geometry::{MAX_COORDINATE, Obstacle, within_reach};
use broker_free_net::graph::GraphError;
use broker_free_net::iceoryx::board::LIVES;
use broker_free_net::message::Role;
use broker_free_net::partition::Partitions;
use corral_agent::config::GrapeWeights;
use corral_world::config::WorldConfig;

use super::{MAX_ROBOTS, MAX_TICKS, MissionSection, Scenario};
use crate::input_error::InputError;

fn invalid(file: &str, field: impl Into<String>, message: impl Into<String>) -> InputError {
    InputError::Invalid {
        file: file.into(),
        field: field.into(),
        message: message.into(),
    }
}

/// `v` as written in a message: in scientific notation when plain digits would run to dozens.
fn readable(v: f64) -> String {
    if v == 0.0 || (1e-6..1e15).contains(&v.abs()) {
        v.to_string()
    } else {
        format!("{v:e}")
    }
}

/// Checks that `p` (the field `field`) is a point within reach of the origin.
fn point_in_range(file: &str, field: String, p: [f64; 2]) -> Result<(), InputError> {
    if within_reach(&p) {
        Ok(())
    } else {
        Err(invalid(
            file,
            field,
            format!("expected coordinates within ±{MAX_COORDINATE:e} m, got {p:?}"),
        ))
    }
}

impl Scenario {
    /// How many ticks of `world.dt` the run's duration rounds to (validated to be 1 to
    /// [`MAX_TICKS`]).
    pub(super) fn duration_ticks(&self) -> f64 {
        (self.run.duration_s / self.world.dt).round()
    }

    /// Checks every section and the team as a whole, in this order: the team's size, `[run]`,
    /// `[mission]`, `[world]`, the duration in ticks, `[agent]`, `[net.link]`, the targets, the
    /// leaders and spawn groups, the leaders' graph, the partitions, the followers, the joins,
    /// the restarts and faults. The first error found is returned.
    pub fn validate(&self, file: &str) -> Result<(), InputError> {
        // First, before anything is laid out: how many robots there are.
        self.check_team_size(file)?;
        self.check_run(file)?;
        self.mission.validate(file, self.run.duration_s)?;
        let obstacles = self.world.validate().map_err(|e| {
            invalid(
                file,
                e.field.clone(),
                format!("expected {}, got {}", e.expected, e.got),
            )
        })?;
        self.check_duration(file)?;
        self.check_agent(file)?;
        self.net
            .link
            .validate(self.robot_count())
            .map_err(|e| invalid(file, e.field, e.problem.to_string()))?;
        if let Some(flapping) = &self.net.flapping {
            flapping.check(self.world.dt).map_err(|e| {
                let (field, message) = e.split_once(": ").unwrap_or(("net.flapping", &e));
                invalid(file, field, message)
            })?;
            if !self.net.schedule.is_empty() {
                return Err(invalid(
                    file,
                    "net.flapping",
                    "expected either net.flapping or [[net.schedule]], not both",
                ));
            }
        }
        self.check_targets(file)?;
        self.check_leaders_and_spawn(file)?;
        self.check_leader_graph(file)?;
        self.check_partitions(file)?;
        self.check_heartbeat(file)?;
        self.check_target_relay(file)?;
        self.check_followers_and_joins(file, &obstacles)?;
        self.check_restarts_and_faults(file)
    }

    /// At most [`MAX_ROBOTS`] robots in all, counting every spawn group.
    fn check_team_size(&self, file: &str) -> Result<(), InputError> {
        let listed = self.targets.len() + self.leaders.len() + self.followers.len();
        let robots = (self.spawn.iter().map(|s| s.count))
            .try_fold(listed + self.joins.len(), usize::checked_add)
            .filter(|&n| n <= MAX_ROBOTS);
        if robots.is_none() {
            return Err(invalid(
                file,
                "spawn",
                format!(
                    "expected at most {MAX_ROBOTS} robots in all, counting every spawn[].count"
                ),
            ));
        }
        Ok(())
    }

    /// `[run]`'s fields.
    fn check_run(&self, file: &str) -> Result<(), InputError> {
        let r = &self.run;
        if !(r.duration_s.is_finite() && r.duration_s > 0.0) {
            return Err(invalid(
                file,
                "run.duration_s",
                format!("expected a finite number > 0, got {}", r.duration_s),
            ));
        }
        if !(r.formation_tolerance.is_finite() && r.formation_tolerance > 0.0) {
            return Err(invalid(
                file,
                "run.formation_tolerance",
                format!("expected > 0, got {}", r.formation_tolerance),
            ));
        }
        if !(r.settle_hold_s.is_finite() && r.settle_hold_s >= 0.0) {
            return Err(invalid(
                file,
                "run.settle_hold_s",
                format!("expected a finite time >= 0 s, got {}", r.settle_hold_s),
            ));
        }
        if !(r.hull_margin.is_finite() && r.hull_margin >= 0.0) {
            return Err(invalid(
                file,
                "run.hull_margin",
                format!("expected >= 0, got {}", r.hull_margin),
            ));
        }
        if r.trace_every == 0 {
            return Err(invalid(file, "run.trace_every", "expected >= 1, got 0"));
        }
        if !(r.start_jitter.is_finite() && (0.0..=0.5).contains(&r.start_jitter)) {
            return Err(invalid(
                file,
                "run.start_jitter",
                format!("expected a fraction in [0, 0.5], got {}", r.start_jitter),
            ));
        }
        Ok(())
    }

    /// The duration is 1 to [`MAX_TICKS`] ticks of `world.dt`.
    fn check_duration(&self, file: &str) -> Result<(), InputError> {
        let r = &self.run;
        let ticks = self.duration_ticks();
        if !(1.0..=MAX_TICKS as f64).contains(&ticks) {
            return Err(invalid(
                file,
                "run.duration_s",
                format!(
                    "expected 1 to {MAX_TICKS} ticks of world.dt = {} s, got {} s ({} ticks)",
                    readable(self.world.dt),
                    readable(r.duration_s),
                    readable(ticks)
                ),
            ));
        }
        Ok(())
    }

    /// `[agent]`: gains, avoidance, formation, GRAPE weights and ranges.
    fn check_agent(&self, file: &str) -> Result<(), InputError> {
        let a = &self.agent;
        a.gains
            .validate()
            .map_err(|e| invalid(file, "agent.gains", e.to_string()))?;
        a.avoidance
            .validate()
            .map_err(|e| invalid(file, "agent.avoidance", e.to_string()))?;
        a.formation
            .validate()
            .map_err(|e| invalid(file, "agent.formation", e.to_string()))?;
        check_weights(file, "agent.grape", &a.grape)?;
        for (field, v) in [
            ("agent.sensing_range", a.sensing_range),
            ("agent.heartbeat_timeout_s", a.heartbeat_timeout_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(
                    file,
                    field,
                    format!("expected a finite number > 0, got {v}"),
                ));
            }
        }
        Ok(())
    }

    /// At least one target, and every `[[targets]]` entry in range.
    fn check_targets(&self, file: &str) -> Result<(), InputError> {
        let a = &self.agent;
        if self.targets.is_empty() {
            return Err(invalid(
                file,
                "targets",
                "expected at least one [[targets]] entry",
            ));
        }
        if self.targets.len() >= u16::MAX as usize {
            return Err(invalid(file, "targets", "too many targets"));
        }
        for (i, t) in self.targets.iter().enumerate() {
            point_in_range(file, format!("targets[{i}].position"), t.position)?;
            if !(t.importance.is_finite() && t.importance > 0.0) {
                return Err(invalid(
                    file,
                    format!("targets[{i}].importance"),
                    format!("expected > 0, got {}", t.importance),
                ));
            }
            if !(t.depart_s.is_finite() && t.depart_s >= 0.0) {
                return Err(invalid(
                    file,
                    format!("targets[{i}].depart_s"),
                    format!("expected a finite time >= 0, got {}", t.depart_s),
                ));
            }
            t.behaviour
                .validate(a.gains.target_speed_bound)
                .map_err(|e| invalid(file, format!("targets[{i}].behaviour"), e.to_string()))?;
            if let Some(f) = &t.formation {
                f.validate()
                    .map_err(|e| invalid(file, format!("targets[{i}].formation"), e.to_string()))?;
            }
        }
        Ok(())
    }

    /// Every `[[leaders]]` entry and `[[spawn]]` group in range, the groups inside the arena.
    fn check_leaders_and_spawn(&self, file: &str) -> Result<(), InputError> {
        for (i, l) in self.leaders.iter().enumerate() {
            point_in_range(file, format!("leaders[{i}].position"), l.position)?;
            if let Some(w) = &l.grape {
                check_weights(file, &format!("leaders[{i}].grape"), w)?;
            }
        }
        for (i, s) in self.spawn.iter().enumerate() {
            point_in_range(file, format!("spawn[{i}].min"), s.min)?;
            point_in_range(file, format!("spawn[{i}].max"), s.max)?;
            if s.role == Role::Target {
                return Err(invalid(
                    file,
                    format!("spawn[{i}].role"),
                    "expected \"leader\" or \"follower\"",
                ));
            }
            if s.min[0] > s.max[0] || s.min[1] > s.max[1] {
                return Err(invalid(
                    file,
                    format!("spawn[{i}]"),
                    "expected min <= max on both axes",
                ));
            }
            let a = &self.world.arena;
            if (0..2).any(|k| s.min[k] < a.min[k] || s.max[k] > a.max[k]) {
                return Err(invalid(
                    file,
                    format!("spawn[{i}]"),
                    format!(
                        "expected a rectangle inside world.arena {:?}..{:?}, got {:?}..{:?}",
                        a.min, a.max, s.min, s.max
                    ),
                ));
            }
        }
        Ok(())
    }

    /// At least one leader, and a graph (with its schedule) that connects them all.
    fn check_leader_graph(&self, file: &str) -> Result<(), InputError> {
        let leaders = self.team_size().0;
        if leaders == 0 {
            return Err(invalid(file, "leaders", "expected at least one leader"));
        }
        let schedule = self
            .net
            .topology()
            .compile(leaders + self.joins.len(), self.world.dt)
            .map_err(|e| invalid(file, "net.graph", e.to_string()))?;
        if let Some(leader) = schedule.unreachable_node() {
            return Err(invalid(
                file,
                "net.graph",
                format!(
                    "expected edges that connect every leader, alone or together with those of \
                     net.schedule (GRAPE agrees on one partition only over a connected graph): \
                     no path joins leader {leader} to leader 0"
                ),
            ));
        }
        Ok(())
    }

    /// Every `[[followers]]` and `[[joins]]` entry reachable, the joins inside the run.
    fn check_followers_and_joins(
        &self,
        file: &str,
        obstacles: &[Obstacle],
    ) -> Result<(), InputError> {
        let r = &self.run;
        for (i, f) in self.followers.iter().enumerate() {
            point_in_range(file, format!("followers[{i}].position"), f.position)?;
            check_reachable(
                file,
                &format!("followers[{i}]"),
                f.position,
                obstacles,
                &self.world,
            )?;
        }
        for (i, j) in self.joins.iter().enumerate() {
            // A robot must join before the run ends: one that never enters has no position.
            if !(j.t.is_finite() && (0.0..r.duration_s).contains(&j.t)) {
                let got = format!("expected a time in [0, {}) s, got {}", r.duration_s, j.t);
                return Err(invalid(file, format!("joins[{i}].t"), got));
            }
            point_in_range(file, format!("joins[{i}].position"), j.position)?;
            check_reachable(
                file,
                &format!("joins[{i}]"),
                j.position,
                obstacles,
                &self.world,
            )?;
            if let Some(w) = &j.grape {
                check_weights(file, &format!("joins[{i}].grape"), w)?;
            }
        }
        Ok(())
    }

    /// Every `[[net.partitions]]` entry (see [`Partitions::compile`]) over the run's robots,
    /// joiners included.
    fn check_partitions(&self, file: &str) -> Result<(), InputError> {
        Partitions::compile(&self.net.partitions, self.robot_count(), self.world.dt)
            .map(drop)
            .map_err(
                |GraphError::Invalid {
                     field,
                     expected,
                     got,
                 }| invalid(file, field, format!("expected {expected}, got {got}")),
            )
    }

    /// Every restart follows a fault of its robot, within the lives a robot has, and every
    /// fault names a robot of the team within the run.
    fn check_restarts_and_faults(&self, file: &str) -> Result<(), InputError> {
        let r = &self.run;
        let robots = self.robot_count();
        for (i, s) in self.restarts.iter().enumerate() {
            let killed_before = self.faults.iter().any(|f| f.robot == s.robot && f.t < s.t);
            if !killed_before {
                let got = format!(
                    "expected a robot killed by an earlier [[faults]] entry, got robot {} at {} s",
                    s.robot, s.t
                );
                return Err(invalid(file, format!("restarts[{i}]"), got));
            }
            if !(s.t.is_finite() && s.t <= r.duration_s) {
                let got = format!("expected a time in [0, {}] s, got {}", r.duration_s, s.t);
                return Err(invalid(file, format!("restarts[{i}].t"), got));
            }
            let starts = 1 + self.restarts[..=i]
                .iter()
                .filter(|o| o.robot == s.robot)
                .count();
            if starts > LIVES {
                let got = format!(
                    "expected at most {} restarts of one robot, got a restart number {} of robot {}",
                    LIVES - 1,
                    starts - 1,
                    s.robot
                );
                return Err(invalid(file, format!("restarts[{i}]"), got));
            }
        }
        for (i, f) in self.faults.iter().enumerate() {
            if f.robot as usize >= robots {
                let got = format!("expected a robot id below {robots}, got {}", f.robot);
                return Err(invalid(file, format!("faults[{i}].robot"), got));
            }
            if !(f.t.is_finite() && (0.0..=r.duration_s).contains(&f.t)) {
                let got = format!("expected a time in [0, {}] s, got {}", r.duration_s, f.t);
                return Err(invalid(file, format!("faults[{i}].t"), got));
            }
        }
        Ok(())
    }

    /// The part of validation that depends on the run's seed: every follower that `[[spawn]]`
    /// places for `seed` must be reachable by a leader (the `[[followers]]` entries are checked
    /// by [`Scenario::validate`]), and no two robots may start within a robot diameter of each
    /// other ([`Scenario::check_spacing`]).
    pub fn check_layout(&self, file: &str, seed: u64) -> Result<(), InputError> {
        let obstacles = self
            .world
            .validate()
            .map_err(|e| invalid(file, "world", e.to_string()))?;
        let layout = self.layout(seed);
        let spawned = layout.followers[self.followers.len()..].iter();
        for (&g, &p) in layout.follower_groups.iter().zip(spawned) {
            check_reachable(file, &format!("spawn[{g}]"), p, &obstacles, &self.world).map_err(
                |e| match e {
                    InputError::Invalid {
                        file,
                        field,
                        message,
                    } => invalid(&file, field, format!("{message} (placed with seed {seed})")),
                    other => other,
                },
            )?;
        }
        self.check_spacing(file, seed, &layout)
    }
}

impl MissionSection {
    fn validate(&self, file: &str, duration_s: f64) -> Result<(), InputError> {
        let positive = |field: &str, v: Option<f64>| match v {
            Some(v) if !(v.is_finite() && v > 0.0) => Err(invalid(
                file,
                format!("mission.{field}"),
                format!("expected a finite distance > 0, got {v}"),
            )),
            _ => Ok(()),
        };
        positive("detection_radius", self.detection_radius)?;
        positive("merge_distance", self.merge_distance)?;
        if let Some(h) = &self.home {
            point_in_range(file, "mission.home.position".into(), h.position)?;
            positive("home.radius", Some(h.radius))?;
        }
        if let Some(t) = self
            .snapshots
            .iter()
            .find(|t| !(t.is_finite() && (0.0..=duration_s).contains(*t)))
        {
            return Err(invalid(
                file,
                "mission.snapshots",
                format!("expected times in [0, {duration_s}] s, got {t}"),
            ));
        }
        Ok(())
    }
}

fn check_weights(file: &str, field: &str, w: &GrapeWeights) -> Result<(), InputError> {
    for (name, v) in [("w_r", w.w_r), ("w_d", w.w_d)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(invalid(
                file,
                format!("{field}.{name}"),
                format!("expected a finite number > 0, got {v}"),
            ));
        }
    }
    Ok(())
}

/// A follower no leader can ever reach: outside the arena or inside an obstacle.
fn check_reachable(
    file: &str,
    field: &str,
    p: [f64; 2],
    obstacles: &[Obstacle],
    world: &WorldConfig,
) -> Result<(), InputError> {
    let a = &world.arena;
    if p[0] < a.min[0] || p[0] > a.max[0] || p[1] < a.min[1] || p[1] > a.max[1] {
        return Err(invalid(
            file,
            format!("{field}.position"),
            format!(
                "no leader can ever reach a follower at {p:?}: it is outside the arena {:?}..{:?}",
                a.min, a.max
            ),
        ));
    }
    if let Some(k) = obstacles
        .iter()
        .position(|o| o.signed_distance(p) < world.robot_radius)
    {
        return Err(invalid(
            file,
            format!("{field}.position"),
            format!(
                "no leader can ever reach a follower at {p:?}: it lies inside world.obstacles[{k}]"
            ),
        ));
    }
    Ok(())
}

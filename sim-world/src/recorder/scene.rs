//! The `/scene` channel's picture of the arena: robots coloured by role and cluster, target
//! labels, obstacle and arena outlines, and each cluster's hull.

use broker_free_net::geometry::ObstacleShape;
use broker_free_net::localization::Localization;
use broker_free_net::message::{ControlMsg, Role};

use super::SceneInfo;
use super::foxglove::{Color, Entity, KeyValue, Line, Pose, SceneUpdate, Sphere, Text, Time, Vec3};
use crate::hull::convex_hull;

/// Points on the outline of a circular obstacle.
const CIRCLE_SEGMENTS: usize = 48;

const TARGET: Color = Color::rgb(0.9, 0.15, 0.15);
const FOLLOWER: Color = Color::rgb(0.2, 0.8, 0.3);
const STOPPED: Color = Color::rgb(0.45, 0.45, 0.45);
const UNCLUSTERED: Color = Color::rgb(0.92, 0.92, 0.92);
const OBSTACLE: Color = Color::rgb(0.8, 0.75, 0.65);
const ARENA: Color = Color::rgb(0.55, 0.55, 0.6);
/// Cluster k's leaders and hull are drawn in `PALETTE[k % 8]`.
const PALETTE: [Color; 8] = [
    Color::rgb(0.25, 0.45, 0.95),
    Color::rgb(1.0, 0.6, 0.1),
    Color::rgb(0.6, 0.3, 0.9),
    Color::rgb(0.1, 0.8, 0.9),
    Color::rgb(0.95, 0.3, 0.75),
    Color::rgb(0.95, 0.9, 0.2),
    Color::rgb(0.6, 0.4, 0.2),
    Color::rgb(0.1, 0.55, 0.5),
];

/// What the scene draws, with the static outlines computed once.
pub(super) struct Scene {
    pub(super) roles: Vec<Role>,
    robot_radius: f64,
    targets: usize,
    outlines: Vec<Outline>,
}

/// A static closed outline: the arena or an obstacle.
struct Outline {
    id: String,
    color: Color,
    points: Vec<[f64; 2]>,
}

impl Scene {
    pub(super) fn new(info: SceneInfo) -> Scene {
        let [x0, y0] = info.arena.min;
        let [x1, y1] = info.arena.max;
        let arena = Outline {
            id: "arena".into(),
            color: ARENA,
            points: vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]],
        };
        let obstacles = info.obstacles.iter().enumerate().map(|(i, o)| Outline {
            id: format!("obstacle/{i}"),
            color: OBSTACLE,
            points: outline(o),
        });
        Scene {
            targets: info.roles.iter().filter(|r| **r == Role::Target).count(),
            roles: info.roles,
            robot_radius: info.robot_radius,
            outlines: std::iter::once(arena).chain(obstacles).collect(),
        }
    }

    /// One entity per robot, per cluster hull, per obstacle and the arena.
    pub(super) fn update(
        &self,
        loc: &Localization,
        answers: &[Option<ControlMsg>],
        stamp: Time,
    ) -> SceneUpdate {
        // A rescuer that has not joined yet is nowhere (NaN) and not drawn.
        let robots = (0..self.roles.len())
            .filter(|&id| loc.positions[id].iter().all(|v| v.is_finite()))
            .map(|id| self.robot(id, loc, answers[id].as_ref(), stamp));
        let hulls = self
            .hull_members(loc, answers)
            .into_iter()
            .enumerate()
            .map(|(k, members)| hull(k, &members, stamp));
        let outlines = self.outlines.iter().map(|o| {
            let mut entity = Entity::new(stamp, o.id.clone());
            entity.lines.push(Line::closed(&o.points, o.color));
            entity
        });
        SceneUpdate {
            deletions: [],
            entities: robots.chain(hulls).chain(outlines).collect(),
        }
    }

    /// The cluster index a robot reports, if it is a target of this run.
    fn cluster(&self, answer: Option<&ControlMsg>) -> Option<usize> {
        let k = answer?.cluster;
        usize::try_from(k).ok().filter(|&k| k < self.targets)
    }

    fn robot(
        &self,
        id: usize,
        loc: &Localization,
        answer: Option<&ControlMsg>,
        stamp: Time,
    ) -> Entity {
        let role = self.roles[id];
        let cluster = self.cluster(answer);
        let color = match (loc.stopped[id], role, cluster) {
            (true, _, _) => STOPPED,
            (_, Role::Target, _) => TARGET,
            (_, Role::Follower, _) => FOLLOWER,
            (_, Role::Leader, Some(k)) => PALETTE[k % PALETTE.len()],
            (_, Role::Leader, None) => UNCLUSTERED,
        };
        let p = loc.positions[id];
        let diameter = 2.0 * self.robot_radius;
        let mut entity = Entity::new(stamp, format!("robot/{id}"));
        entity.metadata = vec![
            KeyValue::new("role", role.name().to_string()),
            KeyValue::new("cluster", cluster.map_or("none".into(), |k| k.to_string())),
        ];
        entity.spheres.push(Sphere {
            pose: Pose::at(p),
            size: Vec3::new(diameter, diameter, diameter),
            color,
        });
        if role == Role::Target {
            entity.texts.push(Text::label(
                [p[0], p[1] + 2.0 * diameter],
                format!("target {id}"),
            ));
        }
        entity
    }

    /// The positions of each cluster's live leaders, one list per target.
    fn hull_members(
        &self,
        loc: &Localization,
        answers: &[Option<ControlMsg>],
    ) -> Vec<Vec<[f64; 2]>> {
        let mut members = vec![Vec::new(); self.targets];
        for (id, role) in self.roles.iter().enumerate() {
            if *role != Role::Leader || loc.stopped[id] {
                continue;
            }
            if let Some(k) = self.cluster(answers[id].as_ref()) {
                members[k].push(loc.positions[id]);
            }
        }
        members
    }
}

/// Cluster `k`'s hull: the convex hull of its live leaders as a line loop (none for fewer than
/// two leaders).
fn hull(k: usize, members: &[[f64; 2]], stamp: Time) -> Entity {
    let mut entity = Entity::new(stamp, format!("hull/{k}"));
    let points = convex_hull(members);
    if points.len() >= 2 {
        entity
            .lines
            .push(Line::closed(&points, PALETTE[k % PALETTE.len()]));
    }
    entity
}

/// The outline of an obstacle: a polygon through its boundary.
fn outline(shape: &ObstacleShape) -> Vec<[f64; 2]> {
    match shape {
        ObstacleShape::Circle { center, radius } => (0..CIRCLE_SEGMENTS)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / CIRCLE_SEGMENTS as f64;
                [center[0] + radius * a.cos(), center[1] + radius * a.sin()]
            })
            .collect(),
        ObstacleShape::Box {
            center: [x, y],
            half_extents: [hx, hy],
        } => vec![
            [x - hx, y - hy],
            [x + hx, y - hy],
            [x + hx, y + hy],
            [x - hx, y + hy],
        ],
        ObstacleShape::Polygon { points } => convex_hull(points),
    }
}

//! The world's section of a scenario, `[world]`.

use broker_free_net::geometry::{Obstacle, ObstacleShape, within_reach};
use serde::{Deserialize, Serialize};

/// The arena: an axis-aligned rectangle (m).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arena {
    /// Lower-left corner (m).
    pub min: [f64; 2],
    /// Upper-right corner (m).
    pub max: [f64; 2],
}

/// `[world]`: time step, actuator limit, arena, bodies and obstacles.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldConfig {
    /// Simulation step dt (s). Default 0.01.
    #[serde(default = "default_dt")]
    pub dt: f64,
    /// Actuator limit σ_max (m/s): every control is saturated to this norm. Default 1.0.
    #[serde(default = "default_actuator_limit")]
    pub actuator_limit: f64,
    /// Radius of every robot's body (m); two robots closer than twice this collide. Default 0.05.
    #[serde(default = "default_robot_radius")]
    pub robot_radius: f64,
    /// The arena; robots are not confined to it, it bounds placement and plots.
    #[serde(default = "default_arena")]
    pub arena: Arena,
    /// Static obstacles: `{ kind = "circle", center, radius }`, `{ kind = "box", center,
    /// half_extents }` or `{ kind = "polygon", points }`.
    #[serde(default)]
    pub obstacles: Vec<ObstacleShape>,
}

fn default_dt() -> f64 {
    0.01
}
fn default_actuator_limit() -> f64 {
    1.0
}
fn default_robot_radius() -> f64 {
    0.05
}
fn default_arena() -> Arena {
    Arena {
        min: [-10.0, -10.0],
        max: [10.0, 10.0],
    }
}

impl Default for WorldConfig {
    fn default() -> Self {
        WorldConfig {
            dt: default_dt(),
            actuator_limit: default_actuator_limit(),
            robot_radius: default_robot_radius(),
            arena: default_arena(),
            obstacles: Vec::new(),
        }
    }
}

/// A field of `[world]` that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: expected {expected}, got {got}")]
pub struct WorldConfigError {
    /// The field's path, e.g. `world.dt`.
    pub field: String,
    /// What the field must be.
    pub expected: &'static str,
    /// What it was.
    pub got: String,
}

/// The longest time step (s): a tick is also a wall-clock period and deadline, and a step this
/// long is already far outside what the control laws are discretized for.
const MAX_DT: f64 = 10.0;

fn positive(field: &str, v: f64) -> Result<(), WorldConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(WorldConfigError {
            field: field.to_string(),
            expected: "a finite number > 0",
            got: v.to_string(),
        })
    }
}

impl WorldConfig {
    /// Checks every field and builds the obstacles' geometry.
    pub fn validate(&self) -> Result<Vec<Obstacle>, WorldConfigError> {
        positive("world.dt", self.dt)?;
        if self.dt > MAX_DT {
            return Err(WorldConfigError {
                field: "world.dt".into(),
                expected: "a time step of at most 10 s",
                got: self.dt.to_string(),
            });
        }
        positive("world.actuator_limit", self.actuator_limit)?;
        positive("world.robot_radius", self.robot_radius)?;
        let a = &self.arena;
        let within = within_reach(&a.min) && within_reach(&a.max);
        if !within || a.min[0] >= a.max[0] || a.min[1] >= a.max[1] {
            return Err(WorldConfigError {
                field: "world.arena".into(),
                expected: "min < max on both axes, every coordinate within ±1e7 m",
                got: format!("min {:?}, max {:?}", a.min, a.max),
            });
        }
        self.obstacles
            .iter()
            .enumerate()
            .map(|(i, shape)| {
                Obstacle::new(shape.clone()).map_err(|e| WorldConfigError {
                    field: format!("world.obstacles[{i}]"),
                    expected: "a valid circle, box or convex polygon",
                    got: e.to_string(),
                })
            })
            .collect()
    }
}

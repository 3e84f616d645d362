//! Single-integrator motion, x_i' = u_i with ‖u_i‖ ≤ σ_max (eq. 1), integrated in robot-id order.

use broker_free_net::localization::Localization;
use broker_free_net::message::Role;

use crate::config::WorldConfig;
use crate::events::Event;

/// One body of a run as it starts.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BodySpec {
    /// What the robot does.
    pub role: Role,
    /// Where it starts (m).
    pub position: [f64; 2],
    /// Whether it has a physical body: a virtual target has none, robots pass through it and
    /// safety metrics ignore it.
    pub solid: bool,
    /// A rescuer that joins mid-run: until then it is nowhere (its position is NaN, which every
    /// spatial query leaves out) and stopped.
    #[serde(default)]
    pub joins_later: bool,
}

/// The bodies of a run and how they move.
#[derive(Clone, Debug)]
pub struct World {
    dt: f64,
    actuator_limit: f64,
    roles: Vec<Role>,
    localization: Localization,
}

/// What the world did with one robot's control in one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Applied {
    /// The (saturated) control moved the robot.
    Moved,
    /// The robot has stopped or did not answer: it holds still.
    Held,
    /// The control was NaN or infinite: rejected, the robot holds still.
    Rejected,
}

impl World {
    /// A world of `bodies` indexed by robot id.
    pub fn new(config: &WorldConfig, bodies: &[BodySpec]) -> World {
        World {
            dt: config.dt,
            actuator_limit: config.actuator_limit,
            roles: bodies.iter().map(|b| b.role).collect(),
            localization: Localization {
                tick: 0,
                positions: bodies
                    .iter()
                    .map(|b| {
                        if b.joins_later {
                            [f64::NAN; 2]
                        } else {
                            b.position
                        }
                    })
                    .collect(),
                stopped: bodies.iter().map(|b| b.joins_later).collect(),
            },
        }
    }

    /// Whether `robot` is in the arena (it has not yet joined otherwise).
    pub fn is_present(&self, robot: usize) -> bool {
        self.localization
            .positions
            .get(robot)
            .is_some_and(|p| p[0].is_finite() && p[1].is_finite())
    }

    /// What the overhead camera sees now.
    pub fn localization(&self) -> &Localization {
        &self.localization
    }

    /// The role of each body.
    pub fn roles(&self) -> &[Role] {
        &self.roles
    }

    /// Stops `robot` for good: it stays where it is, an obstacle for the others.
    pub fn stop(&mut self, robot: usize) {
        if let Some(s) = self.localization.stopped.get_mut(robot) {
            *s = true;
        }
    }

    /// Lets `robot` move again: a joining rescuer enters the arena at `at`, a restarted one
    /// (`at = None`) goes on from where it stopped.
    pub fn start(&mut self, robot: usize, at: Option<[f64; 2]>) {
        if let Some(s) = self.localization.stopped.get_mut(robot) {
            *s = false;
        }
        if let (Some(p), Some(at)) = (self.localization.positions.get_mut(robot), at) {
            *p = at;
        }
    }

    /// Applies one control per robot (`None`: no answer this tick), saturated to σ_max, and
    /// advances the clock by dt. Rejected controls are reported in `events`.
    pub fn step(&mut self, controls: &[Option<[f64; 2]>], events: &mut Vec<Event>) {
        let t = self.localization.tick as f64 * self.dt;
        for id in 0..self.roles.len() {
            let u = controls.get(id).copied().flatten();
            if self.apply(id, u) == Applied::Rejected {
                events.push(
                    Event::new(t, "rejected_control", Some(id as u32))
                        .with_detail(format!("non-finite control {u:?}")),
                );
            }
        }
        self.localization.tick += 1;
    }

    fn apply(&mut self, id: usize, u: Option<[f64; 2]>) -> Applied {
        let Some(u) = u else { return Applied::Held };
        if self.localization.stopped[id] {
            return Applied::Held;
        }
        if !(u[0].is_finite() && u[1].is_finite()) {
            return Applied::Rejected;
        }
        let norm = (u[0] * u[0] + u[1] * u[1]).sqrt();
        let scale = if norm > self.actuator_limit {
            self.actuator_limit / norm
        } else {
            1.0
        };
        let p = &mut self.localization.positions[id];
        p[0] += self.dt * scale * u[0];
        p[1] += self.dt * scale * u[1];
        Applied::Moved
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saturates_rejects_and_holds() {
        let cfg = WorldConfig {
            dt: 0.1,
            actuator_limit: 1.0,
            ..WorldConfig::default()
        };
        let body = BodySpec {
            role: Role::Leader,
            position: [0.0, 0.0],
            solid: true,
            joins_later: false,
        };
        let mut w = World::new(&cfg, &[body; 3]);
        w.stop(2);
        let mut events = Vec::new();
        w.step(
            &[Some([3.0, 4.0]), Some([f64::NAN, 0.0]), Some([1.0, 0.0])],
            &mut events,
        );
        let p = &w.localization().positions;
        assert!((p[0][0] - 0.06).abs() < 1e-12 && (p[0][1] - 0.08).abs() < 1e-12);
        assert_eq!(p[1], [0.0, 0.0]);
        assert_eq!(p[2], [0.0, 0.0]);
        assert_eq!(events.len(), 1);
        assert_eq!(events[0].kind, "rejected_control");
        assert_eq!(w.localization().tick, 1);
    }
}

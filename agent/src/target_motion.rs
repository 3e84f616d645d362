//! How a target (an explorer of the search-and-rescue case study) moves: standing still, along
//! waypoints, around a circle, or sweeping a rectangle. Theorems 2 and 3 hold for targets whose
//! speed stays below the bound σ that the leaders' robust gain μ exceeds, so every behaviour has a
//! speed that `validate` checks against that bound, and `TargetMotion::velocity` never exceeds it.

use broker_free_net::geometry::within_reach;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::laws::{saturate, unit_or_zero};

/// The most lanes a lawnmower search may have (a million lanes at 0.1 m cover 100 km).
pub const MAX_LANES: usize = 1_000_000;

/// A target's path, as written in a target's `behaviour`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TargetBehaviour {
    /// The target stays where it is (`kind = "static"`). A variant without fields rather than a
    /// unit variant, so that a stray field next to the tag is rejected like everywhere else.
    Static {},
    /// Straight lines through `points` in order at `speed`; with `repeat`, back to the first
    /// point after the last, forever.
    Waypoints {
        /// The waypoints (m); at least one.
        points: Vec<[f64; 2]>,
        /// Speed along the path (m/s), at most the targets' speed bound σ.
        speed: f64,
        /// Start over after the last point instead of stopping there.
        #[serde(default)]
        repeat: bool,
    },
    /// Counter-clockwise around a circle at `speed`, first heading for the circle if off it.
    Circle {
        /// Centre (m).
        center: [f64; 2],
        /// Radius (m), > 0.
        radius: f64,
        /// Speed (m/s), at most σ.
        speed: f64,
    },
    /// A boustrophedon search of the rectangle [min, max]: lanes along x from `min.y` up,
    /// `lane_spacing` apart (the last lane on `max.y`), alternating direction, starting at `min`.
    Lawnmower {
        /// Lower-left corner (m).
        min: [f64; 2],
        /// Upper-right corner (m), > `min` in both coordinates.
        max: [f64; 2],
        /// Distance between lanes (m), > 0.
        lane_spacing: f64,
        /// Speed (m/s), at most σ.
        speed: f64,
        /// Start over at the first lane after the last instead of stopping there.
        #[serde(default)]
        repeat: bool,
    },
}

/// Why a target behaviour is rejected. Messages name the field inside the behaviour; the caller
/// says which target's behaviour it was.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TargetMotionError {
    /// A number is NaN or beyond [`MAX_COORDINATE`](broker_free_net::geometry::MAX_COORDINATE).
    #[error("{field} must be a number within ±1e7 (m or m/s)")]
    OutOfReach {
        /// The field's name inside the behaviour.
        field: &'static str,
    },
    /// A value that must be strictly positive is not.
    #[error("{field} must be greater than 0, got {value}")]
    NotPositive {
        /// The field's name inside the behaviour.
        field: &'static str,
        /// The value found.
        value: f64,
    },
    /// The speed is negative.
    #[error("speed must not be negative, got {0}")]
    NegativeSpeed(f64),
    /// The speed exceeds the bound the theorems assume.
    #[error(
        "speed ({speed}) must not exceed agent.gains.target_speed_bound ({bound}): \
         Theorems 2 and 3 assume the targets move no faster than that"
    )]
    TooFast {
        /// The behaviour's speed.
        speed: f64,
        /// σ, the targets' speed bound.
        bound: f64,
    },
    /// A lawnmower rectangle that would take more lanes than a run can sweep.
    #[error("lane_spacing must give at most {MAX_LANES} lanes across the rectangle, got {lanes}")]
    TooManyLanes {
        /// The rectangle's height over the lane spacing.
        lanes: f64,
    },
    /// A waypoint path without points.
    #[error("points must list at least one waypoint")]
    NoWaypoints,
    /// A lawnmower rectangle whose `max` is not above `min` in both coordinates.
    #[error("max {max:?} must be greater than min {min:?} in x and y")]
    EmptyRectangle {
        /// The lower corner given.
        min: [f64; 2],
        /// The upper corner given.
        max: [f64; 2],
    },
}

impl TargetBehaviour {
    /// Checks the behaviour: numbers within ±[`MAX_COORDINATE`](broker_free_net::geometry::MAX_COORDINATE), sizes > 0, and 0 ≤ speed ≤ `target_speed_bound`
    /// (σ of Theorems 2 and 3).
    pub fn validate(&self, target_speed_bound: f64) -> Result<(), TargetMotionError> {
        let in_reach = |field: &'static str, values: &[f64]| {
            if within_reach(values) {
                Ok(())
            } else {
                Err(TargetMotionError::OutOfReach { field })
            }
        };
        let positive = |field: &'static str, value: f64| {
            in_reach(field, &[value])?;
            if value > 0.0 {
                Ok(())
            } else {
                Err(TargetMotionError::NotPositive { field, value })
            }
        };
        let speed = match self {
            TargetBehaviour::Static {} => return Ok(()),
            TargetBehaviour::Waypoints { points, speed, .. } => {
                if points.is_empty() {
                    return Err(TargetMotionError::NoWaypoints);
                }
                in_reach("points", points.as_flattened())?;
                *speed
            }
            TargetBehaviour::Circle {
                center,
                radius,
                speed,
            } => {
                in_reach("center", center)?;
                positive("radius", *radius)?;
                *speed
            }
            TargetBehaviour::Lawnmower {
                min,
                max,
                lane_spacing,
                speed,
                ..
            } => {
                in_reach("min", min)?;
                in_reach("max", max)?;
                if !(max[0] > min[0] && max[1] > min[1]) {
                    return Err(TargetMotionError::EmptyRectangle {
                        min: *min,
                        max: *max,
                    });
                }
                positive("lane_spacing", *lane_spacing)?;
                let lanes = (max[1] - min[1]) / lane_spacing;
                if !lanes.is_finite() || lanes > MAX_LANES as f64 {
                    return Err(TargetMotionError::TooManyLanes { lanes });
                }
                *speed
            }
        };
        in_reach("speed", &[speed])?;
        if speed < 0.0 {
            return Err(TargetMotionError::NegativeSpeed(speed));
        }
        if speed > target_speed_bound {
            return Err(TargetMotionError::TooFast {
                speed,
                bound: target_speed_bound,
            });
        }
        Ok(())
    }
}

/// A target's motion at run time: its behaviour and how far along its path it is.
#[derive(Clone, Debug, PartialEq)]
pub struct TargetMotion {
    behaviour: TargetBehaviour,
    next_waypoint: usize,
}

impl TargetMotion {
    /// Starts `behaviour` from its beginning (the first waypoint or lane).
    pub fn new(behaviour: TargetBehaviour) -> Self {
        TargetMotion {
            behaviour,
            next_waypoint: 0,
        }
    }

    /// The index of the waypoint the target is heading for (for paths; 0 otherwise). A finished
    /// path reports its number of waypoints.
    pub fn next_waypoint(&self) -> usize {
        self.next_waypoint
    }

    /// The target's velocity u_k for the next step of `dt` seconds from `position`.
    ///
    /// ‖u_k‖ never exceeds the behaviour's speed. On a path, a waypoint within one step is
    /// landed on exactly (u_k = (waypoint − position)/dt, never beyond it) and counts as
    /// reached. A `dt` that is not a positive number gives zero.
    pub fn velocity(&mut self, position: Vector2<f64>, dt: f64) -> Vector2<f64> {
        if !(dt > 0.0 && dt.is_finite()) {
            return Vector2::zeros();
        }
        match &self.behaviour {
            TargetBehaviour::Static {} => Vector2::zeros(),
            TargetBehaviour::Circle {
                center,
                radius,
                speed,
            } => circle_velocity(
                position - Vector2::new(center[0], center[1]),
                *radius,
                *speed,
                dt,
            ),
            TargetBehaviour::Waypoints {
                points,
                speed,
                repeat,
            } => {
                let (speed, repeat) = (*speed, *repeat);
                let waypoint = |k: usize| points.get(k).map(|p| Vector2::new(p[0], p[1]));
                follow(
                    &mut self.next_waypoint,
                    points.len(),
                    repeat,
                    waypoint,
                    position,
                    speed,
                    dt,
                )
            }
            TargetBehaviour::Lawnmower {
                min,
                max,
                lane_spacing,
                speed,
                repeat,
            } => {
                let sweep = Sweep::new(*min, *max, *lane_spacing);
                let (speed, repeat) = (*speed, *repeat);
                follow(
                    &mut self.next_waypoint,
                    sweep.len(),
                    repeat,
                    |k| sweep.waypoint(k),
                    position,
                    speed,
                    dt,
                )
            }
        }
    }
}

/// One step along a path of `len` waypoints given by `waypoint`, heading for `*next`.
fn follow(
    next: &mut usize,
    len: usize,
    repeat: bool,
    waypoint: impl Fn(usize) -> Option<Vector2<f64>>,
    position: Vector2<f64>,
    speed: f64,
    dt: f64,
) -> Vector2<f64> {
    if repeat && *next >= len {
        *next = 0;
    }
    let Some(goal) = waypoint(*next) else {
        return Vector2::zeros();
    };
    let step = speed.max(0.0) * dt;
    let to_goal = goal - position;
    if to_goal.norm() <= step {
        *next += 1;
        to_goal / dt
    } else {
        unit_or_zero(to_goal) * speed
    }
}

/// Counter-clockwise motion on the circle of `radius` about the origin of `offset` (the target's
/// position relative to the centre): the radial error is removed as fast as the speed allows (in
/// one step if it is small) and the rest of the speed goes along the tangent.
fn circle_velocity(offset: Vector2<f64>, radius: f64, speed: f64, dt: f64) -> Vector2<f64> {
    let speed = speed.max(0.0);
    let r = offset.norm();
    let radial = if r > 0.0 {
        unit_or_zero(offset)
    } else {
        Vector2::x()
    };
    let tangent = Vector2::new(-radial.y, radial.x);
    let inward = ((r - radius) / dt).clamp(-speed, speed);
    let along = (speed * speed - inward * inward).max(0.0).sqrt();
    saturate(tangent * along - radial * inward, speed)
}

/// The waypoints of a lawnmower sweep, computed on demand (no list is stored, so a fine lane
/// spacing costs nothing).
struct Sweep {
    min: [f64; 2],
    max: [f64; 2],
    spacing: f64,
    lanes: usize,
}

impl Sweep {
    fn new(min: [f64; 2], max: [f64; 2], spacing: f64) -> Self {
        let height = max[1] - min[1];
        let lanes = if spacing > 0.0 && height >= 0.0 {
            // Lanes at min.y + k·spacing up to max.y, plus one on max.y unless the last lands
            // there (within rounding). `as` saturates for absurd spacings.
            let steps = height / spacing;
            let whole = (steps + 1e-9).floor();
            whole as usize + 1 + usize::from(steps - whole > 1e-9)
        } else {
            0
        };
        Sweep {
            min,
            max,
            spacing,
            lanes,
        }
    }

    fn len(&self) -> usize {
        self.lanes.saturating_mul(2)
    }

    /// Waypoint k: lane k/2, its start (k even) or end (k odd); even lanes run towards +x.
    fn waypoint(&self, k: usize) -> Option<Vector2<f64>> {
        let lane = k / 2;
        if lane >= self.lanes {
            return None;
        }
        let y = (self.min[1] + lane as f64 * self.spacing).min(self.max[1]);
        let towards_max = lane.is_multiple_of(2);
        let at_max = towards_max == (k % 2 == 1);
        Some(Vector2::new(
            if at_max { self.max[0] } else { self.min[0] },
            y,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.01;

    /// Runs `motion` from `start` for `steps` steps; returns the positions visited.
    fn run(motion: &mut TargetMotion, start: Vector2<f64>, steps: usize) -> Vec<Vector2<f64>> {
        let mut x = start;
        let mut path = vec![x];
        for _ in 0..steps {
            x += motion.velocity(x, DT) * DT;
            path.push(x);
        }
        path
    }

    fn max_speed(path: &[Vector2<f64>]) -> f64 {
        path.windows(2)
            .map(|w| (w[1] - w[0]).norm() / DT)
            .fold(0.0, f64::max)
    }

    #[test]
    fn validation_checks_the_speed_bound_and_names_fields() {
        let fast = TargetBehaviour::Circle {
            center: [0.0, 0.0],
            radius: 1.0,
            speed: 0.5,
        };
        let msg = fast.validate(0.2).unwrap_err().to_string();
        assert!(
            msg.starts_with("speed (0.5)") && msg.contains("(0.2)"),
            "{msg}"
        );
        assert!(msg.contains("target_speed_bound"), "{msg}");
        assert_eq!(fast.validate(0.5), Ok(()));
        let nan = TargetBehaviour::Waypoints {
            points: vec![[0.0, f64::NAN]],
            speed: 0.1,
            repeat: false,
        };
        assert!(
            nan.validate(0.2)
                .unwrap_err()
                .to_string()
                .starts_with("points ")
        );
        let empty = TargetBehaviour::Waypoints {
            points: vec![],
            speed: 0.1,
            repeat: false,
        };
        assert_eq!(empty.validate(0.2), Err(TargetMotionError::NoWaypoints));
        let flat = TargetBehaviour::Lawnmower {
            min: [0.0, 0.0],
            max: [1.0, 0.0],
            lane_spacing: 0.5,
            speed: 0.1,
            repeat: false,
        };
        assert!(matches!(
            flat.validate(0.2),
            Err(TargetMotionError::EmptyRectangle { .. })
        ));
        let extra =
            r#"{"kind": "circle", "center": [0, 0], "radius": 1, "speed": 0.1, "lanes": 2}"#;
        let err = serde_json::from_str::<TargetBehaviour>(extra).unwrap_err();
        assert!(err.to_string().contains("lanes"), "{err}");
        assert_eq!(TargetBehaviour::Static {}.validate(0.0), Ok(()));
        let stray = r#"{"kind": "static", "speed": 5.0}"#;
        let err = serde_json::from_str::<TargetBehaviour>(stray).unwrap_err();
        assert!(err.to_string().contains("speed"), "{err}");
        let lawnmower = |min_y: f64, max_y: f64, lane_spacing: f64| TargetBehaviour::Lawnmower {
            min: [0.0, min_y],
            max: [1.0, max_y],
            lane_spacing,
            speed: 0.1,
            repeat: false,
        };
        // A spacing of a micron over a kilometre.
        assert!(matches!(
            lawnmower(0.0, 1e3, 1e-6).validate(0.2),
            Err(TargetMotionError::TooManyLanes { .. })
        ));
        // Finite corners whose distance overflows; the largest rectangle within reach.
        assert_eq!(
            lawnmower(-1e308, 1e308, 1.0).validate(0.2),
            Err(TargetMotionError::OutOfReach { field: "min" })
        );
        assert_eq!(lawnmower(-1e7, 1e7, 20.0).validate(0.2), Ok(()));
    }

    /// The waypoints (indices into `points`) that `path` lands on exactly, in order, each stay
    /// counted once.
    fn landings(path: &[Vector2<f64>], points: &[[f64; 2]]) -> Vec<usize> {
        let mut order: Vec<usize> = path
            .iter()
            .filter_map(|x| {
                points
                    .iter()
                    .position(|p| (x - Vector2::new(p[0], p[1])).norm() < 1e-12)
            })
            .collect();
        order.dedup();
        order
    }

    #[test]
    fn waypoints_are_reached_in_order_without_overshoot_within_the_speed() {
        let points = vec![[1.0, 0.0], [1.0, 1.003], [-0.5, 1.0]];
        let mut motion = TargetMotion::new(TargetBehaviour::Waypoints {
            points: points.clone(),
            speed: 0.2,
            repeat: false,
        });
        // The path is about 3.5 m long: 17.5 s at 0.2 m/s, run for 30 s.
        let path = run(&mut motion, Vector2::zeros(), 3000);
        // Speed bound up to rounding of the position updates.
        assert!(max_speed(&path) <= 0.2 + 1e-9);
        // Each waypoint is landed on exactly (1e-12: rounding of the sums), in order; the target
        // then stays on the last one.
        assert_eq!(landings(&path, &points), vec![0, 1, 2]);
        assert_eq!(motion.next_waypoint(), 3);
        assert!((path.last().unwrap() - Vector2::new(-0.5, 1.0)).norm() < 1e-12);
        assert_eq!(motion.velocity(*path.last().unwrap(), DT), Vector2::zeros());
    }

    #[test]
    fn repeating_waypoints_loop() {
        let points = vec![[1.0, 0.0], [0.0, 0.0]];
        let mut motion = TargetMotion::new(TargetBehaviour::Waypoints {
            points: points.clone(),
            speed: 0.2,
            repeat: true,
        });
        // 2 m per lap at 0.2 m/s: 10 s a lap, so 25 s make two full laps and a half.
        let path = run(&mut motion, Vector2::zeros(), 2500);
        assert_eq!(landings(&path, &points), vec![1, 0, 1, 0, 1, 0]);
        assert!(max_speed(&path) <= 0.2 + 1e-9);
    }

    #[test]
    fn circle_is_reached_and_followed_counter_clockwise() {
        let mut motion = TargetMotion::new(TargetBehaviour::Circle {
            center: [1.0, 1.0],
            radius: 2.0,
            speed: 0.2,
        });
        let centre = Vector2::new(1.0, 1.0);
        let path = run(&mut motion, centre, 6000);
        assert!(max_speed(&path) <= 0.2 + 1e-9);
        // From the centre it takes 2 m / 0.2 m/s = 10 s to reach the circle; after that the
        // radius is held to rounding plus the Euler drift of one tangent step, (0.002)^2 / 4 m.
        for x in &path[1100..] {
            assert!(((x - centre).norm() - 2.0).abs() < 1e-5, "{x}");
        }
        // Angular progress: 50 s on the circle at 0.1 rad/s is 5 rad, counter-clockwise.
        let angle = |x: &Vector2<f64>| (x.y - centre.y).atan2(x.x - centre.x);
        let mut turned = 0.0;
        for w in path[1000..].windows(2) {
            let mut d = angle(&w[1]) - angle(&w[0]);
            if d > std::f64::consts::PI {
                d -= std::f64::consts::TAU;
            } else if d < -std::f64::consts::PI {
                d += std::f64::consts::TAU;
            }
            turned += d;
        }
        assert!((turned - 5.0).abs() < 0.02, "turned {turned}");
    }

    #[test]
    fn lawnmower_sweeps_every_lane_of_its_rectangle_and_stops() {
        let mut motion = TargetMotion::new(TargetBehaviour::Lawnmower {
            min: [0.0, 0.0],
            max: [2.0, 1.1],
            lane_spacing: 0.5,
            speed: 0.2,
            repeat: false,
        });
        let path = run(&mut motion, Vector2::new(-0.5, 0.0), 10_000);
        assert!(max_speed(&path) <= 0.2 + 1e-9);
        // Lanes at y = 0, 0.5, 1.0 and the top edge 1.1: each is swept end to end.
        for y in [0.0, 0.5, 1.0, 1.1] {
            let on_lane: Vec<f64> = path
                .iter()
                .filter(|x| (x.y - y).abs() < 1e-12)
                .map(|x| x.x)
                .collect();
            let (lo, hi) = on_lane
                .iter()
                .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
            assert!(lo <= 1e-12 && hi >= 2.0 - 1e-12, "lane {y}: [{lo}, {hi}]");
        }
        // Boustrophedon: lane 1 (y = 0.5) ends at x = 0, the top lane (index 3) ends at x = 0 too.
        assert!((path.last().unwrap() - Vector2::new(0.0, 1.1)).norm() < 1e-12);
        assert_eq!(motion.next_waypoint(), 8);
    }
}

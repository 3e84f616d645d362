//! The control effort the robots ask for, tick by tick: how fast they drive, how many are at the
//! actuator limit, and how many reverse their input from one tick to the next (chatter: a limit
//! cycle of the discrete loop reverses every tick), for the leaders and the active followers
//! apart; and the largest share dt·g_i·w_i of one explicit step any robot's law applied
//! (`corral_agent::discrete`: at most 1/2 for the bounded discretization).

use broker_free_net::message::{ControlMsg, Role, StateMsg};
use serde::{Deserialize, Serialize};

/// An input slower than this (m/s) has no direction worth comparing: rounding about zero is not
/// a reversal.
pub const MOVING: f64 = 1e-3;

/// An input within this fraction of the actuator limit counts as at the limit.
const AT_LIMIT: f64 = 1e-6;

/// One role's effort at one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EffortSample {
    /// Robots counted: live leaders, or active followers.
    pub robots: u32,
    /// Mean ‖u_i‖ over them (m/s).
    pub mean_speed: f64,
    /// Largest ‖u_i‖ (m/s).
    pub max_speed: f64,
    /// How many were at the actuator limit.
    pub saturated: u32,
    /// How many reversed their input since the tick before (u_i(t) · u_i(t − dt) < 0, both
    /// faster than [`MOVING`]).
    pub reversals: u32,
}

impl EffortSample {
    fn add(&mut self, u: [f64; 2], before: Option<[f64; 2]>, limit: f64) {
        let speed = u[0].hypot(u[1]);
        self.robots += 1;
        self.mean_speed += speed;
        self.max_speed = self.max_speed.max(speed);
        self.saturated += u32::from(speed >= limit * (1.0 - AT_LIMIT));
        let reversed = before.is_some_and(|b| {
            b[0].hypot(b[1]) > MOVING && speed > MOVING && b[0] * u[0] + b[1] * u[1] < 0.0
        });
        self.reversals += u32::from(reversed);
    }

    fn finish(mut self) -> Self {
        if self.robots > 0 {
            self.mean_speed /= self.robots as f64;
        }
        self
    }
}

/// The effort of the leaders and of the active followers at one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Effort {
    /// The live leaders.
    pub leaders: EffortSample,
    /// The active followers.
    pub followers: EffortSample,
}

/// Measures the effort tick by tick.
pub struct EffortMeter {
    dt: f64,
    actuator_limit: f64,
    /// Each robot's input at the tick before, if it answered then.
    before: Vec<Option<[f64; 2]>>,
    max_step_share: f64,
}

impl EffortMeter {
    /// A meter for `robots` robots stepped every `dt` s with the actuator limit `actuator_limit`.
    pub fn new(robots: usize, dt: f64, actuator_limit: f64) -> EffortMeter {
        EffortMeter {
            dt,
            actuator_limit,
            before: vec![None; robots],
            max_step_share: 0.0,
        }
    }

    /// Measures one tick's answers (`None`: none this tick) of robots that have not stopped.
    pub fn measure(
        &mut self,
        roles: &[Role],
        stopped: &[bool],
        answers: &[Option<ControlMsg>],
    ) -> Effort {
        let mut effort = Effort::default();
        for (id, answer) in answers.iter().enumerate() {
            let before = std::mem::take(&mut self.before[id]);
            let Some(c) = answer.as_ref().filter(|_| !stopped[id]) else {
                continue;
            };
            self.before[id] = Some(c.control);
            let sample = match roles[id] {
                Role::Leader => &mut effort.leaders,
                Role::Follower if c.flags & StateMsg::FLAG_ACTIVE != 0 => &mut effort.followers,
                _ => continue,
            };
            sample.add(c.control, before, self.actuator_limit);
            let share = self.dt * c.gain * c.weight;
            if share.is_finite() {
                self.max_step_share = self.max_step_share.max(share);
            }
        }
        Effort {
            leaders: effort.leaders.finish(),
            followers: effort.followers.finish(),
        }
    }

    /// The largest dt·g_i·w_i any robot applied so far.
    pub fn max_step_share(&self) -> f64 {
        self.max_step_share
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leader(id: u32, u: [f64; 2]) -> Option<ControlMsg> {
        let mut c = ControlMsg::idle(id, Role::Leader, 0);
        c.control = u;
        c.gain = 10.0;
        c.weight = 3.0;
        Some(c)
    }

    #[test]
    fn reversals_saturation_and_speeds_are_counted_per_tick() {
        let roles = [Role::Leader, Role::Leader, Role::Follower];
        let mut m = EffortMeter::new(3, 0.01, 1.0);
        let inactive = Some(ControlMsg::idle(2, Role::Follower, 0));
        let e = m.measure(
            &roles,
            &[false; 3],
            &[leader(0, [1.0, 0.0]), leader(1, [0.1, 0.0]), inactive],
        );
        assert_eq!(
            (e.leaders.robots, e.leaders.saturated, e.leaders.reversals),
            (2, 1, 0)
        );
        assert!((e.leaders.mean_speed - 0.55).abs() < 1e-12);
        assert_eq!(e.followers.robots, 0);
        // Robot 0 reverses; robot 1's input is too slow to count.
        let e = m.measure(
            &roles,
            &[false; 3],
            &[leader(0, [-0.6, 0.8]), leader(1, [-1e-4, 0.0]), inactive],
        );
        assert_eq!((e.leaders.saturated, e.leaders.reversals), (1, 1));
        assert!((m.max_step_share() - 0.3).abs() < 1e-12);
        // A stopped robot is not counted, and its last input is forgotten.
        let e = m.measure(
            &roles,
            &[true, false, false],
            &[leader(0, [0.6, 0.0]), None, None],
        );
        assert_eq!(e.leaders.robots, 0);
    }
}

//! The realtime clock's pacing, and its record of how closely a run kept to the wall clock: how
//! late the world published each tick against its schedule (tick k is due k·dt after the
//! first), and whether each live robot's answer to a tick reached the world within that tick.
//!
//! A run on the realtime clock never waits for a robot, so these counts are what tells a run
//! that kept up from one whose robots were held still or acted on old answers.

use std::time::{Duration, Instant};

use broker_free_net::localization::Localization;
use broker_free_net::message::ControlMsg;
use serde::{Deserialize, Serialize};

/// How closely a realtime run kept to the wall clock (`realtime` in `summary.json`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RealtimeTiming {
    /// Ticks published one period or more after their scheduled time.
    pub ticks_behind: u64,
    /// The most a tick was published after its scheduled time (s).
    pub max_lag_s: f64,
    /// The mean of that lateness over all ticks (s).
    pub mean_lag_s: f64,
    /// Robot-ticks of live robots whose answer to that very tick reached the world within it.
    pub answers_on_time: u64,
    /// Robot-ticks whose newest answer within the tick was to an earlier tick: the robot had
    /// fallen behind, and that older control was applied.
    pub answers_late: u64,
    /// Robot-ticks with no answer within the tick: the robot was held still.
    pub answers_missing: u64,
}

impl RealtimeTiming {
    /// The share of live robot-ticks answered on time, if there were any.
    pub fn on_time_share(&self) -> Option<f64> {
        let all = self.answers_on_time + self.answers_late + self.answers_missing;
        (all > 0).then(|| self.answers_on_time as f64 / all as f64)
    }
}

/// Holds a lockstep run to `pace` simulated seconds per wall second, for a person watching it
/// live: tick k ends no earlier than k·dt/pace after the first. It only waits between ticks,
/// so what the robots compute is the same as unpaced.
pub struct LockstepPace {
    wall_per_tick: Duration,
    /// When the tick now running is due to end.
    due: Instant,
}

impl LockstepPace {
    /// Pacing for ticks of `dt` simulated seconds at `pace` simulated seconds per wall second
    /// (both finite and > 0), the first tick starting now.
    pub fn new(dt: f64, pace: f64) -> Self {
        let wall_per_tick = Duration::from_secs_f64(dt / pace);
        LockstepPace {
            wall_per_tick,
            due: Instant::now() + wall_per_tick,
        }
    }

    /// Sleeps until the tick that just ended is due to end. A late tick is not made up for by
    /// rushing the next ones beyond the pace: the schedule restarts from now.
    pub fn wait_after_tick(&mut self) {
        let now = Instant::now();
        if self.due > now {
            std::thread::sleep(self.due - now);
            self.due += self.wall_per_tick;
        } else {
            self.due = now + self.wall_per_tick;
        }
    }
}

/// Paces the world on the wall clock and keeps its [`RealtimeTiming`].
pub struct RealtimePacing {
    period: Duration,
    /// When the next tick is due.
    due: Instant,
    /// Ticks published, and their lateness summed (s), of which `timing` keeps the mean.
    ticks: u64,
    lag_sum_s: f64,
    timing: RealtimeTiming,
}

impl RealtimePacing {
    /// Pacing for ticks of `period`, the first due now.
    pub fn new(period: Duration) -> Self {
        RealtimePacing {
            period,
            due: Instant::now(),
            ticks: 0,
            lag_sum_s: 0.0,
            timing: RealtimeTiming::default(),
        }
    }

    /// Notes that the tick due now was published at `at`.
    pub fn published(&mut self, at: Instant) {
        let lag = at.saturating_duration_since(self.due);
        let lag_s = lag.as_secs_f64();
        self.ticks += 1;
        self.lag_sum_s += lag_s;
        self.timing.mean_lag_s = self.lag_sum_s / self.ticks as f64;
        self.timing.max_lag_s = self.timing.max_lag_s.max(lag_s);
        if lag >= self.period {
            self.timing.ticks_behind += 1;
        }
    }

    /// Sleeps until the next tick is due (at once if that time has passed: a world that fell
    /// behind catches up rather than shifting its schedule).
    pub fn wait_for_next(&mut self) {
        self.due += self.period;
        let now = Instant::now();
        if self.due > now {
            std::thread::sleep(self.due - now);
        }
    }

    /// Counts the answers the world holds at the end of the tick of `loc`, one per robot, for
    /// the robots that are not stopped.
    pub fn count_answers(&mut self, loc: &Localization, answers: &[Option<ControlMsg>]) {
        for (answer, _) in answers.iter().zip(&loc.stopped).filter(|(_, s)| !**s) {
            match answer {
                Some(a) if a.tick >= loc.tick => self.timing.answers_on_time += 1,
                Some(_) => self.timing.answers_late += 1,
                None => self.timing.answers_missing += 1,
            }
        }
    }

    /// The record so far.
    pub fn timing(&self) -> RealtimeTiming {
        self.timing.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use broker_free_net::message::Role;

    fn answer(tick: u64) -> Option<ControlMsg> {
        Some(ControlMsg::idle(0, Role::Follower, tick))
    }

    #[test]
    fn answers_are_counted_by_the_tick_they_answer_and_stopped_robots_not_at_all() {
        let mut pacing = RealtimePacing::new(Duration::from_millis(10));
        let loc = Localization {
            tick: 7,
            positions: vec![[0.0; 2]; 5],
            stopped: vec![false, false, false, true, false],
        };
        pacing.count_answers(&loc, &[answer(7), answer(5), None, None, answer(7)]);
        let t = pacing.timing();
        assert_eq!(
            (t.answers_on_time, t.answers_late, t.answers_missing),
            (2, 1, 1)
        );
        assert_eq!(t.on_time_share(), Some(0.5));
        assert_eq!(RealtimeTiming::default().on_time_share(), None);
    }

    #[test]
    fn a_tick_a_period_late_or_more_is_behind_and_lateness_is_measured_from_the_schedule() {
        let period = Duration::from_millis(10);
        let mut pacing = RealtimePacing::new(period);
        let first = pacing.due;
        pacing.published(first + Duration::from_millis(3));
        // Tick 1 is due at first + 10 ms whenever tick 0 went out.
        pacing.due = first + period;
        pacing.published(first + period + Duration::from_millis(25));
        pacing.due = first + 2 * period;
        pacing.published(first); // early: no lateness
        let t = pacing.timing();
        assert_eq!(t.ticks_behind, 1);
        assert!((t.max_lag_s - 0.025).abs() < 1e-9, "{}", t.max_lag_s);
        assert!(
            (t.mean_lag_s - 0.028 / 3.0).abs() < 1e-9,
            "{}",
            t.mean_lag_s
        );
    }

    #[test]
    fn a_paced_lockstep_run_is_never_faster_than_its_pace() {
        // 20 ticks of 10 ms at 4 simulated seconds per wall second: 2.5 ms each, 50 ms in all.
        let start = Instant::now();
        let mut pace = LockstepPace::new(0.01, 4.0);
        for _ in 0..20 {
            pace.wait_after_tick();
        }
        assert!(start.elapsed() >= Duration::from_millis(50));
    }

    #[test]
    fn a_late_tick_is_not_made_up_by_rushing_the_next() {
        let mut pace = LockstepPace::new(0.01, 1.0);
        std::thread::sleep(Duration::from_millis(30)); // a tick three periods long
        pace.wait_after_tick();
        let after_late = Instant::now();
        pace.wait_after_tick();
        assert!(after_late.elapsed() >= Duration::from_millis(10));
    }
}

//! What a leader knows of where each target is when targets are relayed (`agent.target_relay`):
//! the freshest state of each target it has, heard from the target itself or relayed by a
//! neighbouring leader, aged from the tick the target sent it, however many hops it took.
//!
//! With the paper's structure a leader that does not hear its target (a_ik = 0 in eq. 15) follows
//! it only through its neighbours' delayed states, and under a delay τ the slowest mode of the
//! cluster contracts by the spectral radius of the row-normalised adjacency per τ (ρ ≈ 0.99 for
//! ten leaders of which one hears the target): a creep. A relayed estimate pins every leader to
//! the target after a few hops, so each row of L + B has its own b_i > 0 (docs/delay.md).

use broker_free_net::message::{RelayedTarget, StateMsg};

/// One target's state as a leader knows it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetEstimate {
    /// The target's position at `sent` (m).
    pub position: [f64; 2],
    /// The target's velocity at `sent` (m/s).
    pub velocity: [f64; 2],
    /// The tick the target sent the state this estimate comes from.
    pub sent: u64,
    /// Heard from the target itself, not relayed.
    pub direct: bool,
}

impl TargetEstimate {
    /// The estimate in target `k`'s own state `state`.
    pub fn heard(state: &StateMsg) -> TargetEstimate {
        TargetEstimate {
            position: state.position,
            velocity: state.velocity,
            sent: state.tick,
            direct: true,
        }
    }

    /// The estimate a neighbour relayed.
    pub fn relayed(relay: &RelayedTarget) -> TargetEstimate {
        TargetEstimate {
            position: relay.position,
            velocity: relay.velocity,
            sent: relay.tick,
            direct: false,
        }
    }

    /// Whether this estimate should replace `held`: it is of a later state of the target, or of
    /// the same state heard from the target itself where `held` was relayed. An older estimate
    /// never replaces a newer one, and a copy of the one held changes nothing.
    pub fn outranks(&self, held: &TargetEstimate) -> bool {
        self.sent > held.sent || (self.sent == held.sent && self.direct && !held.direct)
    }

    /// Where the target is at tick `now` by this estimate, ticks of `dt` s: where it was, or,
    /// `extrapolated`, where it is if it kept the velocity it had (exact for a target at constant
    /// velocity; the age's lag e = v·age otherwise stays).
    pub fn position_at(&self, now: u64, dt: f64, extrapolated: bool) -> [f64; 2] {
        if !extrapolated {
            return self.position;
        }
        let age = now.saturating_sub(self.sent) as f64 * dt;
        let [x, y] = self.position;
        [x + self.velocity[0] * age, y + self.velocity[1] * age]
    }

    /// This estimate of target `k` as a state relays it.
    pub fn to_relay(&self, k: usize) -> RelayedTarget {
        RelayedTarget {
            target: i32::try_from(k).unwrap_or(i32::MAX),
            position: self.position,
            velocity: self.velocity,
            tick: self.sent,
            ..RelayedTarget::NONE
        }
    }
}

/// The freshest estimate of each target, by target index.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TargetEstimates {
    by_target: Vec<Option<TargetEstimate>>,
}

impl TargetEstimates {
    /// No estimate of any of `targets` targets yet.
    pub fn new(targets: usize) -> TargetEstimates {
        TargetEstimates {
            by_target: vec![None; targets],
        }
    }

    /// Takes `estimate` of target `k` if it outranks the one held (or none is held). Returns
    /// whether it was taken; a target index outside the run is ignored.
    pub fn offer(&mut self, k: usize, estimate: TargetEstimate) -> bool {
        let Some(held) = self.by_target.get_mut(k) else {
            return false;
        };
        let take = held.is_none_or(|h| estimate.outranks(&h));
        if take {
            *held = Some(estimate);
        }
        take
    }

    /// The estimate of target `k` if the target sent it at most `timeout` ticks before `now`:
    /// one older than the heartbeat timeout counts as not known.
    pub fn fresh(&self, k: usize, now: u64, timeout: u64) -> Option<&TargetEstimate> {
        let estimate = self.by_target.get(k)?.as_ref()?;
        (now.saturating_sub(estimate.sent) <= timeout).then_some(estimate)
    }

    /// Forgets the estimates older than `timeout` ticks at `now` (they no longer count anyway).
    pub fn forget_older_than(&mut self, now: u64, timeout: u64) {
        for held in &mut self.by_target {
            if held.is_some_and(|e| now.saturating_sub(e.sent) > timeout) {
                *held = None;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn estimate(sent: u64, direct: bool, x: f64) -> TargetEstimate {
        TargetEstimate {
            position: [x, 0.0],
            velocity: [0.5, -1.0],
            sent,
            direct,
        }
    }

    #[test]
    fn an_older_estimate_never_replaces_a_newer_one_and_a_copy_changes_nothing() {
        let mut known = TargetEstimates::new(2);
        assert!(known.offer(1, estimate(10, false, 1.0)));
        // Reordered by jitter: an estimate of an earlier state arrives later.
        assert!(!known.offer(1, estimate(9, true, 2.0)));
        // A duplicate of the one held.
        assert!(!known.offer(1, estimate(10, false, 3.0)));
        assert_eq!(known.fresh(1, 10, 5).map(|e| e.position[0]), Some(1.0));
        assert!(known.offer(1, estimate(12, false, 4.0)));
        assert_eq!(known.fresh(1, 12, 5).map(|e| e.sent), Some(12));
        // An index outside the run is ignored.
        assert!(!known.offer(2, estimate(20, true, 0.0)));
        assert_eq!(known.fresh(0, 12, 5), None);
    }

    #[test]
    fn the_target_heard_directly_wins_over_a_relay_of_the_same_state() {
        let mut known = TargetEstimates::new(1);
        assert!(known.offer(0, estimate(7, false, 1.0)));
        assert!(known.offer(0, estimate(7, true, 2.0)));
        assert!(!known.offer(0, estimate(7, false, 3.0)));
        assert_eq!(
            known.fresh(0, 7, 0).map(|e| (e.direct, e.position[0])),
            Some((true, 2.0))
        );
    }

    #[test]
    fn an_estimate_ages_from_the_targets_send_tick_and_goes_after_the_timeout() {
        let mut known = TargetEstimates::new(1);
        known.offer(0, estimate(100, false, 0.0));
        assert!(known.fresh(0, 150, 50).is_some());
        assert!(known.fresh(0, 151, 50).is_none());
        known.forget_older_than(150, 50);
        assert!(known.fresh(0, 150, 50).is_some());
        known.forget_older_than(151, 50);
        assert_eq!(
            known,
            TargetEstimates {
                by_target: vec![None]
            }
        );
    }

    #[test]
    fn extrapolation_moves_the_estimate_by_its_velocity_over_its_age() {
        let e = estimate(10, true, 1.0);
        assert_eq!(e.position_at(30, 0.01, false), [1.0, 0.0]);
        let [x, y] = e.position_at(30, 0.01, true);
        assert!(
            (x - 1.1).abs() < 1e-12 && (y + 0.2).abs() < 1e-12,
            "{x}, {y}"
        );
        assert_eq!(e.position_at(10, 0.01, true), [1.0, 0.0]);
    }

    #[test]
    fn a_relayed_estimate_comes_back_as_it_was_relayed() {
        let e = estimate(42, false, 3.0);
        let relay = e.to_relay(1);
        assert_eq!(relay.target(), Some(1));
        assert_eq!(TargetEstimate::relayed(&relay), e);
    }
}

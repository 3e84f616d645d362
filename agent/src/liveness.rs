//! A leader's view of which fellow leaders are alive (Remark 7): the latest tick each is known
//! to have been alive at, heard directly or gossiped by a neighbour, and the ones silent for
//! longer than the heartbeat timeout, which GRAPE treats as gone.
//!
//! Finding the gone leaders is a pass over every leader slot, and a leader runs it every tick.
//! The pass is skipped while its answer cannot have changed: a leader becomes gone only once the
//! heartbeat timeout has passed since its latest sign of life, and a gone leader comes back
//! only with a new sign of life. So the pass is due at the earliest tick at which a leader not
//! yet gone can fall silent, or after a gone leader was heard of again.

use std::sync::Arc;

use broker_free_net::message::AGE_UNKNOWN;

/// Who is alive, as one leader knows it.
#[derive(Clone, Debug)]
pub struct Liveness {
    /// This leader's slot: it is never gone to itself.
    me: usize,
    /// The heartbeat timeout in ticks: silent for longer means gone.
    timeout: u64,
    /// Per leader slot, the latest tick that leader is known to have been alive at.
    alive_at: Vec<Option<u64>>,
    /// The first tick this view was brought up to date at: a leader never heard of is given
    /// the heartbeat timeout from then to be heard (one killed before its first packet is
    /// gone after it), without that tick being gossiped as a sign of its life.
    since: Option<u64>,
    /// Per leader slot, whether it is gone (as of the last pass).
    gone: Vec<bool>,
    /// No leader that was not gone at the last pass can be silent before this tick.
    next_silence: u64,
    /// A gone leader was heard of since the last pass.
    revived: bool,
}

impl Liveness {
    /// The view of the leader in slot `me` of `leaders`, having heard of nobody yet.
    pub fn new(me: usize, leaders: usize, timeout: u64) -> Self {
        Liveness {
            me,
            timeout,
            alive_at: vec![None; leaders],
            since: None,
            gone: vec![false; leaders],
            next_silence: u64::MAX,
            revived: false,
        }
    }

    /// The first tick at which a leader last alive at `at` counts as silent.
    fn silent_from(&self, at: u64) -> u64 {
        at.saturating_add(self.timeout).saturating_add(1)
    }

    /// Notes that the leader in `slot` was alive at tick `at` (a slot outside the team is
    /// ignored).
    pub fn seen(&mut self, slot: usize, at: u64) {
        let Some(latest) = self.alive_at.get_mut(slot) else {
            return;
        };
        if latest.is_some_and(|t| t >= at) {
            // No news: what this sign of life could change (a gone leader back, an earlier
            // silence) was taken in when `latest` was, and most gossip brings none.
            return;
        }
        *latest = Some(at);
        if self.gone[slot] {
            self.revived = true;
        } else {
            self.next_silence = self.next_silence.min(self.silent_from(at));
        }
    }

    /// Notes the ages a neighbour gossiped in a message it sent at tick `sent`, one per leader
    /// slot ([`AGE_UNKNOWN`] for a leader it never heard of): each known age is a sign of life
    /// at `sent - age`.
    pub fn gossiped(&mut self, sent: u64, ages: &[u16]) {
        for (slot, &age) in ages.iter().enumerate() {
            if age != AGE_UNKNOWN {
                self.seen(slot, sent.saturating_sub(u64::from(age)));
            }
        }
    }

    /// Brings the gone leaders up to date for tick `tick`; returns whether any changed.
    pub fn update(&mut self, tick: u64) -> bool {
        let since = match self.since {
            Some(since) => since,
            None => {
                self.since = Some(tick);
                self.next_silence = self.next_silence.min(self.silent_from(tick));
                tick
            }
        };
        if !self.revived && tick < self.next_silence {
            return false;
        }
        let mut changed = false;
        let mut next_silence = u64::MAX;
        for (slot, at) in self.alive_at.iter().enumerate() {
            let last = at.unwrap_or(since);
            let gone = slot != self.me && tick >= self.silent_from(last);
            changed |= self.gone[slot] != gone;
            self.gone[slot] = gone;
            if slot != self.me && !gone {
                next_silence = next_silence.min(self.silent_from(last));
            }
        }
        self.next_silence = next_silence;
        self.revived = false;
        changed
    }

    /// Per leader slot, whether it is gone as of the last [`Liveness::update`].
    pub fn gone(&self) -> &[bool] {
        &self.gone
    }

    /// The ages to gossip to the neighbours at `tick`: sent every tenth of the heartbeat
    /// timeout, `None` at the ticks between.
    pub fn gossip(&self, tick: u64) -> Option<Arc<[u16]>> {
        let period = (self.timeout / 10).max(1);
        tick.is_multiple_of(period).then(|| self.ages(tick))
    }

    /// Per leader slot, how many ticks before `tick` it was last known alive (0 for this
    /// leader, [`AGE_UNKNOWN`] for one never heard of).
    fn ages(&self, tick: u64) -> Arc<[u16]> {
        let age = |(slot, at): (usize, &Option<u64>)| {
            if slot == self.me {
                return 0;
            }
            at.map_or(AGE_UNKNOWN, |t| {
                tick.saturating_sub(t).min(AGE_UNKNOWN as u64 - 1) as u16
            })
        };
        self.alive_at.iter().enumerate().map(age).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use broker_free_net::seeded::{Purpose, unit};

    /// The pass of every tick that [`Liveness::update`] skips when it can.
    /// A leader never heard of counts as last alive at `since`, the view's first tick.
    fn gone_by_full_pass(
        alive_at: &[Option<u64>],
        (me, since): (usize, u64),
        tick: u64,
        timeout: u64,
    ) -> Vec<bool> {
        alive_at
            .iter()
            .enumerate()
            .map(|(slot, at)| slot != me && tick.saturating_sub(at.unwrap_or(since)) > timeout)
            .collect()
    }

    #[test]
    fn the_gone_leaders_are_those_of_a_pass_at_every_tick() {
        // Random signs of life, direct (at the current tick) and gossiped (up to three timeouts
        // old), some leaders falling silent for long stretches and coming back: the view must
        // match a full pass after every tick, and report a change exactly when the pass's
        // answer differs from the tick before.
        let (leaders, me, timeout) = (12, 3, 20);
        let draw =
            |keys: [u64; 3]| unit(&[7, Purpose::GrapeStamp as u64, keys[0], keys[1], keys[2]]);
        let mut liveness = Liveness::new(me, leaders, timeout);
        let mut before = vec![false; leaders];
        let (mut changes, mut passes_skipped) = (0, 0);
        for tick in 0..3_000u64 {
            for slot in 0..leaders {
                // Each leader goes quiet in its own stretches of about 50 ticks.
                let quiet = draw([slot as u64, tick / 50, 0]) < 0.4;
                let r = draw([slot as u64, tick, 1]);
                if !quiet && r < 0.3 {
                    let age = (draw([slot as u64, tick, 2]) * 3.0 * timeout as f64) as u64;
                    liveness.seen(slot, tick.saturating_sub(if r < 0.1 { 0 } else { age }));
                }
            }
            let skipped = !liveness.revived && tick < liveness.next_silence;
            passes_skipped += usize::from(skipped);
            let changed = liveness.update(tick);
            let expected = gone_by_full_pass(&liveness.alive_at, (me, 0), tick, timeout);
            assert_eq!(liveness.gone(), expected.as_slice(), "tick {tick}");
            assert_eq!(changed, expected != before, "tick {tick}");
            changes += usize::from(changed);
            before = expected;
        }
        assert!(
            changes > 100,
            "only {changes} ticks changed the gone leaders"
        );
        assert!(
            passes_skipped > 300,
            "only {passes_skipped} passes were skipped"
        );
    }

    #[test]
    fn ages_count_from_the_latest_sign_of_life_and_this_leader_is_always_fresh() {
        let mut liveness = Liveness::new(1, 4, 10);
        liveness.seen(0, 5);
        liveness.seen(0, 2);
        liveness.seen(1, 0);
        liveness.seen(9, 9);
        let ages = liveness
            .gossip(8)
            .expect("a timeout of 10 ticks gossips every tick");
        assert_eq!(&*ages, &[3, 0, AGE_UNKNOWN, AGE_UNKNOWN]);
        assert!(liveness.update(16), "leader 0 is silent after tick 15");
        assert_eq!(liveness.gone(), &[true, false, false, false]);
        assert!(!liveness.update(17));
        liveness.seen(0, 17);
        assert!(liveness.update(17), "leader 0 is back");
        assert_eq!(liveness.gone(), &[false; 4]);
    }

    #[test]
    fn gossiped_ages_are_signs_of_life_that_long_before_the_message_and_unknown_ones_none() {
        // Sent at tick 30: leader 0 alive 4 ticks before, leader 1 never heard of, leader 2
        // alive 40 ticks before (as far back as tick 0), leader 3 older than what is known.
        let mut liveness = Liveness::new(3, 4, 10);
        liveness.seen(3, 28);
        liveness.gossiped(30, &[4, AGE_UNKNOWN, 40, 5]);
        assert_eq!(liveness.alive_at, [Some(26), None, Some(0), Some(28)]);
        assert!(liveness.update(30), "leader 2 is silent since tick 10");
        assert_eq!(liveness.gone(), &[false, false, true, false]);
        // Old news of a gone leader does not bring it back; news does.
        liveness.gossiped(31, &[0, AGE_UNKNOWN, 31, 0]);
        assert!(!liveness.update(31));
        liveness.gossiped(32, &[0, AGE_UNKNOWN, 1, 0]);
        assert!(liveness.update(32), "leader 2 was alive at tick 31");
        assert_eq!(liveness.gone(), &[false; 4]);
    }

    #[test]
    fn a_leader_never_heard_of_is_gone_a_timeout_after_the_first_tick_and_not_gossiped() {
        // Leader 2 was killed before its first packet reached anyone: it is given the timeout
        // from this leader's first tick (40), then counts as gone; its age stays unknown.
        let mut liveness = Liveness::new(0, 3, 10);
        assert!(!liveness.update(40));
        liveness.seen(1, 45);
        assert!(!liveness.update(50));
        assert!(liveness.update(51), "leader 2 silent since tick 40");
        assert_eq!(liveness.gone(), &[false, false, true]);
        let ages = liveness.gossip(60).expect("every tick");
        assert_eq!(&*ages, &[0, 15, AGE_UNKNOWN]);
        liveness.seen(1, 61);
        liveness.seen(2, 61);
        assert!(liveness.update(61), "leader 2 is heard at last");
        assert_eq!(liveness.gone(), &[false, false, false]);
    }
}

//! The newest state a robot heard from each peer.

use broker_free_net::by_id::ById;
use broker_free_net::message::StateMsg;

/// The newest state heard from one peer, and the tick it was heard at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Heard {
    /// The peer's state.
    pub state: StateMsg,
    /// The receiver's tick when it was heard.
    pub at_tick: u64,
}

/// The newest state heard from each peer, in ascending peer id (so every sum over them runs in
/// peer-id order).
pub type HeardStates = ById<Heard>;

#[cfg(test)]
mod tests {
    use super::*;
    use broker_free_net::message::RobotId;

    fn heard(sender: RobotId, tick: u64) -> Heard {
        Heard {
            state: StateMsg {
                sender,
                tick,
                ..StateMsg::ZEROED
            },
            at_tick: tick,
        }
    }

    #[test]
    fn peers_are_kept_in_id_order_with_their_newest_state() {
        let mut states = HeardStates::new();
        for (id, tick) in [(7, 1), (2, 1), (9, 1), (2, 3), (7, 2)] {
            states.offer(id, heard(id, tick), |old| old.state.tick > tick);
        }
        // An older state does not replace a newer one.
        states.offer(9, heard(9, 0), |old| old.state.tick > 0);
        let got: Vec<(RobotId, u64)> = states
            .values()
            .map(|h| (h.state.sender, h.state.tick))
            .collect();
        assert_eq!(got, [(2, 3), (7, 2), (9, 1)]);
        assert_eq!(states.get(7).map(|h| h.state.tick), Some(2));
        assert_eq!(states.get(3), None);
        states.retain(|h| h.state.sender != 7);
        assert_eq!(states.get(7), None);
        assert_eq!(states.values().count(), 2);
    }
}

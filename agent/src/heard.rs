//! The newest state a robot heard from each peer.

use broker_free_net::message::{RobotId, StateMsg};

/// The newest state heard from one peer, and the tick it was heard at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Heard {
    /// The peer's state.
    pub state: StateMsg,
    /// The receiver's tick when it was heard.
    pub at_tick: u64,
}

/// The newest state heard from each peer, in ascending peer id (so every sum over them runs in
/// peer-id order). A sorted vector rather than a map: a robot hears a few dozen peers, looks
/// them up every tick and walks them all, and only rarely hears a new one.
#[derive(Clone, Debug, Default)]
pub struct HeardStates {
    entries: Vec<(RobotId, Heard)>,
}

impl HeardStates {
    /// Heard nothing yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// What was heard from `id`.
    pub fn get(&self, id: RobotId) -> Option<&Heard> {
        let at = self.entries.binary_search_by_key(&id, |e| e.0).ok()?;
        Some(&self.entries[at].1)
    }

    /// Keeps `heard` as `id`'s state unless `keep_old` says what was heard before stays.
    pub fn offer(&mut self, id: RobotId, heard: Heard, keep_old: impl FnOnce(&Heard) -> bool) {
        match self.entries.binary_search_by_key(&id, |e| e.0) {
            Ok(at) if keep_old(&self.entries[at].1) => {}
            Ok(at) => self.entries[at].1 = heard,
            Err(at) => self.entries.insert(at, (id, heard)),
        }
    }

    /// Forgets every peer whose state `keep` rejects.
    pub fn retain(&mut self, mut keep: impl FnMut(&Heard) -> bool) {
        self.entries.retain(|(_, h)| keep(h));
    }

    /// Every peer's state, in ascending peer id.
    pub fn values(&self) -> impl Iterator<Item = &Heard> {
        self.entries.iter().map(|(_, h)| h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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

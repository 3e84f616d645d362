//! The messages robots exchange, as plain `#[repr(C)]` data that a zero-copy transport can place
//! in shared memory unchanged.
//!
//! Every tick each robot broadcasts one [`Packet`]: its [`StateMsg`] and, for a leader, its GRAPE
//! message `M^i = (Π^i, σ^i, τ^i)` of Algorithm 1 as a [`GrapeHeader`] plus the partition slice.
//! A receiver checks every field with [`StateMsg::check`] and [`GrapeMsg::check`] before use;
//! what fails is counted and dropped, never trusted.

use std::sync::Arc;

use iceoryx2::prelude::ZeroCopySend;

/// A robot's id: targets `0..p`, then leaders, then followers (the paper's indexing).
pub type RobotId = u32;

/// What a robot does in the team.
#[repr(u8)]
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// A target (an explorer in the rescue mission): the leaders of its cluster track it.
    Target = 0,
    /// A leader (a rescuer): clusters with GRAPE and keeps a formation around its target.
    Leader = 1,
    /// A follower (a lost robot): is contained in the convex hull of its cluster's leaders.
    Follower = 2,
}

impl Role {
    /// The role encoded as `code`, if any.
    pub fn from_code(code: u8) -> Option<Role> {
        match code {
            0 => Some(Role::Target),
            1 => Some(Role::Leader),
            2 => Some(Role::Follower),
            _ => None,
        }
    }

    /// The role's lower-case name, as used in scenarios and traces.
    pub fn name(self) -> &'static str {
        match self {
            Role::Target => "target",
            Role::Leader => "leader",
            Role::Follower => "follower",
        }
    }
}

/// "No cluster": the value of [`StateMsg::cluster`] for a robot outside every cluster.
pub const NO_CLUSTER: i32 = -1;

/// A robot's state broadcast, sent every tick.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
pub struct StateMsg {
    /// The sender's id.
    pub sender: RobotId,
    /// The sender's [`Role`] as its `u8` code.
    pub role: u8,
    /// Bit flags, see [`StateMsg::FLAG_ACTIVE`].
    pub flags: u8,
    /// Padding, always zero.
    pub reserved: [u8; 2],
    /// The target index of the sender's cluster, or [`NO_CLUSTER`].
    pub cluster: i32,
    /// The tick at which the message was sent.
    pub tick: u64,
    /// The sender's position x_i (m).
    pub position: [f64; 2],
    /// A leader's formation offset h_i (m); zero for other roles. Receivers use x_j − h_j (eq. 15).
    pub offset: [f64; 2],
    /// The sender's control u_i for the tick it sent (m/s): for a target, the velocity a
    /// leader extrapolates its position with.
    pub velocity: [f64; 2],
    /// The freshest estimate of a target the sender relays (`agent.target_relay`), or
    /// [`RelayedTarget::NONE`].
    pub relay: RelayedTarget,
}

/// "No target": the value of [`RelayedTarget::target`] in a state that relays none.
pub const NO_TARGET: i32 = -1;

/// A target's state as a leader last knew it, passed on to its neighbours so that leaders that
/// do not hear the target are pinned to it after a few hops (`agent.target_relay`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
pub struct RelayedTarget {
    /// The target's index, or [`NO_TARGET`].
    pub target: i32,
    /// Padding, always zero.
    pub reserved: u32,
    /// The tick at which the target sent the state this estimate comes from: its age counts
    /// from here, however many hops it took.
    pub tick: u64,
    /// The target's position at that tick (m).
    pub position: [f64; 2],
    /// The target's velocity at that tick (m/s).
    pub velocity: [f64; 2],
}

impl RelayedTarget {
    /// No estimate relayed.
    pub const NONE: RelayedTarget = RelayedTarget {
        target: NO_TARGET,
        reserved: 0,
        tick: 0,
        position: [0.0; 2],
        velocity: [0.0; 2],
    };

    /// The target index relayed, if any.
    pub fn target(&self) -> Option<usize> {
        usize::try_from(self.target).ok()
    }
}

impl StateMsg {
    /// Set when the sender takes part in the protocol (a follower: it has been contacted).
    pub const FLAG_ACTIVE: u8 = 1;

    /// Every field zero: what shared memory holds before a robot writes its first state.
    pub const ZEROED: StateMsg = StateMsg {
        sender: 0,
        role: 0,
        flags: 0,
        reserved: [0; 2],
        cluster: 0,
        tick: 0,
        position: [0.0; 2],
        offset: [0.0; 2],
        velocity: [0.0; 2],
        relay: RelayedTarget::NONE,
    };

    /// The sender's role, if its code is valid.
    pub fn role(&self) -> Option<Role> {
        Role::from_code(self.role)
    }

    /// Checks a received message against a run of `robots` robots and `targets` targets.
    pub fn check(&self, robots: usize, targets: usize) -> Result<(), Malformed> {
        if self.sender as usize >= robots {
            return Err(Malformed::SenderOutOfRange(self.sender));
        }
        if self.role().is_none() {
            return Err(Malformed::UnknownRole(self.role));
        }
        if self.cluster != NO_CLUSTER && !(0..targets as i64).contains(&(self.cluster as i64)) {
            return Err(Malformed::ClusterOutOfRange(self.cluster));
        }
        let relay = &self.relay;
        let mut numbers = (self
            .position
            .iter()
            .chain(&self.offset)
            .chain(&self.velocity))
        .chain(&relay.position)
        .chain(&relay.velocity);
        if !numbers.all(|v| v.is_finite()) {
            return Err(Malformed::NonFinite);
        }
        if relay.target != NO_TARGET {
            if !(0..targets as i64).contains(&(relay.target as i64)) {
                return Err(Malformed::ClusterOutOfRange(relay.target));
            }
            // An estimate is of a state the target sent before this one was.
            if relay.tick > self.tick {
                return Err(Malformed::RelayFromTheFuture {
                    relayed: relay.tick,
                    sent: self.tick,
                });
            }
        }
        Ok(())
    }
}

/// The fixed part of a leader's GRAPE message (Algorithm 1, line 9): sender, σ^i, τ^i.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
pub struct GrapeHeader {
    /// The sender's id.
    pub sender: RobotId,
    /// σ^i: how many times the partition evolved (the evolution count).
    pub evolution: u32,
    /// τ^i: the random stamp in [0, 1] drawn at the last evolution.
    pub stamp: f64,
    /// The tick at which the message was sent.
    pub tick: u64,
}

/// A leader's GRAPE message: the header, the partition Π^i (one target index per leader slot)
/// and, every few ticks, the sender's liveness ages that let leaders notice a silent peer
/// several hops away (Remark 7) without mistaking a topology switch for a death.
#[derive(Clone, Debug, PartialEq)]
pub struct GrapeMsg {
    /// σ^i, τ^i and the sender.
    pub header: GrapeHeader,
    /// Π^i as one entry per leader slot: a target index or `u16::MAX` for none. Shared, so a
    /// broadcast to many receivers in one process does not copy it.
    pub partition: Arc<[u16]>,
    /// Per leader slot, how many ticks before `header.tick` the sender last knew that leader
    /// alive (`u16::MAX`: never, or longer ago than that).
    pub liveness: Option<Arc<[u16]>>,
}

/// "Not known alive": the liveness age of a leader never heard of.
pub const AGE_UNKNOWN: u16 = u16::MAX;

impl GrapeMsg {
    /// Checks a received message for a run with `leaders` leader slots and `targets` targets.
    pub fn check(&self, robots: usize, leaders: usize, targets: usize) -> Result<(), Malformed> {
        if self.header.sender as usize >= robots {
            return Err(Malformed::SenderOutOfRange(self.header.sender));
        }
        if !(0.0..=1.0).contains(&self.header.stamp) {
            return Err(Malformed::NonFinite);
        }
        if self.partition.len() != leaders {
            return Err(Malformed::PartitionLength {
                expected: leaders,
                got: self.partition.len(),
            });
        }
        if let Some(ages) = self.liveness.as_ref().filter(|a| a.len() != leaders) {
            return Err(Malformed::PartitionLength {
                expected: leaders,
                got: ages.len(),
            });
        }
        // Void (u16::MAX) wraps to 0 and a target index k to k + 1 <= targets: one branch-free
        // pass over the whole partition, which the compiler vectorizes; the culprit is looked up
        // only for a bad message.
        let limit = targets.min(u16::MAX as usize) as u16;
        let bad = |k: u16| k.wrapping_add(1) > limit;
        if self.partition.iter().fold(false, |any, &k| any | bad(k)) {
            let culprit = self.partition.iter().copied().find(|&k| bad(k));
            return Err(Malformed::ClusterOutOfRange(culprit.map_or(-1, i32::from)));
        }
        Ok(())
    }
}

/// What one robot broadcasts in one tick.
#[derive(Clone, Debug, PartialEq)]
pub struct Packet {
    /// The sender's state.
    pub state: StateMsg,
    /// A leader's GRAPE message, shared: where packets are queued and copied, a packet is a
    /// state and a pointer, and a broadcast to many receivers in one process copies the pointer.
    pub grape: Option<Arc<GrapeMsg>>,
}

/// A robot's answer to the world for one tick: its control input and its diagnostics.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
pub struct ControlMsg {
    /// The sender's id.
    pub sender: RobotId,
    /// The sender's [`Role`] code.
    pub role: u8,
    /// [`StateMsg::FLAG_ACTIVE`] and [`ControlMsg::FLAG_DETECTED`].
    pub flags: u8,
    /// A leader's count of target merges it knows of (Remark 5), saturating at 255.
    pub merges: u8,
    /// Padding, always zero.
    pub reserved: u8,
    /// The tick this control answers.
    pub tick: u64,
    /// The control input u_i, already saturated by the agent (m/s).
    pub control: [f64; 2],
    /// ξ_i (eq. 15) for a leader, ς_i (eq. 23) for a follower, zero for a target.
    pub error: [f64; 2],
    /// The adaptive coupling gain c_i (eq. 18) or ĉ_i (eq. 24).
    pub coupling: f64,
    /// The target index of the robot's cluster, or [`NO_CLUSTER`].
    pub cluster: i32,
    /// A leader's evolution count σ^i.
    pub evolution: u32,
    /// A leader's stamp τ^i.
    pub stamp: f64,
    /// A leader's formation offset h_i (m).
    pub offset: [f64; 2],
    /// Link-model counts of packets to this robot so far, in the order of
    /// `LinkCounters::as_array`: offered, delivered, dropped (lost), duplicated, congested, in
    /// flight.
    pub link_counts: [u64; 6],
    /// Packets this robot refused so far: malformed, from the future, no link at send time,
    /// cut by a partition (`[[net.partitions]]`) at send time.
    pub reject_counts: [u64; 4],
    /// Link-model counts of the GRAPE messages to this robot so far, on their own links
    /// (`[net.link.grape]`), in the order of `link_counts`; all zero when GRAPE's messages
    /// travel with the states (then `link_counts` counts them).
    pub grape_link_counts: [u64; 6],
    /// The effective gain g_i (1/s) of the feedback −g_i e_i its law applied this tick (eq. 18
    /// or 24 as stepped; see `corral_agent::discrete`), zero for a target.
    pub gain: f64,
    /// w_i: the sum of the weights of the terms its error ξ_i or ς_i summed this tick (the
    /// neighbours heard, plus the target for a leader pinned to it): their number with unit
    /// weights, less under `agent.gains.delay_aware`.
    pub weight: f64,
}

// Every field is laid out without implicit padding (the explicit `reserved` fields fill the
// gaps), so the reply holds no uninitialized bytes in shared memory: its size is the sum of its
// fields' sizes.
const _: () = assert!(
    size_of::<ControlMsg>()
        == 4 + 1 + 1 + 1 + 1 // sender, role, flags, merges, reserved
            + 8 // tick
            + 16 + 16 + 8 // control, error, coupling
            + 4 + 4 + 8 // cluster, evolution, stamp
            + 16 // offset
            + 6 * 8 + 4 * 8 + 6 * 8 // link_counts, reject_counts, grape_link_counts
            + 8 + 8 // gain, weight
);

impl ControlMsg {
    /// Set by a lost follower once an explorer has found it (heard within the detection radius).
    pub const FLAG_DETECTED: u8 = 2;

    /// Whether every number of the reply is finite (a process's reply is its word: a NaN or an
    /// infinity in it is refused by the world).
    pub fn is_finite(&self) -> bool {
        let values = [self.coupling, self.stamp, self.gain, self.weight];
        (self.control.iter().chain(&self.error).chain(&self.offset))
            .chain(&values)
            .all(|v| v.is_finite())
    }

    /// A zero control from `sender` for `tick`: what a robot that has nothing to do answers.
    pub fn idle(sender: RobotId, role: Role, tick: u64) -> ControlMsg {
        ControlMsg {
            sender,
            role: role as u8,
            flags: 0,
            merges: 0,
            reserved: 0,
            tick,
            control: [0.0; 2],
            error: [0.0; 2],
            coupling: 0.0,
            cluster: NO_CLUSTER,
            evolution: 0,
            stamp: 0.0,
            offset: [0.0; 2],
            link_counts: [0; 6],
            reject_counts: [0; 4],
            grape_link_counts: [0; 6],
            gain: 0.0,
            weight: 0.0,
        }
    }
}

/// Why a received message was rejected.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum Malformed {
    /// The sender id is not a robot of this run.
    #[error("sender id {0} is not a robot of this run")]
    SenderOutOfRange(RobotId),
    /// The role code is not a [`Role`].
    #[error("unknown role code {0}")]
    UnknownRole(u8),
    /// A cluster index is not a target of this run.
    #[error("cluster {0} is not a target of this run")]
    ClusterOutOfRange(i32),
    /// A position, offset or stamp is NaN, infinite or out of its range.
    #[error("a number is NaN, infinite or out of range")]
    NonFinite,
    /// A relayed target estimate claims a target state sent after the state carrying it.
    #[error("a relayed target state of tick {relayed} in a state sent at tick {sent}")]
    RelayFromTheFuture {
        /// The tick the estimate claims the target sent it at.
        relayed: u64,
        /// The tick of the state that carries it.
        sent: u64,
    },
    /// The partition or the liveness ages do not have one entry per leader slot.
    #[error("partition has {got} entries, expected {expected}")]
    PartitionLength {
        /// Leader slots of the run.
        expected: usize,
        /// Entries received.
        got: usize,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> StateMsg {
        StateMsg {
            sender: 3,
            role: Role::Leader as u8,
            flags: 0,
            reserved: [0; 2],
            cluster: 1,
            tick: 7,
            position: [1.0, 2.0],
            offset: [0.0, 0.5],
            velocity: [0.1, 0.0],
            relay: RelayedTarget {
                target: 1,
                tick: 5,
                position: [3.0, 4.0],
                ..RelayedTarget::NONE
            },
        }
    }

    #[test]
    fn malformed_states_are_named() {
        assert_eq!(state().check(5, 2), Ok(()));
        let s = StateMsg {
            sender: 5,
            ..state()
        };
        assert_eq!(s.check(5, 2), Err(Malformed::SenderOutOfRange(5)));
        let s = StateMsg {
            position: [f64::NAN, 0.0],
            ..state()
        };
        assert_eq!(s.check(5, 2), Err(Malformed::NonFinite));
        let s = StateMsg {
            cluster: 2,
            ..state()
        };
        assert_eq!(s.check(5, 2), Err(Malformed::ClusterOutOfRange(2)));
        let s = StateMsg { role: 9, ..state() };
        assert_eq!(s.check(5, 2), Err(Malformed::UnknownRole(9)));
    }

    #[test]
    fn malformed_relayed_targets_are_named() {
        let relaying = |relay: RelayedTarget| StateMsg { relay, ..state() };
        let relay = state().relay;
        assert_eq!(relaying(RelayedTarget::NONE).check(5, 2), Ok(()));
        let s = relaying(RelayedTarget { target: 2, ..relay });
        assert_eq!(s.check(5, 2), Err(Malformed::ClusterOutOfRange(2)));
        let s = relaying(RelayedTarget {
            target: -7,
            ..relay
        });
        assert_eq!(s.check(5, 2), Err(Malformed::ClusterOutOfRange(-7)));
        let s = relaying(RelayedTarget { tick: 8, ..relay });
        assert_eq!(
            s.check(5, 2),
            Err(Malformed::RelayFromTheFuture {
                relayed: 8,
                sent: 7
            })
        );
        let s = relaying(RelayedTarget {
            velocity: [0.0, f64::INFINITY],
            ..relay
        });
        assert_eq!(s.check(5, 2), Err(Malformed::NonFinite));
        let s = StateMsg {
            velocity: [f64::NAN, 0.0],
            ..state()
        };
        assert_eq!(s.check(5, 2), Err(Malformed::NonFinite));
    }

    #[test]
    fn malformed_grape_messages_are_named() {
        let header = GrapeHeader {
            sender: 1,
            evolution: 2,
            stamp: 0.5,
            tick: 3,
        };
        let msg = |partition: Vec<u16>| GrapeMsg {
            header,
            partition: Arc::from(partition),
            liveness: None,
        };
        let ok = msg(vec![0u16, 1, u16::MAX]);
        assert_eq!(ok.check(5, 3, 2), Ok(()));
        let short = msg(vec![0u16]);
        assert_eq!(
            short.check(5, 3, 2),
            Err(Malformed::PartitionLength {
                expected: 3,
                got: 1
            })
        );
        let ages = GrapeMsg {
            liveness: Some(Arc::from(vec![0u16; 2])),
            ..ok.clone()
        };
        assert_eq!(
            ages.check(5, 3, 2),
            Err(Malformed::PartitionLength {
                expected: 3,
                got: 2
            })
        );
        let wrong = msg(vec![0u16, 2, 0]);
        assert_eq!(wrong.check(5, 3, 2), Err(Malformed::ClusterOutOfRange(2)));
        let nan = GrapeMsg {
            header: GrapeHeader {
                stamp: f64::NAN,
                ..header
            },
            ..ok
        };
        assert_eq!(nan.check(5, 3, 2), Err(Malformed::NonFinite));
    }
}

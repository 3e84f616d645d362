//! The per-receiver link model: the fate of each packet (lost, or delivered at a tick, maybe
//! twice, unless its link is congested then).

use std::collections::{HashMap, VecDeque};

use super::config::{Jitter, LinkConfig, LinkConfigError, LinkKind, LinkParams, Loss, check_tick};
use crate::by_id::ById;
use crate::seeded::{self, Purpose};

/// What the link does with one copy of a packet.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fate {
    /// Lost by the link's loss process (only ever the original's fate: a lost packet has no
    /// copy).
    Dropped,
    /// Through the loss process, but the link already delivers `capacity_per_tick` copies at its
    /// delivery tick: dropped as congested.
    Congested,
    /// Reaches the receiver at this tick.
    DeliverAt(u64),
}

/// What the link does with one packet: the original's fate and, if the link duplicated it,
/// the copy's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Admission {
    /// The packet's own fate.
    pub original: Fate,
    /// The second copy's fate ([`Fate::Congested`] or [`Fate::DeliverAt`]), if the link
    /// duplicated the packet; `None` when it did not (always when the packet was lost).
    pub duplicate: Option<Fate>,
}

/// A packet claims a sender id outside the run's robots; it is rejected, not admitted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("sender id {sender} is not a robot of this run (ids are 0..{n_robots})")]
pub struct UnknownSender {
    /// The id the packet claimed.
    pub sender: u32,
    /// Number of robots in the run.
    pub n_robots: usize,
}

/// The values of some incoming links and what follows from them once.
#[derive(Clone, Debug)]
struct Profile {
    /// Delay, jitter, loss, duplicates and capacity.
    params: LinkParams,
    /// The delay in ticks of every copy when there is no jitter (computed once).
    fixed_delay_ticks: Option<u64>,
}

impl Profile {
    fn new(params: LinkParams, dt_s: f64) -> Self {
        let fixed_delay_ticks =
            matches!(params.jitter, Jitter::None {}).then(|| ticks_of(params.delay_s, dt_s));
        Profile {
            params,
            fixed_delay_ticks,
        }
    }
}

/// The copies of one link booked per delivery tick, for its capacity: `counts[i]` copies are
/// due at tick `first + i`.
#[derive(Clone, Debug, Default)]
struct Bookings {
    first: u64,
    counts: VecDeque<u32>,
}

impl Bookings {
    /// Books a copy, sent at `sent`, due at `at` (> `sent`), if fewer than `capacity` are
    /// booked then; returns whether it was. Ticks up to `sent` are forgotten first: a packet of
    /// the link offered later (in send order) is due after its own send tick, so later than
    /// them. A copy due before what is still remembered (only possible if the link's packets
    /// were offered out of send order) is booked without a check.
    fn book(&mut self, sent: u64, at: u64, capacity: u32) -> bool {
        while self.first <= sent {
            if self.counts.pop_front().is_none() {
                self.first = sent.saturating_add(1);
                break;
            }
            self.first += 1;
        }
        let Some(day) = at.checked_sub(self.first) else {
            return true;
        };
        let day = day as usize;
        if self.counts.len() <= day {
            self.counts.resize(day + 1, 0);
        }
        let booked = &mut self.counts[day];
        if *booked >= capacity {
            return false;
        }
        *booked += 1;
        true
    }
}

/// The link model of one receiver, applied to every directed link that ends there.
///
/// A packet passes, in this order: the loss process (a lost packet ends there), the duplicate
/// draw, the delay of the original and of its copy (the copy never due before the original),
/// and the capacity of the link at each copy's delivery tick (the original first). Draws are
/// keyed by (run seed, purpose, sender, receiver, sent tick). The state is the Gilbert–Elliott
/// chain of each incoming link, stepped once per packet, and the copies each capacity-limited
/// link has booked per delivery tick: packets of one sender must therefore be admitted in the
/// order they were sent (one packet per sender and tick is the intended use; two packets of
/// one sender stamped with the same tick meet the same draws). Packets of different senders
/// may be admitted in any order: no sender's state depends on another's packets.
///
/// A model carries one [`LinkKind`] of message: the robots' packets, or GRAPE's messages on
/// links of their own (`[net.link.grape]`), whose draws have keys of their own (the purpose
/// offset by [`LinkKind::purpose_offset`]) and whose chains and bookings are apart from the
/// packets' (a model of each kind, each with its state).
///
/// The values of each incoming link ([`LinkConfig::resolve_for`] its kind) are resolved when the
/// model is made: one set for every sender no override names, and one per named sender whose values
/// differ from it (shared among senders with the same values). Admitting a packet then looks
/// up its sender's set among the named ones (a binary search over the robots the overrides
/// name; none without overrides) and allocates nothing once each capacity-limited link has
/// booked as far ahead as its delay reaches.
#[derive(Clone, Debug)]
pub struct LinkModel {
    /// The run's seed.
    seed: u64,
    /// What the model carries: which values its links have and how its draws are keyed.
    kind: LinkKind,
    /// Tick length (s).
    dt_s: f64,
    /// Id of the robot this model serves.
    receiver: u32,
    /// The distinct values of the incoming links; `profiles[0]` is every unnamed sender's.
    profiles: Vec<Profile>,
    /// The index in `profiles` of each sender an override names, where it is not 0.
    named: ById<u32>,
    /// Gilbert–Elliott state of the link from each sender (index = sender id): `true` while bad.
    /// Its length is the number of robots, so it also bounds the valid sender ids.
    bad: Vec<bool>,
    /// The bookings of each capacity-limited link that has carried a packet, by sender.
    bookings: HashMap<u32, Bookings>,
}

impl LinkModel {
    /// The model of the robots' packets ([`LinkKind::Packet`]) for `receiver` in a run of
    /// `n_robots` robots (ids `0..n_robots`) with the given seed and tick length `dt_s` (s).
    /// Every link starts in the Gilbert–Elliott good state. Fails if the configuration (for
    /// `n_robots` robots) or `dt_s` is out of range.
    pub fn new(
        config: LinkConfig,
        seed: u64,
        dt_s: f64,
        receiver: u32,
        n_robots: usize,
    ) -> Result<Self, LinkConfigError> {
        Self::for_kind(LinkKind::Packet, config, seed, dt_s, receiver, n_robots)
    }

    /// [`LinkModel::new`] for messages of `kind`: with [`LinkKind::Grape`], the links have
    /// GRAPE's values ([`LinkConfig::resolve_for`]) and the draws GRAPE's keys.
    pub fn for_kind(
        kind: LinkKind,
        config: LinkConfig,
        seed: u64,
        dt_s: f64,
        receiver: u32,
        n_robots: usize,
    ) -> Result<Self, LinkConfigError> {
        config.validate(n_robots)?;
        check_tick(dt_s)?;
        let mut profiles = vec![Profile::new(
            config.resolve_from(kind, None, receiver),
            dt_s,
        )];
        let mut named = ById::new();
        let senders = config.named_robots().into_iter();
        for sender in senders.filter(|&s| s != receiver && (s as usize) < n_robots) {
            let params = config.resolve_for(kind, sender, receiver);
            let index = match profiles.iter().position(|p| p.params == params) {
                Some(0) => continue,
                Some(index) => index,
                None => {
                    profiles.push(Profile::new(params, dt_s));
                    profiles.len() - 1
                }
            };
            named.offer(sender, index as u32, |_| false);
        }
        Ok(Self {
            seed,
            kind,
            dt_s,
            receiver,
            profiles,
            named,
            bad: vec![false; n_robots],
            bookings: HashMap::new(),
        })
    }

    /// Id of the robot this model serves.
    pub fn receiver(&self) -> u32 {
        self.receiver
    }

    /// The values of the link from `sender` to this receiver.
    pub fn params(&self, sender: u32) -> &LinkParams {
        &self.profile(sender).params
    }

    /// The resolved values of the link from `sender`.
    fn profile(&self, sender: u32) -> &Profile {
        let index = self.named.get(sender).map_or(0, |&i| i as usize);
        &self.profiles[index]
    }

    /// The keys of the draw for `purpose` on the packet `sender` stamped at `sent_tick`: the
    /// purpose's key offset by the model's kind ([`LinkKind::purpose_offset`], 0 for packets).
    fn keys(&self, purpose: Purpose, sender: u32, sent_tick: u64) -> [u64; 5] {
        [
            self.seed,
            purpose.key() + self.kind.purpose_offset(),
            u64::from(sender),
            u64::from(self.receiver),
            sent_tick,
        ]
    }

    /// The delay (s) of the packet `sender` stamped at `sent_tick`: its link's constant delay
    /// plus jitter, clamped at 0; the receiver counts it in ticks on either clock.
    pub fn delay_s(&self, sender: u32, sent_tick: u64) -> f64 {
        self.copy_delay_s(Purpose::Jitter, sender, sent_tick)
    }

    /// The delay (s) of the original (`Purpose::Jitter`) or the duplicate
    /// (`Purpose::DuplicateJitter`) of a packet.
    fn copy_delay_s(&self, purpose: Purpose, sender: u32, sent_tick: u64) -> f64 {
        let params = self.params(sender);
        let keys = self.keys(purpose, sender, sent_tick);
        let jitter = match params.jitter {
            Jitter::None {} => 0.0,
            Jitter::Uniform { half_width_s } => half_width_s * (2.0 * seeded::unit(&keys) - 1.0),
            Jitter::Normal { std_s } => std_s * seeded::standard_normal(&keys),
        };
        (params.delay_s + jitter).max(0.0)
    }

    /// The delivery tick of a copy of the packet `sender` stamped at `sent_tick`:
    /// sent + max(1, round(delay / dt)), the delay drawn for `purpose`.
    fn due(&self, purpose: Purpose, sender: u32, sent_tick: u64) -> u64 {
        let ticks = (self.profile(sender).fixed_delay_ticks)
            .unwrap_or_else(|| ticks_of(self.copy_delay_s(purpose, sender, sent_tick), self.dt_s));
        sent_tick.saturating_add(ticks)
    }

    /// Decides the fate of the packet `sender` stamped at `sent_tick`, `distance_m` (m) from
    /// this receiver (what [`Loss::Range`] loses by; the other processes ignore it): the loss
    /// process (stepping the link's Gilbert–Elliott chain first if there is one), then the
    /// duplicate draw, then each copy's delivery tick and the link's capacity then. A sender
    /// id outside the run is rejected.
    pub fn admit(
        &mut self,
        sender: u32,
        sent_tick: u64,
        distance_m: f64,
    ) -> Result<Admission, UnknownSender> {
        let unknown = UnknownSender {
            sender,
            n_robots: self.bad.len(),
        };
        let transition = self.keys(Purpose::GilbertElliott, sender, sent_tick);
        let params = *self.params(sender);
        let bad = self.bad.get_mut(sender as usize).ok_or(unknown)?;
        let (p_loss, loss_purpose) = match params.loss {
            Loss::None {} => (0.0, Purpose::Loss),
            Loss::Bernoulli { p } => (p, Purpose::Loss),
            Loss::GilbertElliott {
                p_good_to_bad,
                p_bad_to_good,
                loss_good,
                loss_bad,
            } => {
                let p_switch = if *bad { p_bad_to_good } else { p_good_to_bad };
                if seeded::unit(&transition) < p_switch {
                    *bad = !*bad;
                }
                (if *bad { loss_bad } else { loss_good }, Purpose::Loss)
            }
            Loss::Range { d50_m, width_m } => (
                Loss::range_probability(distance_m, d50_m, width_m),
                Purpose::RangeLoss,
            ),
        };
        // unit() lies in [0, 1): p = 0 never happens (so its draw is skipped), p = 1 always does.
        let happens =
            |p: f64, purpose| p > 0.0 && seeded::unit(&self.keys(purpose, sender, sent_tick)) < p;
        if happens(p_loss, loss_purpose) {
            return Ok(Admission {
                original: Fate::Dropped,
                duplicate: None,
            });
        }
        let at = self.due(Purpose::Jitter, sender, sent_tick);
        let copy_at = happens(params.duplicate_p, Purpose::Duplicate).then(|| {
            self.due(Purpose::DuplicateJitter, sender, sent_tick)
                .max(at)
        });
        let original = self.book(&params, sender, sent_tick, at);
        let duplicate = copy_at.map(|at| self.book(&params, sender, sent_tick, at));
        Ok(Admission {
            original,
            duplicate,
        })
    }

    /// The fate of a copy due at `at` on the link from `sender` with values `params`: delivered
    /// then, unless the link's capacity is already booked at that tick.
    fn book(&mut self, params: &LinkParams, sender: u32, sent_tick: u64, at: u64) -> Fate {
        let Some(capacity) = params.capacity_per_tick else {
            return Fate::DeliverAt(at);
        };
        let bookings = self.bookings.entry(sender).or_default();
        if bookings.book(sent_tick, at, capacity) {
            Fate::DeliverAt(at)
        } else {
            Fate::Congested
        }
    }
}

/// A delay of `delay_s` seconds in ticks of `dt_s`: max(1, round(delay / dt)).
fn ticks_of(delay_s: f64, dt_s: f64) -> u64 {
    // The cast saturates for absurdly long delays; the delay is finite and >= 0.
    ((delay_s / dt_s).round() as u64).max(1)
}

//! The per-receiver link model: the fate (dropped, or the tick of delivery) of each packet.

use super::config::{Jitter, LinkConfig, LinkConfigError, Loss, check_tick};
use crate::seeded::{self, Purpose};

/// What the link does with one packet.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Admission {
    /// The packet is lost.
    Dropped,
    /// The packet reaches the receiver at this tick.
    DeliverAt(u64),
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

/// The link model of one receiver, applied to every directed link that ends there.
///
/// Draws are keyed by (run seed, purpose, sender, receiver, sent tick). The only state is the
/// Gilbert–Elliott chain of each incoming link, which steps once per admitted packet; packets of
/// one sender must therefore be admitted in the order they were sent (one packet per sender and
/// tick is the intended use; two packets of one sender stamped with the same tick meet the same
/// draws). Packets of different senders may be admitted in any order.
#[derive(Clone, Debug)]
pub struct LinkModel {
    /// Delay, jitter and loss of every incoming link.
    config: LinkConfig,
    /// The run's seed.
    seed: u64,
    /// Tick length (s).
    dt_s: f64,
    /// Id of the robot this model serves.
    receiver: u32,
    /// Gilbert–Elliott state of the link from each sender (index = sender id): `true` while bad.
    /// Its length is the number of robots, so it also bounds the valid sender ids.
    bad: Vec<bool>,
    /// The delay in ticks of every packet, when there is no jitter (computed once).
    fixed_delay_ticks: Option<u64>,
}

impl LinkModel {
    /// The model for `receiver` in a run of `n_robots` robots (ids `0..n_robots`) with the given
    /// seed and tick length `dt_s` (s). Every link starts in the Gilbert–Elliott good state.
    /// Fails if the configuration or `dt_s` is out of range.
    pub fn new(
        config: LinkConfig,
        seed: u64,
        dt_s: f64,
        receiver: u32,
        n_robots: usize,
    ) -> Result<Self, LinkConfigError> {
        config.validate()?;
        check_tick(dt_s)?;
        let mut model = Self {
            config,
            seed,
            dt_s,
            receiver,
            bad: vec![false; n_robots],
            fixed_delay_ticks: None,
        };
        if matches!(model.config.jitter, Jitter::None {}) {
            model.fixed_delay_ticks = Some(ticks_of(model.delay_s(0, 0), dt_s));
        }
        Ok(model)
    }

    /// Id of the robot this model serves.
    pub fn receiver(&self) -> u32 {
        self.receiver
    }

    /// The keys of the draw for `purpose` on the packet `sender` stamped at `sent_tick`.
    fn keys(&self, purpose: Purpose, sender: u32, sent_tick: u64) -> [u64; 5] {
        [
            self.seed,
            purpose.key(),
            u64::from(sender),
            u64::from(self.receiver),
            sent_tick,
        ]
    }

    /// The delay (s) of the packet `sender` stamped at `sent_tick`: constant delay plus jitter,
    /// clamped at 0; the receiver counts it in ticks on either clock.
    pub fn delay_s(&self, sender: u32, sent_tick: u64) -> f64 {
        let keys = self.keys(Purpose::Jitter, sender, sent_tick);
        let jitter = match self.config.jitter {
            Jitter::None {} => 0.0,
            Jitter::Uniform { half_width_s } => half_width_s * (2.0 * seeded::unit(&keys) - 1.0),
            Jitter::Normal { std_s } => std_s * seeded::standard_normal(&keys),
        };
        (self.config.delay_s + jitter).max(0.0)
    }

    /// Delay of a packet in ticks: max(1, round(delay / dt)).
    fn delay_ticks(&self, sender: u32, sent_tick: u64) -> u64 {
        self.fixed_delay_ticks
            .unwrap_or_else(|| ticks_of(self.delay_s(sender, sent_tick), self.dt_s))
    }

    /// Decides the fate of the packet `sender` stamped at `sent_tick`, stepping the link's
    /// Gilbert–Elliott chain first if there is one. A sender id outside the run is rejected.
    pub fn admit(&mut self, sender: u32, sent_tick: u64) -> Result<Admission, UnknownSender> {
        let unknown = UnknownSender {
            sender,
            n_robots: self.bad.len(),
        };
        let transition = self.keys(Purpose::GilbertElliott, sender, sent_tick);
        let bad = self.bad.get_mut(sender as usize).ok_or(unknown)?;
        let p_loss = match self.config.loss {
            Loss::None {} => 0.0,
            Loss::Bernoulli { p } => p,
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
                if *bad { loss_bad } else { loss_good }
            }
        };
        // unit() lies in [0, 1): p = 0 never drops (so its draw is skipped), p = 1 always does.
        if p_loss > 0.0 && seeded::unit(&self.keys(Purpose::Loss, sender, sent_tick)) < p_loss {
            Ok(Admission::Dropped)
        } else {
            let deliver_at = sent_tick.saturating_add(self.delay_ticks(sender, sent_tick));
            Ok(Admission::DeliverAt(deliver_at))
        }
    }
}

/// A delay of `delay_s` seconds in ticks of `dt_s`: max(1, round(delay / dt)).
fn ticks_of(delay_s: f64, dt_s: f64) -> u64 {
    // The cast saturates for absurdly long delays; the delay is finite and >= 0.
    ((delay_s / dt_s).round() as u64).max(1)
}

//! A receiver's inbox: admits messages through the link model and releases them when due.

use std::cmp::{Ordering, Reverse};
use std::collections::BinaryHeap;
use std::collections::binary_heap::PeekMut;

use serde::Serialize;

use super::model::{Admission, LinkModel, UnknownSender};

/// A message released to the receiver.
#[derive(Clone, Debug, PartialEq)]
pub struct Delivered<T> {
    /// Id of the robot that sent it.
    pub sender: u32,
    /// Tick the sender stamped it with.
    pub sent_tick: u64,
    /// The message itself.
    pub payload: T,
}

/// Packet counts of one receiver (or, summed with [`LinkCounters::add`], of several).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct LinkCounters {
    /// Packets offered with a valid sender id.
    pub offered: u64,
    /// Packets released to the receiver.
    pub delivered: u64,
    /// Packets the link model dropped.
    pub dropped: u64,
}

impl LinkCounters {
    /// Adds `other`'s counts to these, e.g. to total a run over its receivers.
    pub fn add(&mut self, other: LinkCounters) {
        self.offered += other.offered;
        self.delivered += other.delivered;
        self.dropped += other.dropped;
    }
}

/// Order of a waiting message: (deliver tick, sender, sent tick, offer sequence number).
type QueueKey = (u64, u32, u64, u64);

/// A message waiting for its delivery tick, ordered by its key alone.
struct Queued<T> {
    /// Reversed so that the max-heap pops the earliest key first.
    key: Reverse<QueueKey>,
    /// The message.
    payload: T,
}

impl<T> PartialEq for Queued<T> {
    fn eq(&self, other: &Self) -> bool {
        self.key == other.key
    }
}

impl<T> Eq for Queued<T> {}

impl<T> PartialOrd for Queued<T> {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl<T> Ord for Queued<T> {
    fn cmp(&self, other: &Self) -> Ordering {
        self.key.cmp(&other.key)
    }
}

/// The messages travelling to one receiver, with the link model that decides their fate.
///
/// What [`Inbox::release`] hands out at a tick depends only on which messages were offered, never
/// on the order of offers from different senders: released messages come sorted by
/// (sender, sent tick), and messages of one sender with the same sent tick keep their offer order.
/// In steady state neither offering nor releasing allocates.
pub struct Inbox<T> {
    /// Decides drops and delivery ticks.
    model: LinkModel,
    /// Admitted messages not yet released, earliest key on top.
    waiting: BinaryHeap<Queued<T>>,
    /// Buffer for the messages due at one release, reused across ticks.
    due: Vec<(u32, u64, u64, T)>,
    /// Sequence number of the next offer (breaks ties between equal (sender, sent tick)).
    next_seq: u64,
    /// Packet counts so far.
    counters: LinkCounters,
}

impl<T> Inbox<T> {
    /// An empty inbox whose messages go through `model`.
    pub fn new(model: LinkModel) -> Self {
        Self {
            model,
            waiting: BinaryHeap::new(),
            due: Vec::new(),
            next_seq: 0,
            counters: LinkCounters::default(),
        }
    }

    /// The link model, e.g. for [`LinkModel::delay_s`] or the receiver's id.
    pub fn model(&self) -> &LinkModel {
        &self.model
    }

    /// Runs the link model on a message and keeps it until its delivery tick if it is not lost.
    /// Returns what the link did with it; a sender id outside the run is rejected and not counted.
    pub fn offer(
        &mut self,
        sender: u32,
        sent_tick: u64,
        payload: T,
    ) -> Result<Admission, UnknownSender> {
        let admission = self.model.admit(sender, sent_tick)?;
        self.counters.offered += 1;
        match admission {
            Admission::Dropped => self.counters.dropped += 1,
            Admission::DeliverAt(tick) => {
                let key = (tick, sender, sent_tick, self.next_seq);
                self.next_seq += 1;
                self.waiting.push(Queued {
                    key: Reverse(key),
                    payload,
                });
            }
        }
        Ok(admission)
    }

    /// Appends to `out` every waiting message whose delivery tick is <= `now_tick`, sorted by
    /// (sender, sent tick). `out` is not cleared first.
    pub fn release(&mut self, now_tick: u64, out: &mut Vec<Delivered<T>>) {
        while let Some(top) = self.waiting.peek_mut() {
            if top.key.0.0 > now_tick {
                break;
            }
            let Queued {
                key: Reverse((_, sender, sent_tick, seq)),
                payload,
            } = PeekMut::pop(top);
            self.due.push((sender, sent_tick, seq, payload));
        }
        // Keys are unique (seq), so an unstable sort is deterministic.
        self.due
            .sort_unstable_by_key(|&(sender, sent_tick, seq, _)| (sender, sent_tick, seq));
        self.counters.delivered += self.due.len() as u64;
        out.extend(
            self.due
                .drain(..)
                .map(|(sender, sent_tick, _, payload)| Delivered {
                    sender,
                    sent_tick,
                    payload,
                }),
        );
    }

    /// Packet counts so far.
    pub fn counters(&self) -> LinkCounters {
        self.counters
    }
}

//! A receiver's inbox: admits messages through the link model and releases them when due.

use std::cmp::Reverse;
use std::collections::binary_heap::PeekMut;
use std::collections::{BinaryHeap, VecDeque};

use serde::Serialize;

use super::model::{Admission, Fate, LinkModel, UnknownSender};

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
///
/// Every packet offered is dropped or comes through the loss process; one that comes through
/// is one copy, or two if duplicated; every copy is congested, delivered or still in flight.
/// So at every moment `offered + duplicated = dropped + congested + delivered + in_flight`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct LinkCounters {
    /// Packets offered with a valid sender id.
    pub offered: u64,
    /// Copies released to the receiver (duplicates included).
    pub delivered: u64,
    /// Packets the loss process dropped.
    pub dropped: u64,
    /// Packets the link delivers twice (each is one more copy).
    pub duplicated: u64,
    /// Copies dropped because their link's capacity at their delivery tick was booked.
    pub congested: u64,
    /// Copies booked for delivery and not released yet.
    pub in_flight: u64,
}

impl LinkCounters {
    /// Adds `other`'s counts to these, e.g. to total a run over its receivers.
    pub fn add(&mut self, other: LinkCounters) {
        self.offered += other.offered;
        self.delivered += other.delivered;
        self.dropped += other.dropped;
        self.duplicated += other.duplicated;
        self.congested += other.congested;
        self.in_flight += other.in_flight;
    }

    /// The counts from `ControlMsg::link_counts`, as [`LinkCounters::as_array`] wrote them.
    pub fn from_array(counts: [u64; 6]) -> Self {
        let [
            offered,
            delivered,
            dropped,
            duplicated,
            congested,
            in_flight,
        ] = counts;
        LinkCounters {
            offered,
            delivered,
            dropped,
            duplicated,
            congested,
            in_flight,
        }
    }

    /// (offered, delivered, dropped, duplicated, congested, in flight), the order of
    /// `ControlMsg::link_counts`.
    pub fn as_array(&self) -> [u64; 6] {
        [
            self.offered,
            self.delivered,
            self.dropped,
            self.duplicated,
            self.congested,
            self.in_flight,
        ]
    }
}

/// Order of a message due beyond the calendar: (deliver tick, sender, sent tick, offer sequence
/// number).
type QueueKey = (u64, u32, u64, u64);

/// A message due beyond the calendar: its key and the slot of [`Inbox::slots`] that holds it, so
/// the heap moves these small entries, not the messages.
type Waiting = Reverse<(QueueKey, usize)>;

/// How many ticks ahead the calendar reaches. Links delay by a tick or a few, so nearly every
/// message is booked in O(1); one due later (a delay of seconds) waits in the heap instead.
const CALENDAR_TICKS: u64 = 256;

/// The messages travelling to one receiver, with the link model that decides their fate.
///
/// What [`Inbox::release`] hands out at a tick depends only on which messages were offered, never
/// on the order of offers from different senders: released messages come sorted by
/// (sender, sent tick), and messages of one sender with the same sent tick keep their offer order
/// (a duplicate released at the same tick as its original comes after it).
/// In steady state neither offering nor releasing allocates, and a message due within the
/// calendar is moved once, when it is offered: it is released where it waited.
pub struct Inbox<T> {
    /// Decides drops and delivery ticks.
    model: LinkModel,
    /// Admitted messages due within [`CALENDAR_TICKS`] of `calendar_start`, by delivery tick and
    /// in offer order: `calendar[i]` holds those due at `calendar_start + i`.
    calendar: VecDeque<Vec<Delivered<T>>>,
    /// The tick of `calendar[0]`: the one after the last release.
    calendar_start: u64,
    /// Emptied days of the calendar, kept for reuse.
    spare_days: Vec<Vec<Delivered<T>>>,
    /// Admitted messages due later than the calendar reaches, earliest key on top (reversed
    /// for the max-heap).
    waiting: BinaryHeap<Waiting>,
    /// The messages of `waiting`, each in a slot; free slots are listed in `free`.
    slots: Vec<Option<T>>,
    free: Vec<usize>,
    /// What [`Inbox::release`] is handing out (empty between two calls).
    released: Vec<Delivered<T>>,
    /// Sequence number of the next offer (breaks ties between equal (sender, sent tick) in
    /// `waiting`).
    next_seq: u64,
    /// Packet counts so far.
    counters: LinkCounters,
}

impl<T> Inbox<T> {
    /// An empty inbox whose messages go through `model`.
    pub fn new(model: LinkModel) -> Self {
        Self {
            model,
            calendar: VecDeque::new(),
            calendar_start: 0,
            spare_days: Vec::new(),
            waiting: BinaryHeap::new(),
            slots: Vec::new(),
            free: Vec::new(),
            released: Vec::new(),
            next_seq: 0,
            counters: LinkCounters::default(),
        }
    }

    /// The link model, e.g. for [`LinkModel::delay_s`] or the receiver's id.
    pub fn model(&self) -> &LinkModel {
        &self.model
    }

    /// Runs the link model on a message from `sender` stamped `sent_tick`, `distance_m` (m)
    /// from the receiver, and keeps each copy the link delivers until its delivery tick (a
    /// duplicate is a clone of the payload). Returns what the link did with it; a sender id
    /// outside the run is rejected and not counted.
    pub fn offer(
        &mut self,
        sender: u32,
        sent_tick: u64,
        distance_m: f64,
        payload: T,
    ) -> Result<Admission, UnknownSender>
    where
        T: Clone,
    {
        let admission = self.model.admit(sender, sent_tick, distance_m)?;
        self.counters.offered += 1;
        if admission.duplicate.is_some() {
            self.counters.duplicated += 1;
        }
        let original = self.count(admission.original);
        let copy = admission.duplicate.and_then(|fate| self.count(fate));
        match (original, copy) {
            (Some(first), Some(second)) => {
                self.book(first, sender, sent_tick, payload.clone());
                self.book(second, sender, sent_tick, payload);
            }
            (Some(tick), None) | (None, Some(tick)) => self.book(tick, sender, sent_tick, payload),
            (None, None) => {}
        }
        Ok(admission)
    }

    /// Counts a copy the link did not deliver; returns the delivery tick of one it does.
    fn count(&mut self, fate: Fate) -> Option<u64> {
        match fate {
            Fate::Dropped => self.counters.dropped += 1,
            Fate::Congested => self.counters.congested += 1,
            Fate::DeliverAt(tick) => return Some(tick),
        }
        None
    }

    /// Keeps a copy of the message `sender` stamped `sent_tick` until tick `tick`.
    fn book(&mut self, tick: u64, sender: u32, sent_tick: u64, payload: T) {
        self.counters.in_flight += 1;
        let day = tick.saturating_sub(self.calendar_start);
        if day < CALENDAR_TICKS {
            let day = day as usize;
            while self.calendar.len() <= day {
                let empty = self.spare_days.pop().unwrap_or_default();
                self.calendar.push_back(empty);
            }
            self.calendar[day].push(Delivered {
                sender,
                sent_tick,
                payload,
            });
        } else {
            let slot = match self.free.pop() {
                Some(slot) => {
                    self.slots[slot] = Some(payload);
                    slot
                }
                None => {
                    self.slots.push(Some(payload));
                    self.slots.len() - 1
                }
            };
            let seq = self.next_seq;
            self.next_seq += 1;
            self.waiting
                .push(Reverse(((tick, sender, sent_tick, seq), slot)));
        }
    }

    /// Lends `read` the messages whose delivery tick is <= `now_tick` and that no earlier call
    /// released, sorted by (sender, sent tick), then drops them (while they are still in cache).
    pub fn release<R>(&mut self, now_tick: u64, read: impl FnOnce(&[Delivered<T>]) -> R) -> R {
        // For one (sender, sent tick) the link draws one delivery tick, and every message of the
        // heap due at a tick was offered before any of the calendar's due then: heap first, then
        // the days in order, keeps offer order within each (sender, sent tick) for the stable sort.
        while let Some(top) = self.waiting.peek_mut() {
            let Reverse(((deliver, sender, sent_tick, _), slot)) = *top;
            if deliver > now_tick {
                break;
            }
            PeekMut::pop(top);
            self.free.push(slot);
            // Every slot in the heap holds its message until it is released here.
            if let Some(payload) = self.slots[slot].take() {
                self.released.push(Delivered {
                    sender,
                    sent_tick,
                    payload,
                });
            }
        }
        while self.calendar_start <= now_tick {
            let Some(mut day) = self.calendar.pop_front() else {
                self.calendar_start = now_tick.saturating_add(1);
                break;
            };
            if self.released.is_empty() {
                std::mem::swap(&mut self.released, &mut day);
            } else {
                self.released.append(&mut day);
            }
            self.spare_days.push(day);
            self.calendar_start += 1;
        }
        let key = |d: &Delivered<T>| (d.sender, d.sent_tick);
        if !self.released.is_sorted_by_key(key) {
            self.released.sort_by_key(key);
        }
        let released = self.released.len() as u64;
        self.counters.delivered += released;
        self.counters.in_flight -= released;
        let result = read(&self.released);
        self.released.clear();
        result
    }

    /// Packet counts so far.
    pub fn counters(&self) -> LinkCounters {
        self.counters
    }
}

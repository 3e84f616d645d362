//! Robots' states on iceoryx2 blackboards: robot `id` writes its [`StateMsg`] to the blackboard
//! `state/<id>`, and a robot that needs only a peer's state (not its GRAPE message) reads it
//! there instead of subscribing to the peer's publish-subscribe service.
//!
//! Why: every publisher × subscriber pair of publish-subscribe costs both ends on every tick
//! (the subscriber two receive calls, the publisher a visit to reclaim the samples the
//! subscriber returned), and a follower in a packed cluster hears dozens of peers. A blackboard
//! entry is one lock-free value in shared memory: the writer stores without knowing its readers,
//! a reader loads a copy.
//!
//! A board has one entry per life of its robot, a [`BoardSlot`]: the robot's last two states,
//! the life and the sequence number of the latest. (A robot started again after a kill begins a
//! new life on a fresh entry: iceoryx2 keeps an entry's write access with the process that took
//! it, even after that process died.) In lockstep a robot writes once per tick and reads its
//! peers once per tick, and no robot starts tick k + 1 before every robot has finished tick k,
//! so between two reads of a reader a peer writes at most twice (its packet of the tick before
//! and perhaps that of this tick): the entry's two states always hold everything the reader has
//! not seen, and every state reaches every reader exactly once. With the realtime clock a
//! reader hears the newest two states of each peer. One entry rather than two written in turn:
//! a reader's visit to a peer is one check and one load of one entry, and each visit is a cold
//! touch of that peer's shared memory.

use std::time::{Duration, Instant};

use iceoryx2::port::reader::{BlackboardValue, EntryHandle, Reader};
use iceoryx2::port::writer::{EntryHandleMut, Writer, WriterCreateError};
use iceoryx2::prelude::{Node, ServiceName, ZeroCopySend, ipc};
use iceoryx2::service::builder::blackboard::{BlackboardCreateError, BlackboardOpenError};
use iceoryx2::service::port_factory::blackboard::PortFactory;

use super::namespace::agent_node_name;
use super::{IceoryxError, RunNamespace};
use crate::message::{RobotId, StateMsg};

/// How many times one robot's process can start in a run: the first start and
/// `LIVES - 1` restarts.
pub const LIVES: usize = 8;

/// A board's keys: life `l` writes key `l`.
type Key = u8;

/// One entry of a robot's board.
#[repr(C)]
#[derive(ZeroCopySend, Clone, Copy, Debug, PartialEq)]
pub struct BoardSlot {
    /// The writer's state before the latest (meaningless while `sequence` < 2), and the latest.
    pub states: [StateMsg; 2],
    /// The writing process's life: 0 for the robot's first process, 1 after one restart, ….
    pub life: u64,
    /// How many states this life has written, the latest included; 0: never written.
    pub sequence: u64,
}

impl BoardSlot {
    /// What a board holds before its robot writes.
    const EMPTY: BoardSlot = BoardSlot {
        states: [StateMsg::ZEROED; 2],
        life: 0,
        sequence: 0,
    };

    /// The states held, each with the order in which the board's states were written
    /// ((life, sequence)), oldest first.
    fn written(&self) -> impl Iterator<Item = ((u64, u64), StateMsg)> + '_ {
        let previous =
            (self.sequence >= 2).then(|| ((self.life, self.sequence - 1), self.states[0]));
        let latest = (self.sequence >= 1).then(|| ((self.life, self.sequence), self.states[1]));
        previous.into_iter().chain(latest)
    }

    /// The order of the latest state.
    fn order(&self) -> (u64, u64) {
        (self.life, self.sequence)
    }

    fn is_written(&self) -> bool {
        self.sequence > 0
    }
}

type BoardService = PortFactory<ipc::Service, Key>;

/// Retries that only yield the processor before the wait between retries becomes a sleep.
const YIELDING_RETRIES: usize = 16;

/// The pause between two retries after the first [`YIELDING_RETRIES`].
const RETRY_PAUSE: Duration = Duration::from_millis(1);

/// Opens robot `id`'s board, creating it if it does not exist yet: a reader may come first.
///
/// It keeps trying while another process is creating the board, up to the run's
/// [`super::namespace::CREATION_TIMEOUT`], as iceoryx2's own `open_or_create` does. Between
/// the creator's writing the board's description and making its shared memory, the board
/// looks corrupted to an opener and exists to a creator. That takes microseconds, but while
/// hundreds of processes start on two cores the creator can be descheduled in between for
/// longer (6 ms seen): a hundred immediate retries, the budget before, took about 11 ms and
/// ran out in 3 of 9 runs that started 200 and then 500 agents.
fn open(
    node: &Node<ipc::Service>,
    ns: &RunNamespace,
    id: RobotId,
    max_readers: usize,
) -> Result<(ServiceName, BoardService), IceoryxError> {
    let name = ns.service_name(&["state", &id.to_string()])?;
    let (started, patience) = (Instant::now(), ns.config().global.creation_timeout);
    let mut last = String::new();
    for attempt in 0.. {
        let opened = node
            .service_builder(&name)
            .blackboard_opener::<Key>()
            .max_readers(max_readers)
            .open();
        // What the other process is doing if we cannot have the board yet.
        last = match opened {
            Ok(service) => return Ok((name, service)),
            // Not there, or not finished (a creator halfway looks corrupted): make it.
            Err(
                BlackboardOpenError::DoesNotExist | BlackboardOpenError::ServiceInCorruptedState,
            ) => match create(node, &name, max_readers) {
                Ok(service) => return Ok((name, service)),
                // Someone else is making it or made it since we looked: open it.
                Err(
                    e @ (BlackboardCreateError::AlreadyExists
                    | BlackboardCreateError::IsBeingCreatedByAnotherInstance),
                ) => format!("{e:?}"),
                Err(e) => return Err(IceoryxError::service(&name, format!("{e:?}"))),
            },
            // Being made or being removed by another process: wait for it.
            Err(
                e @ (BlackboardOpenError::HangsInCreation
                | BlackboardOpenError::IsMarkedForDestruction),
            ) => format!("{e:?}"),
            Err(e) => return Err(IceoryxError::service(&name, format!("{e:?}"))),
        };
        if started.elapsed() >= patience {
            break;
        }
        if attempt < YIELDING_RETRIES {
            std::thread::yield_now();
        } else {
            std::thread::sleep(RETRY_PAUSE);
        }
    }
    Err(IceoryxError::service(
        &name,
        format!("still being created by another process after {patience:?} ({last})"),
    ))
}

/// Creates robot `name`'s board for `max_readers` readers, both lives empty.
fn create(
    node: &Node<ipc::Service>,
    name: &ServiceName,
    max_readers: usize,
) -> Result<BoardService, BlackboardCreateError> {
    (0..LIVES)
        .fold(
            node.service_builder(name)
                .blackboard_creator::<Key>()
                .max_readers(max_readers)
                .max_nodes(max_readers + 1),
            |builder, k| builder.add::<BoardSlot>(k as Key, BoardSlot::EMPTY),
        )
        .create()
}

/// A robot's end of its own board.
pub struct StateWriter {
    entry: EntryHandleMut<ipc::Service, Key, BoardSlot>,
    life: u64,
    sequence: u64,
    /// The state written last.
    latest: StateMsg,
    /// Kept for as long as the entry handles: the board's one writer port.
    _writer: Writer<ipc::Service, Key>,
}

impl StateWriter {
    /// Robot `id`'s writer of its board (`max_readers`: every robot of the run must pass the
    /// same). A robot whose earlier process was killed finds that process's writer still
    /// registered: it removes what the dead process left in the run, then writes the first
    /// life that nobody wrote or took yet.
    pub fn new(
        node: &Node<ipc::Service>,
        ns: &RunNamespace,
        id: RobotId,
        max_readers: usize,
    ) -> Result<Self, IceoryxError> {
        let (name, service) = open(node, ns, id, max_readers)?;
        let writer = match service.writer_builder().create() {
            Err(WriterCreateError::ExceedsMaxSupportedWriters) => {
                ns.remove_dead_node(&agent_node_name(id));
                service.writer_builder().create()
            }
            other => other,
        }
        .map_err(|e| IceoryxError::port(&name, "writer", format!("{e:?}")))?;
        // A life is used once: one whose first state is on the board belonged to an earlier
        // process, whether that process died or ended cleanly.
        let (_look, lives) = read_lives(&service, &name)?;
        let mut last = String::from("no life left");
        for life in (0..LIVES).filter(|&l| !lives[l].get().is_written()) {
            match writer.entry::<BoardSlot>(&(life as Key)) {
                Ok(entry) => {
                    return Ok(StateWriter {
                        entry,
                        life: life as u64,
                        sequence: 0,
                        latest: StateMsg::ZEROED,
                        _writer: writer,
                    });
                }
                Err(e) => last = format!("{e:?}"),
            }
        }
        Err(IceoryxError::port(
            &name,
            "writer entry",
            format!("all {LIVES} lives of the robot are taken ({last})"),
        ))
    }

    /// Writes `state` as the latest, keeping the one before it beside it.
    pub fn write(&mut self, state: &StateMsg) {
        self.sequence += 1;
        let slot = BoardSlot {
            states: [self.latest, *state],
            life: self.life,
            sequence: self.sequence,
        };
        self.entry.update_with_copy(slot);
        self.latest = *state;
    }
}

/// One robot's reader of a peer's board.
///
/// Laid out for the tick's walk over a robot's peers: the entry of the life read now is held
/// inline, so a visit loads the reader and then the peer's shared memory, with no box or vector
/// of entries in between (those two extra cold loads were half the cost of reading a board at
/// N = 500).
pub struct StateReader {
    /// The entry of the life read now: the newest one whose first state was written.
    current: LifeEntry,
    /// The entries of the lives after it, the next one last: a restart writes the next life.
    later: Vec<LifeEntry>,
    /// The current life's entry as last loaded: it is loaded again only when its writer has
    /// changed it since (one atomic load to tell).
    held: BlackboardValue<BoardSlot>,
    /// The order of the newest state handed on (or present when the reader was made).
    seen: (u64, u64),
    /// Kept for as long as the entry handles; never touched by a tick.
    _reader: Box<Reader<ipc::Service, Key>>,
}

impl StateReader {
    /// A reader of `peer`'s board. What the board holds now is not handed on: like a new
    /// subscription, a new reader hears what is written from now on.
    pub fn new(
        node: &Node<ipc::Service>,
        ns: &RunNamespace,
        peer: RobotId,
        max_readers: usize,
    ) -> Result<Self, IceoryxError> {
        let (name, service) = open(node, ns, peer, max_readers)?;
        let (reader, mut later) = read_lives(&service, &name)?;
        later.reverse();
        let mut current = later
            .pop()
            .ok_or_else(|| IceoryxError::port(&name, "reader entry", "the board has no entries"))?;
        advance(&mut current, &mut later);
        let held = current.get();
        Ok(StateReader {
            current,
            later,
            seen: held.order(),
            held,
            _reader: Box::new(reader),
        })
    }

    /// Hands on every state written since the last call, oldest first. A peer that wrote
    /// nothing new may have started a new life (a restart): then its new life is read.
    pub fn receive(&mut self, mut sink: impl FnMut(StateMsg)) {
        if !self.current.is_up_to_date(&self.held) {
            self.held = self.current.get();
        }
        if self.hand_on(&mut sink) {
            return;
        }
        if advance(&mut self.current, &mut self.later) {
            self.held = self.current.get();
            self.hand_on(&mut sink);
        }
    }

    /// Hands on the held states newer than the last one handed on; returns whether any was.
    fn hand_on(&mut self, sink: &mut impl FnMut(StateMsg)) -> bool {
        let StateReader { held, seen, .. } = self;
        let mut any = false;
        for (order, state) in held.written() {
            if order > *seen {
                *seen = order;
                sink(state);
                any = true;
            }
        }
        any
    }
}

/// Moves `current` on to the newest of the `later` lives (the next one last) whose first state
/// is written; returns whether it moved.
fn advance(current: &mut LifeEntry, later: &mut Vec<LifeEntry>) -> bool {
    let mut moved = false;
    while let Some(next) = later.pop_if(|e| e.get().is_written()) {
        *current = next;
        moved = true;
    }
    moved
}

/// One life's entry, as a reader sees it.
type LifeEntry = EntryHandle<ipc::Service, Key, BoardSlot>;

/// A reader of board `service` (named `name`) and every life's entry.
fn read_lives(
    service: &BoardService,
    name: &ServiceName,
) -> Result<(Reader<ipc::Service, Key>, Vec<LifeEntry>), IceoryxError> {
    let reader = service
        .reader_builder()
        .create()
        .map_err(|e| IceoryxError::port(name, "reader", format!("{e:?}")))?;
    let entry = |k: Key| {
        reader
            .entry::<BoardSlot>(&k)
            .map_err(|e| IceoryxError::port(name, "reader entry", format!("{e:?}")))
    };
    let lives = (0..LIVES)
        .map(|l| entry(l as Key))
        .collect::<Result<Vec<_>, IceoryxError>>()?;
    Ok((reader, lives))
}

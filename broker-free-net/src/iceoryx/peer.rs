//! Robot-to-robot packets over iceoryx2: [`PeerLinks`] implements [`Transport`], hearing the
//! peers whose GRAPE messages a robot needs over publish-subscribe and every other peer on its
//! state board ([`super::board`]).
//!
//! Every robot owns one service, `peer/<id>`, with a `[u16]` payload and a [`PacketHeader`] user
//! header: the header carries the [`StateMsg`] and the GRAPE message's fixed part (sender, σ^i,
//! τ^i), the slice carries the partition Π^i followed, when the header says so, by the liveness
//! ages of the same length (empty for a robot without a GRAPE message), and one board,
//! `state/<id>`, with its latest states. A robot hears exactly the peers it subscribed to;
//! every publisher × subscriber pair costs iceoryx2 a shared-memory connection that both ends
//! visit on every tick, a board reader one load per entry, so a robot hears whole only the
//! peers whose GRAPE messages it needs, and subscribes to the peers that can be in range, not
//! to everyone.
//!
//! Nothing a peer sends is trusted here: a header with garbage fields and a slice of any length
//! are handed on as they came; [`StateMsg::check`] and [`GrapeMsg::check`] reject them.

use std::ops::Range;
use std::sync::Arc;

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{Node, ServiceName, ZeroCopySend, ipc};
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;

use super::board::{StateReader, StateWriter};
use super::{IceoryxError, RunNamespace};
use crate::by_id::ById;
use crate::message::{AGE_UNKNOWN, GrapeHeader, GrapeMsg, Packet, RobotId, StateMsg};
use crate::transport::Transport;

/// Samples a subscriber keeps per peer; the oldest is overwritten when full (safe overflow).
const BUFFER: usize = 4;

/// The fixed part of a [`Packet`] as it sits in shared memory in front of the partition slice.
#[repr(C)]
#[derive(ZeroCopySend, Clone, Copy, Debug, PartialEq)]
pub struct PacketHeader {
    /// The sender's state.
    pub state: StateMsg,
    /// The GRAPE header; meaningful only when `has_grape` is non-zero.
    pub grape: GrapeHeader,
    /// Non-zero when the packet carries a GRAPE message (then the slice starts with Π^i).
    pub has_grape: u8,
    /// Non-zero when the slice continues with the liveness ages after Π^i.
    pub has_liveness: u8,
    /// Padding, always zero.
    pub reserved: [u8; 6],
}

impl Default for PacketHeader {
    /// An all-zero header, what iceoryx2 writes before [`PeerLinks::publish`] fills it.
    fn default() -> Self {
        PacketHeader {
            state: StateMsg::ZEROED,
            grape: GrapeHeader {
                sender: 0,
                evolution: 0,
                stamp: 0.0,
                tick: 0,
            },
            has_grape: 0,
            has_liveness: 0,
            reserved: [0; 6],
        }
    }
}

impl PacketHeader {
    /// The header of `packet`.
    pub fn of(packet: &Packet) -> PacketHeader {
        let mut header = PacketHeader {
            state: packet.state,
            ..PacketHeader::default()
        };
        if let Some(grape) = &packet.grape {
            header.grape = grape.header;
            header.has_grape = 1;
            header.has_liveness = u8::from(grape.liveness.is_some());
        }
        header
    }

    /// The packet this header and `slice` stand for. The slice is dropped when the header says
    /// there is no GRAPE message; with liveness ages it is split in two halves (an odd length
    /// gives the partition one entry more, which the receiver's checks reject).
    pub fn packet(&self, slice: &[u16]) -> Packet {
        let grape = (self.has_grape != 0).then(|| {
            let split = if self.has_liveness != 0 {
                slice.len() - slice.len() / 2
            } else {
                slice.len()
            };
            let (partition, ages) = slice.split_at(split);
            Arc::new(GrapeMsg {
                header: self.grape,
                partition: Arc::from(partition),
                liveness: (self.has_liveness != 0).then(|| Arc::from(ages)),
            })
        });
        Packet {
            state: self.state,
            grape,
        }
    }
}

/// How the `peer/<id>` services are sized. Every robot of a run must pass the same sizing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PeerSizing {
    /// The partition length (leader slots); a publisher cannot send a longer partition.
    pub partition_len: usize,
    /// How many robots may subscribe to one robot's publish-subscribe service: those that hear
    /// its whole packets plus a few spare. Publishing visits every subscriber slot, so this is
    /// kept to who can subscribe (a run's leaders), not the whole team.
    pub max_subscribers: usize,
    /// How many robots may read one robot's state board at once: those that hear peers on
    /// boards, plus a few spare. Every reader takes a slot of about 160 bytes in the board's
    /// shared memory, which each of its readers maps, so the slots are kept to who can read.
    pub max_readers: usize,
    /// The boards of robots `0..wide_boards` allow `extra_readers` more readers than the others
    /// (the boards of a run's targets, which its leaders read as well).
    pub wide_boards: RobotId,
    /// See `wide_boards`.
    pub extra_readers: usize,
    /// How many publishers one robot's service allows: 1 plus spare for test peers (use 4).
    pub max_publishers: usize,
}

impl PeerSizing {
    /// How many readers robot `id`'s board allows.
    pub fn board_readers(&self, id: RobotId) -> usize {
        if id < self.wide_boards {
            self.max_readers + self.extra_readers
        } else {
            self.max_readers
        }
    }
}

type PeerService = PortFactory<ipc::Service, [u16], PacketHeader>;
type PeerSubscriber = Subscriber<ipc::Service, [u16], PacketHeader>;

/// How a robot hears one peer. The links are walked every tick, and most are board readers
/// (every link of a follower): a reader sits inline, so visiting it touches the link's own
/// place in the vector and then the peer's shared memory; a subscriber, hundreds of bytes that
/// a tick reaches through iceoryx2's own pointers anyway, is boxed.
#[expect(
    clippy::large_enum_variant,
    reason = "the board reader is inline on purpose: it is the common link, visited every tick"
)]
enum Link {
    /// Whole packets over the peer's publish-subscribe service.
    Whole(Box<(ServiceName, PeerSubscriber)>),
    /// The peer's states on its board.
    State(StateReader),
}

/// One robot's end of the iceoryx2 peer network: its publisher, its board, and a link per peer
/// it hears.
pub struct PeerLinks<'n> {
    node: &'n Node<ipc::Service>,
    ns: &'n RunNamespace,
    sizing: PeerSizing,
    name: ServiceName,
    publisher: Publisher<ipc::Service, [u16], PacketHeader>,
    board: StateWriter,
    me: RobotId,
    /// The peers heard whole; every other peer is heard on its board.
    whole: Range<RobotId>,
    /// Links by peer id, so that receiving visits peers in ascending order.
    links: ById<Link>,
}

impl<'n> PeerLinks<'n> {
    /// Robot `me`'s links: opens (or creates) its own service, publisher and board, then hears
    /// every peer in `hears`: the peers in `whole` (a leader's fellow leaders, whose GRAPE
    /// messages it needs) over publish-subscribe, the others on their boards. The robots of
    /// `whole` hear each other whole, so a robot publishes whole packets only if it is in
    /// `whole` itself. Services are opened or created with the same settings on every side, so
    /// the order in which robots start does not matter.
    pub fn new(
        node: &'n Node<ipc::Service>,
        ns: &'n RunNamespace,
        me: RobotId,
        hears: &[RobotId],
        whole: Range<RobotId>,
        sizing: PeerSizing,
    ) -> Result<Self, IceoryxError> {
        let (name, service) = open(node, ns, me, sizing)?;
        let board = StateWriter::new(node, ns, me, sizing.board_readers(me))?;
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len((2 * sizing.partition_len).max(1))
            .create()
            .map_err(|e| IceoryxError::port(&name, "publisher", e))?;
        let mut links = PeerLinks {
            node,
            ns,
            sizing,
            name,
            publisher,
            board,
            me,
            whole,
            links: ById::new(),
        };
        for &peer in hears {
            links.subscribe(peer)?;
        }
        Ok(links)
    }

    /// Whether this robot hears `peer`.
    pub fn is_subscribed(&self, peer: RobotId) -> bool {
        self.links.contains(peer)
    }
}

/// Opens or creates robot `id`'s service.
fn open(
    node: &Node<ipc::Service>,
    ns: &RunNamespace,
    id: RobotId,
    sizing: PeerSizing,
) -> Result<(ServiceName, PeerService), IceoryxError> {
    let name = ns.service_name(&["peer", &id.to_string()])?;
    let service = node
        .service_builder(&name)
        .publish_subscribe::<[u16]>()
        .user_header::<PacketHeader>()
        .max_publishers(sizing.max_publishers)
        .max_subscribers(sizing.max_subscribers)
        .max_nodes(sizing.max_publishers + sizing.max_subscribers)
        .subscriber_max_buffer_size(BUFFER)
        .subscriber_max_borrowed_samples(1)
        .enable_safe_overflow(true)
        .history_size(0)
        .open_or_create()
        .map_err(|e| IceoryxError::service(&name, e))?;
    Ok((name, service))
}

impl Transport for PeerLinks<'_> {
    type Error = IceoryxError;

    /// Writes the state to this robot's board and, if peers may hear this robot whole, the
    /// header, the partition and the liveness ages straight into a loaned shared-memory sample.
    fn publish(&mut self, packet: &Packet) -> Result<(), IceoryxError> {
        self.board.write(&packet.state);
        if !self.whole.contains(&self.me) {
            return Ok(());
        }
        let partition: &[u16] = packet.grape.as_ref().map_or(&[], |g| &g.partition);
        let ages: &[u16] = packet
            .grape
            .as_ref()
            .and_then(|g| g.liveness.as_deref())
            .unwrap_or(&[]);
        let mut sample = self
            .publisher
            .loan_slice_uninit(partition.len() + ages.len())
            .map_err(|e| IceoryxError::send(&self.name, e))?;
        *sample.user_header_mut() = PacketHeader::of(packet);
        let mut values = partition.iter().chain(ages).copied();
        sample
            .write_from_fn(|_| values.next().unwrap_or(AGE_UNKNOWN))
            .send()
            .map_err(|e| IceoryxError::send(&self.name, e))?;
        Ok(())
    }

    /// Starts hearing `peer`: subscribes to its service or opens a reader of its board. Packets
    /// `peer` sent before are not delivered.
    fn subscribe(&mut self, peer: RobotId) -> Result<(), IceoryxError> {
        let (node, ns, sizing) = (self.node, self.ns, self.sizing);
        let whole = self.whole.contains(&peer);
        self.links.try_insert_with(peer, || {
            Ok(if whole {
                let (name, service) = open(node, ns, peer, sizing)?;
                let subscriber = service
                    .subscriber_builder()
                    .buffer_size(BUFFER)
                    .create()
                    .map_err(|e| IceoryxError::port(&name, "subscriber", e))?;
                Link::Whole(Box::new((name, subscriber)))
            } else {
                Link::State(StateReader::new(
                    node,
                    ns,
                    peer,
                    sizing.board_readers(peer),
                )?)
            })
        })
    }

    /// Stops hearing `peer`; its packets not yet received are lost.
    fn unsubscribe(&mut self, peer: RobotId) -> Result<(), IceoryxError> {
        self.links.remove(peer);
        Ok(())
    }

    /// Drains every link, peers in ascending id order, each peer's packets in send order.
    fn receive(&mut self, sink: &mut dyn FnMut(RobotId, &Packet)) -> Result<(), IceoryxError> {
        for (peer, link) in self.links.iter_mut() {
            match link {
                Link::Whole(whole) => {
                    let (name, subscriber) = &**whole;
                    while let Some(sample) = subscriber
                        .receive()
                        .map_err(|e| IceoryxError::receive(name, e))?
                    {
                        sink(peer, &sample.user_header().packet(sample.payload()));
                    }
                }
                Link::State(reader) => {
                    reader.receive(|state| sink(peer, &Packet { state, grape: None }));
                }
            }
        }
        Ok(())
    }
}

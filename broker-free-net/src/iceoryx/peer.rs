//! Robot-to-robot packets over iceoryx2 publish-subscribe: [`PeerLinks`] implements
//! [`Transport`].
//!
//! Every robot owns one service, `peer/<id>`, with a `[u16]` payload and a [`PacketHeader`] user
//! header: the header carries the [`StateMsg`] and the GRAPE message's fixed part (sender, σ^i,
//! τ^i), the slice carries the partition Π^i followed, when the header says so, by the liveness
//! ages of the same length (empty for a robot without a GRAPE message). A robot
//! hears exactly the peers it subscribed to; every publisher × subscriber pair costs iceoryx2 a
//! shared-memory connection, so subscribe to the peers that can be in range, not to everyone.
//!
//! Nothing a peer sends is trusted here: a header with garbage fields and a slice of any length
//! are handed on as they came; [`StateMsg::check`] and [`GrapeMsg::check`] reject them.

use std::collections::BTreeMap;
use std::sync::Arc;

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{Node, ServiceName, ZeroCopySend, ipc};
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;

use super::{IceoryxError, RunNamespace};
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
            state: StateMsg {
                sender: 0,
                role: 0,
                flags: 0,
                reserved: [0; 2],
                cluster: 0,
                tick: 0,
                position: [0.0; 2],
                offset: [0.0; 2],
            },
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
            GrapeMsg {
                header: self.grape,
                partition: Arc::from(partition),
                liveness: (self.has_liveness != 0).then(|| Arc::from(ages)),
            }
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
    /// How many robots may subscribe to one robot: the run's robot count plus a few spare.
    pub max_subscribers: usize,
    /// How many publishers one robot's service allows: 1 plus spare for test peers (use 4).
    pub max_publishers: usize,
}

type PeerService = PortFactory<ipc::Service, [u16], PacketHeader>;
type PeerSubscriber = Subscriber<ipc::Service, [u16], PacketHeader>;

/// One robot's end of the iceoryx2 peer network: its publisher and a subscriber per peer it hears.
pub struct PeerLinks<'n> {
    node: &'n Node<ipc::Service>,
    ns: &'n RunNamespace,
    sizing: PeerSizing,
    name: ServiceName,
    publisher: Publisher<ipc::Service, [u16], PacketHeader>,
    /// Subscribers by peer id, so that receiving visits peers in ascending order.
    subscribers: BTreeMap<RobotId, (ServiceName, PeerSubscriber)>,
    /// Whether received packets keep their GRAPE part (see [`PeerLinks::states_only`]).
    with_grape: bool,
}

impl<'n> PeerLinks<'n> {
    /// Robot `me`'s links: opens (or creates) its own service and publisher, then subscribes to
    /// every peer in `hears`. Services are opened or created with the same settings on every side,
    /// so the order in which robots start does not matter.
    pub fn new(
        node: &'n Node<ipc::Service>,
        ns: &'n RunNamespace,
        me: RobotId,
        hears: &[RobotId],
        sizing: PeerSizing,
    ) -> Result<Self, IceoryxError> {
        let (name, service) = open(node, ns, me, sizing)?;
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
            subscribers: BTreeMap::new(),
            with_grape: true,
        };
        for &peer in hears {
            links.subscribe(peer)?;
        }
        Ok(links)
    }

    /// These links for a robot that takes no part in GRAPE: received packets carry the sender's
    /// state alone, so that the partition and liveness slices are not copied out of shared
    /// memory only to be dropped.
    pub fn states_only(mut self) -> Self {
        self.with_grape = false;
        self
    }

    /// Whether this robot hears `peer`.
    pub fn is_subscribed(&self, peer: RobotId) -> bool {
        self.subscribers.contains_key(&peer)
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

    /// Writes the header, the partition and the liveness ages straight into a loaned
    /// shared-memory sample.
    fn publish(&mut self, packet: &Packet) -> Result<(), IceoryxError> {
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
        let all = partition.iter().chain(ages);
        let mut values = all.copied();
        sample
            .write_from_fn(|_| values.next().unwrap_or(AGE_UNKNOWN))
            .send()
            .map_err(|e| IceoryxError::send(&self.name, e))?;
        Ok(())
    }

    /// Opens (or creates) `peer`'s service and subscribes to it. Packets `peer` sent before are
    /// not delivered.
    fn subscribe(&mut self, peer: RobotId) -> Result<(), IceoryxError> {
        if self.subscribers.contains_key(&peer) {
            return Ok(());
        }
        let (name, service) = open(self.node, self.ns, peer, self.sizing)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(BUFFER)
            .create()
            .map_err(|e| IceoryxError::port(&name, "subscriber", e))?;
        self.subscribers.insert(peer, (name, subscriber));
        Ok(())
    }

    /// Drops the subscriber of `peer`; its packets not yet received are lost.
    fn unsubscribe(&mut self, peer: RobotId) -> Result<(), IceoryxError> {
        self.subscribers.remove(&peer);
        Ok(())
    }

    /// Drains every subscriber, peers in ascending id order, each peer's packets in send order.
    fn receive(&mut self, sink: &mut dyn FnMut(RobotId, Packet)) -> Result<(), IceoryxError> {
        for (&peer, (name, subscriber)) in &self.subscribers {
            while let Some(sample) = subscriber
                .receive()
                .map_err(|e| IceoryxError::receive(name, e))?
            {
                let header = sample.user_header();
                let packet = if self.with_grape {
                    header.packet(sample.payload())
                } else {
                    Packet {
                        state: header.state,
                        grape: None,
                    }
                };
                sink(peer, packet);
            }
        }
        Ok(())
    }
}

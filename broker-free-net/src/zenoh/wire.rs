//! The bytes of corral's messages on a network: little-endian fields in declaration order, no
//! padding, each message's length fixed by its own fields. What iceoryx2 places in shared memory
//! as `#[repr(C)]` values travels over Zenoh as these bytes.
//!
//! Decoding trusts nothing: a buffer of the wrong length, an unknown tag or a count that does
//! not match the bytes is a [`WireError`], and the values decoded (a NaN, an id out of range)
//! are checked by the receiver as on every transport ([`StateMsg::check`], [`GrapeMsg::check`]).

use std::sync::Arc;

use crate::localization::Localization;
use crate::message::{ControlMsg, GrapeHeader, GrapeMsg, Packet, RelayedTarget, StateMsg};

/// A buffer that is not a message of the kind expected.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// The buffer ended before the message did.
    #[error("message cut short: {needed} bytes needed at offset {at}, {len} in the buffer")]
    Short {
        /// Where the missing field starts.
        at: usize,
        /// Bytes the field needs.
        needed: usize,
        /// The buffer's length.
        len: usize,
    },
    /// Bytes were left after the message.
    #[error("{0} bytes after the end of the message")]
    Trailing(usize),
    /// A tag that no message kind has.
    #[error("unknown packet layout {0}")]
    Layout(u8),
}

/// Appends fields to a buffer.
#[derive(Default)]
struct Writer(Vec<u8>);

impl Writer {
    fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    fn u16(&mut self, v: u16) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn pair(&mut self, v: [f64; 2]) {
        self.f64(v[0]);
        self.f64(v[1]);
    }
}

/// Takes fields from a buffer, failing on a short one.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        Reader { bytes, at: 0 }
    }

    fn take<const N: usize>(&mut self) -> Result<[u8; N], WireError> {
        let end = self.at + N;
        let field = self.bytes.get(self.at..end).ok_or(WireError::Short {
            at: self.at,
            needed: N,
            len: self.bytes.len(),
        })?;
        self.at = end;
        Ok(field.try_into().expect("a slice of N bytes"))
    }

    fn u8(&mut self) -> Result<u8, WireError> {
        Ok(self.take::<1>()?[0])
    }
    fn u16(&mut self) -> Result<u16, WireError> {
        Ok(u16::from_le_bytes(self.take()?))
    }
    fn u32(&mut self) -> Result<u32, WireError> {
        Ok(u32::from_le_bytes(self.take()?))
    }
    fn i32(&mut self) -> Result<i32, WireError> {
        Ok(i32::from_le_bytes(self.take()?))
    }
    fn u64(&mut self) -> Result<u64, WireError> {
        Ok(u64::from_le_bytes(self.take()?))
    }
    fn f64(&mut self) -> Result<f64, WireError> {
        Ok(f64::from_le_bytes(self.take()?))
    }
    fn pair(&mut self) -> Result<[f64; 2], WireError> {
        Ok([self.f64()?, self.f64()?])
    }

    /// `count` u16 values, checked against the bytes left before any is read.
    fn u16s(&mut self, count: usize) -> Result<Vec<u16>, WireError> {
        let left = self.bytes.len() - self.at;
        if count.saturating_mul(2) > left {
            return Err(WireError::Short {
                at: self.at,
                needed: count.saturating_mul(2),
                len: self.bytes.len(),
            });
        }
        (0..count).map(|_| self.u16()).collect()
    }

    fn finish(self) -> Result<(), WireError> {
        match self.bytes.len() - self.at {
            0 => Ok(()),
            left => Err(WireError::Trailing(left)),
        }
    }
}

/// Packet layouts: a state alone, with a GRAPE message, with a GRAPE message and liveness ages.
const STATE_ONLY: u8 = 0;
const WITH_GRAPE: u8 = 1;
const WITH_LIVENESS: u8 = 2;

fn put_state(w: &mut Writer, s: &StateMsg) {
    w.u32(s.sender);
    w.u8(s.role);
    w.u8(s.flags);
    w.u8(s.reserved[0]);
    w.u8(s.reserved[1]);
    w.i32(s.cluster);
    w.u64(s.tick);
    w.pair(s.position);
    w.pair(s.offset);
    w.pair(s.velocity);
    let relay = &s.relay;
    w.i32(relay.target);
    w.u32(relay.reserved);
    w.u64(relay.tick);
    w.pair(relay.position);
    w.pair(relay.velocity);
}

fn get_state(r: &mut Reader<'_>) -> Result<StateMsg, WireError> {
    Ok(StateMsg {
        sender: r.u32()?,
        role: r.u8()?,
        flags: r.u8()?,
        reserved: [r.u8()?, r.u8()?],
        cluster: r.i32()?,
        tick: r.u64()?,
        position: r.pair()?,
        offset: r.pair()?,
        velocity: r.pair()?,
        relay: RelayedTarget {
            target: r.i32()?,
            reserved: r.u32()?,
            tick: r.u64()?,
            position: r.pair()?,
            velocity: r.pair()?,
        },
    })
}

/// The bytes of `packet`: layout tag, state, then for a leader the GRAPE header, the partition's
/// length and entries, and the liveness ages (as many as the partition's entries).
pub fn encode_packet(packet: &Packet) -> Vec<u8> {
    let mut w = Writer::default();
    match &packet.grape {
        None => {
            w.u8(STATE_ONLY);
            put_state(&mut w, &packet.state);
        }
        Some(grape) => {
            // Ages of another length than the partition cannot be sent: such a message is
            // refused by every receiver's check anyway, so it goes without them.
            let ages = grape
                .liveness
                .as_ref()
                .filter(|a| a.len() == grape.partition.len());
            w.u8(if ages.is_some() {
                WITH_LIVENESS
            } else {
                WITH_GRAPE
            });
            put_state(&mut w, &packet.state);
            let h = &grape.header;
            w.u32(h.sender);
            w.u32(h.evolution);
            w.f64(h.stamp);
            w.u64(h.tick);
            w.u32(grape.partition.len() as u32);
            grape.partition.iter().for_each(|&k| w.u16(k));
            for &age in ages.into_iter().flat_map(|a| a.iter()) {
                w.u16(age);
            }
        }
    }
    w.0
}

/// The packet `bytes` encode.
pub fn decode_packet(bytes: &[u8]) -> Result<Packet, WireError> {
    let mut r = Reader::new(bytes);
    let layout = r.u8()?;
    if layout > WITH_LIVENESS {
        return Err(WireError::Layout(layout));
    }
    let state = get_state(&mut r)?;
    let grape = if layout == STATE_ONLY {
        None
    } else {
        let header = GrapeHeader {
            sender: r.u32()?,
            evolution: r.u32()?,
            stamp: r.f64()?,
            tick: r.u64()?,
        };
        let len = r.u32()? as usize;
        let partition = r.u16s(len)?;
        let liveness = (layout == WITH_LIVENESS).then(|| r.u16s(len)).transpose()?;
        Some(Arc::new(GrapeMsg {
            header,
            partition: Arc::from(partition),
            liveness: liveness.map(Arc::from),
        }))
    };
    r.finish()?;
    Ok(Packet { state, grape })
}

/// The bytes of a robot's answer to a tick.
pub fn encode_control(c: &ControlMsg) -> Vec<u8> {
    let mut w = Writer::default();
    w.u32(c.sender);
    w.u8(c.role);
    w.u8(c.flags);
    w.u8(c.merges);
    w.u8(c.reserved);
    w.u64(c.tick);
    w.pair(c.control);
    w.pair(c.error);
    w.f64(c.coupling);
    w.i32(c.cluster);
    w.u32(c.evolution);
    w.f64(c.stamp);
    w.pair(c.offset);
    c.link_counts.iter().for_each(|&n| w.u64(n));
    c.reject_counts.iter().for_each(|&n| w.u64(n));
    c.grape_link_counts.iter().for_each(|&n| w.u64(n));
    w.f64(c.gain);
    w.f64(c.weight);
    w.0
}

/// The answer `bytes` encode.
pub fn decode_control(bytes: &[u8]) -> Result<ControlMsg, WireError> {
    let mut r = Reader::new(bytes);
    let counts = |r: &mut Reader<'_>, n: &mut [u64]| -> Result<(), WireError> {
        for v in n.iter_mut() {
            *v = r.u64()?;
        }
        Ok(())
    };
    let mut c = ControlMsg {
        sender: r.u32()?,
        role: r.u8()?,
        flags: r.u8()?,
        merges: r.u8()?,
        reserved: r.u8()?,
        tick: r.u64()?,
        control: r.pair()?,
        error: r.pair()?,
        coupling: r.f64()?,
        cluster: r.i32()?,
        evolution: r.u32()?,
        stamp: r.f64()?,
        offset: r.pair()?,
        ..ControlMsg::idle(0, crate::message::Role::Follower, 0)
    };
    counts(&mut r, &mut c.link_counts)?;
    counts(&mut r, &mut c.reject_counts)?;
    counts(&mut r, &mut c.grape_link_counts)?;
    c.gain = r.f64()?;
    c.weight = r.f64()?;
    r.finish()?;
    Ok(c)
}

/// One tick as a robot receives it over a network: the localization, the header's flags, and
/// which robots answered the tick before (the packets a robot waits for, see
/// [`super::peer::PeerInbox::wait_for_round`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TickMsg {
    /// The localization.
    pub localization: Localization,
    /// [`crate::tick::TickHeader`]'s flags.
    pub flags: u32,
    /// Per robot, whether it answered the tick before this one (so published its packet of
    /// that tick); all false when nobody is to be waited for (the realtime clock, the first
    /// tick).
    pub answered_before: Vec<bool>,
}

/// The bytes of a tick: tick, flags, robot count, then per robot x, y and a byte whose bit 0 is
/// "stopped" and bit 1 "answered the tick before" (`answered_before[i]`, false where missing).
pub fn encode_tick(loc: &Localization, flags: u32, answered_before: &[bool]) -> Vec<u8> {
    let mut w = Writer(Vec::with_capacity(16 + loc.positions.len() * 17));
    w.u64(loc.tick);
    w.u32(flags);
    w.u32(loc.positions.len() as u32);
    for (i, p) in loc.positions.iter().enumerate() {
        w.pair(*p);
        let stopped = loc.stopped.get(i).copied().unwrap_or(true);
        let answered = answered_before.get(i).copied().unwrap_or(false);
        w.u8(u8::from(stopped) | (u8::from(answered) << 1));
    }
    w.0
}

/// The tick `bytes` encode, into `into` (its vectors' memory is reused).
pub fn decode_tick(bytes: &[u8], into: &mut TickMsg) -> Result<(), WireError> {
    let mut r = Reader::new(bytes);
    let tick = r.u64()?;
    let flags = r.u32()?;
    let robots = r.u32()? as usize;
    let need = robots.saturating_mul(17);
    if need > bytes.len() - r.at {
        return Err(WireError::Short {
            at: r.at,
            needed: need,
            len: bytes.len(),
        });
    }
    let loc = &mut into.localization;
    loc.tick = tick;
    loc.positions.clear();
    loc.stopped.clear();
    into.answered_before.clear();
    for _ in 0..robots {
        loc.positions.push(r.pair()?);
        let bits = r.u8()?;
        loc.stopped.push(bits & 1 != 0);
        into.answered_before.push(bits & 2 != 0);
    }
    into.flags = flags;
    r.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::Role;

    fn state() -> StateMsg {
        StateMsg {
            sender: 4,
            role: Role::Leader as u8,
            flags: 1,
            reserved: [0; 2],
            cluster: 1,
            tick: 77,
            position: [1.5, -2.25],
            offset: [0.125, 3.0],
            velocity: [0.25, -0.5],
            relay: RelayedTarget {
                target: 0,
                reserved: 0,
                tick: 70,
                position: [4.0, 0.0],
                velocity: [0.0, 0.125],
            },
        }
    }

    fn grape(liveness: Option<Vec<u16>>) -> Packet {
        Packet {
            state: state(),
            grape: Some(Arc::new(GrapeMsg {
                header: GrapeHeader {
                    sender: 4,
                    evolution: 9,
                    stamp: 0.625,
                    tick: 77,
                },
                partition: Arc::from(vec![0u16, 1, u16::MAX]),
                liveness: liveness.map(Arc::from),
            })),
        }
    }

    #[test]
    fn every_packet_layout_comes_back_as_it_was_sent() {
        let alone = Packet {
            state: state(),
            grape: None,
        };
        for p in [alone, grape(None), grape(Some(vec![0, 3, AGE]))] {
            assert_eq!(decode_packet(&encode_packet(&p)), Ok(p));
        }
    }
    const AGE: u16 = crate::message::AGE_UNKNOWN;

    #[test]
    fn a_cut_padded_or_unknown_packet_is_refused_not_guessed() {
        let bytes = encode_packet(&grape(Some(vec![0, 3, 1])));
        for cut in 0..bytes.len() {
            assert!(
                matches!(decode_packet(&bytes[..cut]), Err(WireError::Short { .. })),
                "cut at {cut}"
            );
        }
        let mut long = bytes.clone();
        long.push(0);
        assert_eq!(decode_packet(&long), Err(WireError::Trailing(1)));
        let mut unknown = bytes.clone();
        unknown[0] = 7;
        assert_eq!(decode_packet(&unknown), Err(WireError::Layout(7)));
        // A partition length far beyond the bytes is refused before anything is allocated.
        let mut huge = encode_packet(&grape(None));
        let len_at = 1 + 116 + 24; // the layout tag, the state, the GRAPE header
        huge[len_at..len_at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(decode_packet(&huge), Err(WireError::Short { .. })));
    }

    #[test]
    fn a_control_and_a_tick_come_back_as_they_were_sent() {
        let mut c = ControlMsg::idle(3, Role::Follower, 12);
        c.control = [0.5, f64::NAN];
        c.link_counts = [1, 2, 3, 4, 5, 6];
        c.reject_counts = [7, 8, 9, 10];
        c.grape_link_counts = [12, 13, 14, 15, 16, 17];
        c.gain = 2.5;
        c.weight = 10.5;
        // Every field is on the wire, in its size: the bytes are as many as the struct's.
        assert_eq!(encode_control(&c).len(), size_of::<ControlMsg>());
        let back = decode_control(&encode_control(&c)).unwrap();
        // NaN is carried as it came (the world's checks refuse it), so compare the bits.
        assert_eq!(back.control[1].to_bits(), c.control[1].to_bits());
        assert_eq!(
            ControlMsg {
                control: [0.5, 0.0],
                ..back
            },
            ControlMsg {
                control: [0.5, 0.0],
                ..c
            }
        );
        assert!(decode_control(&encode_control(&c)[1..]).is_err());
        let tick = TickMsg {
            localization: Localization {
                tick: 5,
                positions: vec![[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]],
                stopped: vec![false, true, false],
            },
            flags: 1,
            answered_before: vec![true, false, true],
        };
        let mut into = TickMsg::default();
        let encode = |t: &TickMsg| encode_tick(&t.localization, t.flags, &t.answered_before);
        decode_tick(&encode(&tick), &mut into).unwrap();
        assert_eq!(into, tick);
        let bytes = encode(&tick);
        assert!(decode_tick(&bytes[..bytes.len() - 1], &mut into).is_err());
        // A robot count that the bytes cannot hold is refused before anything is allocated.
        let mut huge = bytes.clone();
        huge[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(decode_tick(&huge, &mut into).is_err());
    }
}

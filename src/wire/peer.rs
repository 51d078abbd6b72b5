//! The peer message's layout, which this crate owns, with its one encoder and one decoder.
//!
//! [`encode_peer`] writes it and [`decode_peer`] reads it, with the [`Reader`] here that the
//! receive path ([`Parsed`](super::Parsed)) shares; nothing else reads or writes these bytes.
//! Every receiver reads the messages of every peer in range each tick, so they are read by hand,
//! field by field. The bytes are those bincode 2's standard configuration gave these types
//! through serde up to wire version 4, so message sizes, and with them bandwidth and byte
//! counts, are what they were.
//!
//! # Primitives
//!
//! - `u8`: one byte.
//! - unsigned varint (`u16`, `u32`, `u64`, lengths): a value up to 250 is that one byte; a larger
//!   one is a tag byte and the value little-endian, 251 and 2 bytes, 252 and 4, 253 and 8. The
//!   encoder writes the shortest form. The decoder takes a longer one too, but not a tag wider
//!   than the type (252 or 253 for a `u16`, 253 for a `u32`), nor 254 or 255.
//! - signed varint (`i32`, `i64`): zigzag-mapped (0, −1, 1, −2, … to 0, 1, 2, 3, …), then the
//!   unsigned varint of the same width.
//! - `f32`: 4 bytes, little-endian, any bit pattern (NaNs kept).
//! - length: an unsigned varint of a `u64`, the number of items that follow.
//! - byte block: a length, then that many bytes.
//!
//! # The message
//!
//! A header, the body's variant, then the body, each field in this order:
//!
//! - header: version `u8`; sender `u32`; seq `u64`; tick `u64`; pos.x, pos.y `i32`.
//! - variant `u32`: 0 observation, 1 digest, 2 repair, 3 claims, 4 summary, 5 summary with decoys,
//!   6 observation with cover, 7 repair with cover.
//! - observation (0): one observation, as below.
//! - digest (1): a byte block of 12-byte records, a whole number of them, each an agent `u32`
//!   and a prefix `u64`, little-endian (not varints).
//! - repair (2): the repair index, a length and that many `u64`s (the observations' numbers);
//!   then a length and that many observations.
//! - claims (3): agent `u32`; kind `u16`; tick `u64`; a length and that many pairs of a tile
//!   `u32` and a bid `f32`.
//! - summary (4): covers `u64`; rows\[0\], rows\[1\] `u32`; then prec, info and evidence, each
//!   a length and that many `i64`s.
//! - summary with decoys (5): a summary, then the decoy evidence, a length and that many `i64`s.
//!   A summary whose decoy evidence is empty is written as variant 4.
//! - an observation: agent `u32`; kind `u16`; number `u64`; tick `u64`; pos.x, pos.y `i32`;
//!   rect x0, y0, x1, y1 `i32`; readings, a byte block of little-endian `f32`s (a multiple of 4
//!   bytes); alarms, a length and that many `u32`s.
//! - observation with cover (6), repair with cover (7): as 0 and 2, but every observation is
//!   followed by its cover runs, a length and that many `u32`s. A message none of whose
//!   observations has cover runs is written as 0 or 2.
//!
//! Readings and digest records are blocks so that they read at the speed of a copy. The repair
//! index comes first so that a receiver that has every observation a repair carries stops after
//! a few bytes ([`receive_peer`](super::receive_peer)); it must list the observations' numbers,
//! in order.
//!
//! # Limits
//!
//! A message of more than [`MAX_MESSAGE`] bytes is [`DropCause::Oversized`], whatever it holds:
//! that is checked first, and [`encode_peer`] refuses to write one. Any other failure is
//! [`DropCause::Malformed`]: bytes running out, a tag too wide for its type, an unknown variant,
//! a partial record or reading, a repair index that does not match, bytes left after the body,
//! and a length whose items cannot fit in the bytes left (every item takes at least a byte, an
//! observation 12, a bid 5). That last is refused before anything is allocated for the items,
//! so what a message makes the decoder allocate stays within a small multiple of its length.
//! The decoder never panics.

use std::sync::Arc;

use super::counters::DropCause;
use super::digest::{VersionVector, RECORD};
use super::messages::{Header, PeerBody, PeerMessage, MAX_REPAIR};
use super::{WireError, MAX_MESSAGE};
use crate::grid::{Pos, Rect};
use crate::le_block::LeItem;
use crate::ownership::Claims;
use crate::sensor::{Measurement, Observation};

/// Bytes of a message's start that hold its header and its body's variant.
///
/// Receivers that decide on the header alone (a sender out of radio range) read these apart
/// from the whole. The longest header and variant take 39 bytes (a compile-time check below).
pub const HEAD: usize = 40;

/// The longest header and variant: a byte, a `u32`, two `u64`s, two `i32`s, then a `u32`.
const LONGEST_HEAD: usize = 1 + 5 + 9 + 9 + 5 + 5 + 5;
const _: () = assert!(LONGEST_HEAD <= HEAD);

/// The variant of an observation body.
pub(super) const OBSERVATION: u32 = 0;
/// The variant of a digest body.
pub(super) const DIGEST: u32 = 1;
/// The variant of a repair body.
pub(super) const REPAIR: u32 = 2;
/// The variant of a claims body.
pub(super) const CLAIMS: u32 = 3;
/// The variant of a summary body.
pub(super) const SUMMARY: u32 = 4;
/// The variant of a summary body with decoy evidence.
pub(super) const SUMMARY_DECOYS: u32 = 5;
/// The variant of an observation body with cover runs.
pub(super) const OBSERVATION_COVER: u32 = 6;
/// The variant of a repair body whose observations have cover runs.
pub(super) const REPAIR_COVER: u32 = 7;

/// The largest value a varint writes as itself, in one byte.
const SINGLE_BYTE_MAX: u64 = 250;
/// The tag of a varint written in 2 bytes, the widest a `u16` takes.
const U16: u8 = 251;
/// The tag of a varint written in 4 bytes, the widest a `u32` takes.
const U32: u8 = 252;
/// The tag of a varint written in 8 bytes, the widest a `u64` (or a length) takes.
const U64: u8 = 253;

/// The fewest bytes an observation takes: four fields, six coordinates, two lengths.
const LEAST_OBSERVATION: usize = 12;
/// The fewest bytes a bid takes: a one-byte tile and a 4-byte `f32`.
const LEAST_BID: usize = 5;

/// Encode a peer message in the layout above, bounded by [`MAX_MESSAGE`].
pub fn encode_peer(msg: &PeerMessage) -> Result<Vec<u8>, WireError> {
    let mut w = Writer(Vec::with_capacity(capacity(&msg.body)));
    w.header(&msg.header);
    match &msg.body {
        PeerBody::Observation(o) => {
            let cover = !o.measurement.cover.is_empty();
            w.varint(if cover { OBSERVATION_COVER } else { OBSERVATION }.into());
            w.observation(o, cover);
        }
        PeerBody::Digest(v) => {
            w.varint(DIGEST.into());
            w.block(v.records());
        }
        PeerBody::Repair(obs) => {
            let cover = obs.iter().any(|o| !o.measurement.cover.is_empty());
            w.varint(if cover { REPAIR_COVER } else { REPAIR }.into());
            w.len(obs.len());
            for o in obs {
                w.varint(o.number);
            }
            w.len(obs.len());
            for o in obs {
                w.observation(o, cover);
            }
        }
        PeerBody::Claims(b) => {
            w.varint(CLAIMS.into());
            w.varint(b.agent.into());
            w.varint(b.kind.into());
            w.varint(b.tick);
            w.len(b.tiles.len());
            for &(tile, bid) in &b.tiles {
                w.varint(tile.into());
                w.0.extend_from_slice(&bid.to_le_bytes());
            }
        }
        PeerBody::Summary {
            covers,
            rows,
            prec,
            info,
            evidence,
            decoy,
        } => {
            w.varint(if decoy.is_empty() { SUMMARY } else { SUMMARY_DECOYS }.into());
            w.varint(*covers);
            w.varint(rows[0].into());
            w.varint(rows[1].into());
            let columns = [prec, info, evidence, decoy];
            for v in &columns[..if decoy.is_empty() { 3 } else { 4 }] {
                w.len(v.len());
                for &x in v.iter() {
                    w.varint(zigzag64(x));
                }
            }
        }
    }
    if w.0.len() > MAX_MESSAGE {
        return Err(WireError::TooLarge);
    }
    Ok(w.0)
}

/// Bytes enough for a message with this body, so that encoding allocates once.
///
/// No varint takes more than 9 bytes.
fn capacity(body: &PeerBody) -> usize {
    let obs = |o: &Observation| {
        let m = &o.measurement;
        80 + 4 * m.readings.len() + 5 * (m.alarms.len() + m.cover.len())
    };
    HEAD + match body {
        PeerBody::Observation(o) => obs(o),
        PeerBody::Digest(v) => 9 + v.records().len(),
        PeerBody::Repair(all) => 18 + all.iter().map(|o| 9 + obs(o)).sum::<usize>(),
        PeerBody::Claims(b) => 40 + 9 * b.tiles.len(),
        PeerBody::Summary {
            prec,
            info,
            evidence,
            decoy,
            ..
        } => 60 + 10 * (prec.len() + info.len() + evidence.len() + decoy.len()),
    }
}

/// Decode a peer message from untrusted bytes: bounded, whole (no trailing bytes), never panics.
///
/// Its causes are [`DropCause::Oversized`] and [`DropCause::Malformed`] (see the limits
/// above); what the message says is checked by [`validate_peer`](super::validate_peer).
pub fn decode_peer(bytes: &[u8]) -> Result<PeerMessage, DropCause> {
    if bytes.len() > MAX_MESSAGE {
        return Err(DropCause::Oversized);
    }
    let mut r = Reader::new(bytes);
    let header = r.header()?;
    let variant = r.variant()?;
    let body = match variant {
        OBSERVATION => PeerBody::Observation(r.observation(false)?.into()),
        OBSERVATION_COVER => PeerBody::Observation(r.observation(true)?.into()),
        DIGEST => PeerBody::Digest(VersionVector::from_records(r.version_vector_block()?.to_vec())),
        REPAIR | REPAIR_COVER => {
            let index = r.repair_index()?;
            let n = r.observations_len()?;
            let mut obs: Vec<Arc<Observation>> = Vec::with_capacity(n.min(MAX_REPAIR + 1));
            for _ in 0..n {
                obs.push(r.observation(variant == REPAIR_COVER)?.into());
            }
            if !index_matches(&index, obs.iter().map(|o| o.number)) {
                return Err(DropCause::Malformed);
            }
            PeerBody::Repair(obs)
        }
        CLAIMS => PeerBody::Claims(r.claims()?),
        SUMMARY => r.summary(false)?,
        SUMMARY_DECOYS => r.summary(true)?,
        _ => return Err(DropCause::Malformed),
    };
    r.finish()?;
    Ok(PeerMessage { header, body })
}

/// Whether a repair's index lists exactly these observation numbers, in order.
pub(super) fn index_matches(index: &[u64], numbers: impl ExactSizeIterator<Item = u64>) -> bool {
    index.len() == numbers.len() && index.iter().copied().eq(numbers)
}

/// A peer message being written in the layout above.
struct Writer(Vec<u8>);

impl Writer {
    /// An unsigned varint, in its shortest form.
    #[inline]
    fn varint(&mut self, v: u64) {
        if v <= SINGLE_BYTE_MAX {
            self.0.push(v as u8);
        } else if let Ok(v) = u16::try_from(v) {
            self.0.push(U16);
            self.0.extend_from_slice(&v.to_le_bytes());
        } else if let Ok(v) = u32::try_from(v) {
            self.0.push(U32);
            self.0.extend_from_slice(&v.to_le_bytes());
        } else {
            self.0.push(U64);
            self.0.extend_from_slice(&v.to_le_bytes());
        }
    }

    /// A signed `i32` varint.
    #[inline]
    fn i32(&mut self, v: i32) {
        self.varint(zigzag32(v).into());
    }

    /// A length.
    fn len(&mut self, n: usize) {
        self.varint(n as u64);
    }

    /// A byte block.
    fn block(&mut self, b: &[u8]) {
        self.len(b.len());
        self.0.extend_from_slice(b);
    }

    fn pos(&mut self, p: Pos) {
        self.i32(p.x);
        self.i32(p.y);
    }

    fn header(&mut self, h: &Header) {
        self.0.push(h.version);
        self.varint(h.sender.into());
        self.varint(h.seq);
        self.varint(h.tick);
        self.pos(h.pos);
    }

    /// One observation; with `cover`, its cover runs after its alarms.
    fn observation(&mut self, o: &Observation, cover: bool) {
        let m = &o.measurement;
        self.varint(o.agent.into());
        self.varint(o.kind.into());
        self.varint(o.number);
        self.varint(o.tick);
        self.pos(m.pos);
        for c in [m.rect.x0, m.rect.y0, m.rect.x1, m.rect.y1] {
            self.i32(c);
        }
        self.len(4 * m.readings.len());
        f32::put_all(&m.readings, &mut self.0);
        self.len(m.alarms.len());
        for &a in &m.alarms {
            self.varint(a.into());
        }
        if cover {
            self.len(m.cover.len());
            for &c in &m.cover {
                self.varint(c.into());
            }
        }
    }
}

/// A reader of the layout above, over the bytes not yet read.
pub(super) struct Reader<'a> {
    rest: &'a [u8],
}

impl<'a> Reader<'a> {
    /// A reader at the start of `bytes`.
    pub(super) fn new(bytes: &'a [u8]) -> Self {
        Self { rest: bytes }
    }

    #[inline]
    fn take<const N: usize>(&mut self) -> Result<[u8; N], DropCause> {
        let (head, rest) = self.rest.split_first_chunk::<N>().ok_or(DropCause::Malformed)?;
        self.rest = rest;
        Ok(*head)
    }

    /// An unsigned varint whose widest form for its type has the tag `widest`.
    #[inline]
    fn varint(&mut self, widest: u8) -> Result<u64, DropCause> {
        let [tag] = self.take::<1>()?;
        match tag {
            0..=250 => Ok(u64::from(tag)),
            U16 => self.take::<2>().map(|b| u64::from(u16::from_le_bytes(b))),
            U32 if widest >= U32 => self.take::<4>().map(|b| u64::from(u32::from_le_bytes(b))),
            U64 if widest >= U64 => self.take::<8>().map(u64::from_le_bytes),
            _ => Err(DropCause::Malformed),
        }
    }

    fn u16(&mut self) -> Result<u16, DropCause> {
        Ok(self.varint(U16)? as u16)
    }

    fn u32(&mut self) -> Result<u32, DropCause> {
        Ok(self.varint(U32)? as u32)
    }

    fn u64(&mut self) -> Result<u64, DropCause> {
        self.varint(U64)
    }

    fn i32(&mut self) -> Result<i32, DropCause> {
        Ok(unzigzag32(self.varint(U32)? as u32))
    }

    fn i64(&mut self) -> Result<i64, DropCause> {
        Ok(unzigzag64(self.varint(U64)?))
    }

    /// A length of items of at least `least` bytes each, which must fit in the bytes left.
    fn len(&mut self, least: usize) -> Result<usize, DropCause> {
        let n = self.varint(U64)?;
        if n > (self.rest.len() / least) as u64 {
            return Err(DropCause::Malformed);
        }
        Ok(n as usize)
    }

    fn pos(&mut self) -> Result<Pos, DropCause> {
        Ok(Pos::new(self.i32()?, self.i32()?))
    }

    /// The header, which a reader reads first.
    ///
    /// Every receiver reads every message's header (most drop the message on it), so it is
    /// inlined into its callers.
    #[inline(always)]
    pub(super) fn header(&mut self) -> Result<Header, DropCause> {
        let [version] = self.take::<1>()?;
        Ok(Header {
            version,
            sender: self.varint(U32)? as u32,
            seq: self.varint(U64)?,
            tick: self.varint(U64)?,
            pos: Pos::new(
                unzigzag32(self.varint(U32)? as u32),
                unzigzag32(self.varint(U32)? as u32),
            ),
        })
    }

    /// The body's variant, which follows the header.
    pub(super) fn variant(&mut self) -> Result<u32, DropCause> {
        self.u32()
    }

    /// A byte block.
    fn block(&mut self) -> Result<&'a [u8], DropCause> {
        let n = self.len(1)?;
        let (block, rest) = self.rest.split_at(n);
        self.rest = rest;
        Ok(block)
    }

    /// A digest's byte block, of whole records.
    pub(super) fn version_vector_block(&mut self) -> Result<&'a [u8], DropCause> {
        let block = self.block()?;
        if !block.len().is_multiple_of(RECORD) {
            return Err(DropCause::Malformed);
        }
        Ok(block)
    }

    /// One observation; with `cover`, its cover runs follow its alarms.
    pub(super) fn observation(&mut self, cover: bool) -> Result<Observation, DropCause> {
        let agent = self.u32()?;
        let kind = self.u16()?;
        let number = self.u64()?;
        let tick = self.u64()?;
        let pos = self.pos()?;
        let rect = Rect {
            x0: self.i32()?,
            y0: self.i32()?,
            x1: self.i32()?,
            y1: self.i32()?,
        };
        let readings = self.block()?;
        if !readings.len().is_multiple_of(4) {
            return Err(DropCause::Malformed);
        }
        let readings = f32::get_all(readings);
        let n = self.len(1)?;
        let mut alarms = Vec::with_capacity(n);
        for _ in 0..n {
            alarms.push(self.u32()?);
        }
        let mut runs = Vec::new();
        if cover {
            let n = self.len(1)?;
            runs.reserve(n);
            for _ in 0..n {
                runs.push(self.u32()?);
            }
        }
        Ok(Observation {
            agent,
            kind,
            number,
            tick,
            measurement: Measurement {
                pos,
                rect,
                readings,
                alarms,
                cover: runs,
            },
        })
    }

    /// A repair's index: the numbers of the observations it carries.
    pub(super) fn repair_index(&mut self) -> Result<Vec<u64>, DropCause> {
        let n = self.len(1)?;
        let mut index = Vec::with_capacity(n.min(MAX_REPAIR + 1));
        for _ in 0..n {
            index.push(self.u64()?);
        }
        Ok(index)
    }

    /// The number of observations a repair carries, which follow.
    pub(super) fn observations_len(&mut self) -> Result<usize, DropCause> {
        self.len(LEAST_OBSERVATION)
    }

    /// A claims body.
    fn claims(&mut self) -> Result<Claims, DropCause> {
        let agent = self.u32()?;
        let kind = self.u16()?;
        let tick = self.u64()?;
        let n = self.len(LEAST_BID)?;
        let mut tiles = Vec::with_capacity(n);
        for _ in 0..n {
            let tile = self.u32()?;
            let bid = f32::from_le_bytes(self.take::<4>()?);
            tiles.push((tile, bid));
        }
        Ok(Claims {
            agent,
            kind,
            tick,
            tiles,
        })
    }

    /// A summary body, with decoy evidence or without.
    pub(super) fn summary(&mut self, decoys: bool) -> Result<PeerBody, DropCause> {
        let covers = self.u64()?;
        let rows = [self.u32()?, self.u32()?];
        let mut column = || -> Result<Vec<i64>, DropCause> {
            let n = self.len(1)?;
            let mut v = Vec::with_capacity(n);
            for _ in 0..n {
                v.push(self.i64()?);
            }
            Ok(v)
        };
        Ok(PeerBody::Summary {
            covers,
            rows,
            prec: column()?,
            info: column()?,
            evidence: column()?,
            decoy: if decoys { column()? } else { Vec::new() },
        })
    }

    /// That the whole message has been read: bytes left after the body are malformed.
    pub(super) fn finish(&self) -> Result<(), DropCause> {
        if self.rest.is_empty() {
            Ok(())
        } else {
            Err(DropCause::Malformed)
        }
    }
}

/// The zigzag form of an `i32`: 0, −1, 1, −2, … as 0, 1, 2, 3, ….
#[inline(always)]
fn zigzag32(v: i32) -> u32 {
    ((v << 1) ^ (v >> 31)) as u32
}

/// The zigzag form of an `i64`.
#[inline(always)]
fn zigzag64(v: i64) -> u64 {
    ((v << 1) ^ (v >> 63)) as u64
}

/// The `i32` a zigzag-encoded `u32` stands for.
#[inline(always)]
fn unzigzag32(z: u32) -> i32 {
    ((z >> 1) as i32) ^ -((z & 1) as i32)
}

/// The `i64` a zigzag-encoded `u64` stands for.
#[inline(always)]
fn unzigzag64(z: u64) -> i64 {
    ((z >> 1) as i64) ^ -((z & 1) as i64)
}

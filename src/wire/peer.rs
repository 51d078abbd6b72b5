//! Peer messages read by hand, in the codec's layout, as the codec reads them.
//!
//! Every agent decodes every peer's observation each tick. An observation's body, a digest's
//! (one byte block) and a repair's (a list of observations) are read by the [`Reader`] here, in
//! the codec's layout and with its limit accounting; any other body, and any header the reader
//! refuses, goes to the codec ([`decode`](super::decode)). Property tests check the reader
//! against the codec on valid, truncated, overwritten and lengthened messages.

use std::sync::Arc;

use super::counters::DropCause;
use super::digest::{VersionVector, RECORD};
use super::messages::{index_matches, Header, PeerBody, PeerMessage, MAX_REPAIR};
use super::{decode, MAX_MESSAGE};
use crate::grid::{Pos, Rect};
use crate::le_block::LeItem;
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

/// Decode a peer message from untrusted bytes: [`decode`]`::<PeerMessage>`, faster.
///
/// The result is the same for every input. Observations, digests and repairs are read by the
/// [`Reader`]; anything else by the codec.
pub fn decode_peer(bytes: &[u8]) -> Result<PeerMessage, DropCause> {
    if bytes.len() > MAX_MESSAGE {
        return Err(DropCause::Oversized);
    }
    let mut r = Reader::new(bytes);
    let Ok(header) = r.header() else {
        return decode(bytes);
    };
    let body = match r.variant() {
        Ok(OBSERVATION) => PeerBody::Observation(r.observation()?.into()),
        Ok(DIGEST) => PeerBody::Digest(VersionVector::from_records(r.version_vector_block()?.to_vec())),
        Ok(REPAIR) => {
            let index = r.repair_index()?;
            let n = r.observations_len()?;
            let mut obs: Vec<Arc<Observation>> = Vec::with_capacity(n.min(MAX_REPAIR + 1));
            for _ in 0..n {
                obs.push(r.observation()?.into());
            }
            if !index_matches(&index, obs.iter().map(|o| o.number)) {
                return Err(DropCause::Malformed);
            }
            PeerBody::Repair(obs)
        }
        _ => return decode(bytes),
    };
    r.finish()?;
    Ok(PeerMessage { header, body })
}

/// A reader of the codec's layout.
///
/// That is bincode's standard configuration: a `u8` as one byte, unsigned integers as varints
/// (below 251 one byte, else a tag 251/252/253 and 2/4/8 little-endian bytes, a tag too wide for
/// the type refused), signed ones zigzagged first, an `f32` as 4 bytes, a sequence or byte block
/// as its `u64` length and then its items.
///
/// It keeps the codec's limit accounting too: before each primitive the codec claims the
/// primitive's in-memory size (not the bytes it reads; a byte block claims its length), and a
/// claim past [`MAX_MESSAGE`] in all is [`DropCause::Oversized`], while running out of bytes or a
/// bad tag is [`DropCause::Malformed`].
pub(super) struct Reader<'a> {
    rest: &'a [u8],
    claimed: usize,
}

impl<'a> Reader<'a> {
    /// A reader at the start of `bytes`.
    pub(super) fn new(bytes: &'a [u8]) -> Self {
        Self {
            rest: bytes,
            claimed: 0,
        }
    }

    fn claim(&mut self, n: usize) -> Result<(), DropCause> {
        self.claimed = self.claimed.checked_add(n).ok_or(DropCause::Oversized)?;
        if self.claimed > MAX_MESSAGE {
            return Err(DropCause::Oversized);
        }
        Ok(())
    }

    #[inline]
    fn take<const N: usize>(&mut self) -> Result<[u8; N], DropCause> {
        let (head, rest) = self.rest.split_first_chunk::<N>().ok_or(DropCause::Malformed)?;
        self.rest = rest;
        Ok(*head)
    }

    /// A varint whose widest form for the type is `max_tag` (251: 2 bytes, 252: 4, 253: 8).
    #[inline]
    fn varint(&mut self, max_tag: u8) -> Result<u64, DropCause> {
        let [tag] = self.take::<1>()?;
        match tag {
            0..=250 => Ok(u64::from(tag)),
            251 if max_tag >= 251 => self.take::<2>().map(|b| u64::from(u16::from_le_bytes(b))),
            252 if max_tag >= 252 => self.take::<4>().map(|b| u64::from(u32::from_le_bytes(b))),
            253 if max_tag >= 253 => self.take::<8>().map(u64::from_le_bytes),
            _ => Err(DropCause::Malformed),
        }
    }

    fn u16(&mut self) -> Result<u16, DropCause> {
        self.claim(2)?;
        Ok(self.varint(251)? as u16)
    }

    fn u32(&mut self) -> Result<u32, DropCause> {
        self.claim(4)?;
        Ok(self.varint(252)? as u32)
    }

    fn u64(&mut self) -> Result<u64, DropCause> {
        self.claim(8)?;
        self.varint(253)
    }

    fn i32(&mut self) -> Result<i32, DropCause> {
        self.claim(4)?;
        Ok(unzigzag32(self.varint(252)? as u32))
    }

    /// A length, as the codec reads one (a `usize`).
    fn len(&mut self) -> Result<usize, DropCause> {
        self.claim(std::mem::size_of::<usize>())?;
        usize::try_from(self.varint(253)?).map_err(|_| DropCause::Malformed)
    }

    fn pos(&mut self) -> Result<Pos, DropCause> {
        Ok(Pos::new(self.i32()?, self.i32()?))
    }

    /// The header, which a reader reads first.
    ///
    /// Its fields claim 29 bytes in all (a `u8`, a `u32`, two `u64`s, two `i32`s), which a
    /// fresh reader's limit always has room for: they are claimed at once, which gives the
    /// outcome of claiming them one by one, and the varints are read without a claim each
    /// (every receiver reads every message's header).
    #[inline(always)]
    pub(super) fn header(&mut self) -> Result<Header, DropCause> {
        debug_assert_eq!(self.claimed, 0, "the header is read first");
        self.claim(29)?;
        let [version] = self.take::<1>()?;
        Ok(Header {
            version,
            sender: self.varint(252)? as u32,
            seq: self.varint(253)?,
            tick: self.varint(253)?,
            pos: Pos::new(
                unzigzag32(self.varint(252)? as u32),
                unzigzag32(self.varint(252)? as u32),
            ),
        })
    }

    /// The body's variant, which follows the header.
    pub(super) fn variant(&mut self) -> Result<u32, DropCause> {
        self.u32()
    }

    /// A byte block: its length, claimed, then its bytes.
    fn block(&mut self) -> Result<&'a [u8], DropCause> {
        let n = self.len()?;
        self.claim(n)?;
        if n > self.rest.len() {
            return Err(DropCause::Malformed);
        }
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

    /// One observation.
    pub(super) fn observation(&mut self) -> Result<Observation, DropCause> {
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
        // The readings: one byte block (`le_block`) of whole `f32`s.
        let readings = self.block()?;
        if !readings.len().is_multiple_of(4) {
            return Err(DropCause::Malformed);
        }
        let readings = f32::get_all(readings);
        // The alarms: a sequence of `u32`, each claimed as it is read.
        let n = self.len()?;
        let mut alarms = Vec::with_capacity(n.min(self.rest.len()));
        for _ in 0..n {
            alarms.push(self.u32()?);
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
            },
        })
    }

    /// A repair's index: the numbers of its observations, each claimed as it is read.
    pub(super) fn repair_index(&mut self) -> Result<Vec<u64>, DropCause> {
        let n = self.len()?;
        let mut index = Vec::with_capacity(n.min(MAX_REPAIR + 1).min(self.rest.len()));
        for _ in 0..n {
            index.push(self.u64()?);
        }
        Ok(index)
    }

    /// The number of observations a repair carries, which follow.
    pub(super) fn observations_len(&mut self) -> Result<usize, DropCause> {
        self.len()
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

/// The `i32` a zigzag-encoded `u32` stands for (the codec's signed varints).
#[inline(always)]
fn unzigzag32(z: u32) -> i32 {
    ((z >> 1) as i32) ^ -((z & 1) as i32)
}

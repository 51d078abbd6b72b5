//! Which messages of a block a receiver with a radio range can hear.
//!
//! A block is a full segment of the in-process log; which of its messages a receiver can hear is
//! decided for the whole block at once.
//!
//! In a large team with a finite range, each receiver drops most messages of a tick on their
//! header: the sender is out of reach. Dropping them one by one costs a visit per message and
//! receiver, which grows with the square of the team. A [`BlockIndex`] sorts a block's messages
//! by tick and by coarse cell of the sender's position, once for all receivers (it is a function
//! of the block's messages and the run alone, kept in the segment's
//! [`Slots::Segment`]); a receiver then visits only the
//! messages in cells its reach touches, and counts the others as out of range, exactly as it
//! would have dropped them one by one (the agent's mailbox does both).
//!
//! Exactly means: a message is counted in bulk only if receiving it alone would drop it for
//! [`DropCause::Range`](crate::wire::DropCause::Range) at the same tick. Every message whose
//! header is not of this version, names no sender of the team, or a position off the grid is
//! visited, as is any message whose sender is the receiver itself, every message of a tick
//! after the receiver's, and every message of a tick at which a partition may cut one of the
//! receiver's links.

use crate::config::Scenario;
use crate::grid::Pos;
use crate::transport::local::{Entry, Slots};
use crate::transport::Origin;
use crate::wire;

/// Most messages one index covers: a block's messages are bits of a `u128` and positions in a `u8`.
pub const BLOCK: usize = 128;

/// The index of one block's messages.
#[derive(Debug)]
pub struct BlockIndex {
    /// Messages received one by one, as bits by position in the block.
    pub loose: u128,
    /// The rest, by tick.
    pub ticks: Vec<TickCells>,
    /// Every message's origin, with its position in the block, sorted.
    origins: Vec<(Origin, u8)>,
    /// Every indexed message's sender, with its position in the block, sorted.
    senders: Vec<(u32, u8)>,
    /// Cells are `1 << shift` wide and high.
    shift: u32,
}

/// A block's indexed messages sent at one tick.
#[derive(Debug)]
pub struct TickCells {
    /// The tick.
    pub tick: u64,
    /// The messages, as bits by position in the block.
    pub all: u128,
    /// `(cell, position in the block)`, sorted; a cell is `row << 32 | column`.
    cells: Vec<(u64, u8)>,
}

/// The bit of message `i`.
fn bit(i: u8) -> u128 {
    1u128 << i
}

/// The messages listed under `key` in `list` (sorted `(key, position in the block)` pairs).
fn with_key<K: Ord + Copy>(list: &[(K, u8)], key: K) -> u128 {
    let from = list.partition_point(|&(k, _)| k < key);
    list[from..]
        .iter()
        .take_while(|&&(k, _)| k == key)
        .fold(0, |m, &(_, i)| m | bit(i))
}

/// The cell of a position on the grid.
fn cell(p: Pos, shift: u32) -> u64 {
    (u64::from(p.y as u32 >> shift) << 32) | u64::from(p.x as u32 >> shift)
}

impl BlockIndex {
    /// The index of a block of `entries` in the run of `scenario`.
    ///
    /// The block is the first [`BLOCK`] of them: message `i` of the block is the `i`-th.
    pub fn new<'m, S: Slots>(entries: impl IntoIterator<Item = Entry<'m, S>>, scenario: &Scenario) -> Self {
        let c = &scenario.config;
        let (w, h) = (c.world.width, c.world.height);
        let team = scenario.team_size();
        // Cells about half the range wide: a receiver's reach spans a few of them a side.
        let shift = (c.comms.range / 2).max(1).ilog2().min(16);
        let mut index = BlockIndex {
            loose: 0,
            ticks: Vec::new(),
            origins: Vec::with_capacity(BLOCK),
            senders: Vec::with_capacity(BLOCK),
            shift,
        };
        for (
            i,
            Entry {
                origin, head, bytes, ..
            },
        ) in entries.into_iter().take(BLOCK).enumerate()
        {
            let i = i as u8;
            index.origins.push((origin, i));
            let indexed = wire::versioned_header(head, bytes).filter(|hd| {
                let p = hd.pos;
                (hd.sender as usize) < team && p.x >= 0 && p.y >= 0 && (p.x as usize) < w && (p.y as usize) < h
            });
            let Some(hd) = indexed else {
                index.loose |= bit(i);
                continue;
            };
            index.senders.push((hd.sender, i));
            let at = match index.ticks.iter().position(|t| t.tick == hd.tick) {
                Some(at) => at,
                None => {
                    index.ticks.push(TickCells {
                        tick: hd.tick,
                        all: 0,
                        cells: Vec::new(),
                    });
                    index.ticks.len() - 1
                }
            };
            let t = &mut index.ticks[at];
            t.all |= bit(i);
            t.cells.push((cell(hd.pos, shift), i));
        }
        index.origins.sort_unstable();
        index.senders.sort_unstable();
        for t in &mut index.ticks {
            t.cells.sort_unstable();
        }
        index
    }

    /// The messages published by `origin`.
    pub fn of_origin(&self, origin: Origin) -> u128 {
        with_key(&self.origins, origin)
    }

    /// The indexed messages whose header names `sender`.
    pub fn of_sender(&self, sender: u32) -> u128 {
        with_key(&self.senders, sender)
    }

    /// The messages of `t` sent from a cell that meets the square of half-side `r` around `pos`.
    ///
    /// Every message of `t` sent at most `r` cells from `pos` along both axes is among them.
    pub fn near(&self, t: &TickCells, pos: Pos, r: i64) -> u128 {
        let (Some(&(first, _)), Some(&(last, _))) = (t.cells.first(), t.cells.last()) else {
            return 0;
        };
        let (x1, y1) = (i64::from(pos.x) + r, i64::from(pos.y) + r);
        if x1 < 0 || y1 < 0 {
            return 0;
        }
        let to_cell = |v: i64| (v.clamp(0, i64::from(u32::MAX)) as u64) >> self.shift;
        let (cx0, cx1) = (to_cell(i64::from(pos.x) - r), to_cell(x1));
        // Only the rows the tick's messages occupy.
        let (cy0, cy1) = (
            to_cell(i64::from(pos.y) - r).max(first >> 32),
            to_cell(y1).min(last >> 32),
        );
        let mut m = 0;
        for cy in cy0..=cy1 {
            let (lo, hi) = ((cy << 32) | cx0, (cy << 32) | cx1);
            let from = t.cells.partition_point(|&(k, _)| k < lo);
            for &(k, i) in &t.cells[from..] {
                if k > hi {
                    break;
                }
                m |= bit(i);
            }
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{Header, PeerBody, PeerMessage, VersionVector};

    /// A digest from `sender` at `pos` and `tick` (its body does not matter to the index).
    fn message(sender: u32, tick: u64, pos: Pos) -> Vec<u8> {
        let header = Header {
            version: wire::VERSION,
            sender,
            seq: tick,
            tick,
            pos,
        };
        let body = PeerBody::Digest(VersionVector::from_pairs(&[]));
        wire::encode_peer(&PeerMessage { header, body }).expect("encode")
    }

    proptest::proptest! {
        /// The index finds every message of a tick sent within `r` of a position along both axes.
        ///
        /// It does so by origin and by sender; what it cannot place (unknown sender, off the grid,
        /// not a message) it leaves loose.
        #[test]
        fn near_covers_every_message_within_reach(
            picks in proptest::collection::vec((0u32..12, 0u64..3, -4i32..70, -4i32..70, 0u64..5), 1..=BLOCK),
            at in (0i32..64, 0i32..64),
            r in 1i64..24,
            range in 1u32..40,
        ) {
            let sets = ["world.width=64".into(), "world.height=64".into(), format!("comms.range={range}")];
            let s = Scenario::default_with(&sets).expect("scenario");
            let team = s.team_size() as u32;
            let bytes: Vec<Vec<u8>> = picks
                .iter()
                .map(|&(sender, tick, x, y, _)| if tick == 2 && x < 0 { vec![0xff] } else { message(sender, tick, Pos::new(x, y)) })
                .collect();
            let entries = picks.iter().zip(&bytes).map(|(&(.., origin), b)| Entry::<()> {
                origin,
                head: &b[..b.len().min(wire::HEAD)],
                bytes: b,
                slot: &(),
            });
            let index = BlockIndex::new(entries, &s);
            let pos = Pos::new(at.0, at.1);
            for (i, &(sender, tick, x, y, origin)) in picks.iter().enumerate() {
                let bit = 1u128 << i;
                proptest::prop_assert!(index.of_origin(origin) & bit != 0);
                let placed = bytes[i].len() > 1 && sender < team && (0..64).contains(&x) && (0..64).contains(&y);
                proptest::prop_assert_eq!(index.loose & bit == 0, placed);
                if !placed {
                    continue;
                }
                proptest::prop_assert!(index.of_sender(sender) & bit != 0);
                let t = index.ticks.iter().find(|t| t.tick == tick).expect("the tick is indexed");
                proptest::prop_assert!(t.all & bit != 0);
                let within = (i64::from(x) - i64::from(pos.x)).abs() <= r && (i64::from(y) - i64::from(pos.y)).abs() <= r;
                if within {
                    proptest::prop_assert!(index.near(t, pos, r) & bit != 0);
                }
            }
        }
    }
}

//! Which messages of a [`Block`] a receiver with a radio range can hear, decided for the whole
//! block at once.
//!
//! In a large team with a finite range, each receiver drops most messages of a tick on their
//! header: the sender is out of reach. Dropping them one by one costs a visit per message and
//! receiver, which grows with the square of the team. A [`BlockIndex`] sorts a block's messages
//! by tick and by coarse cell of the sender's position, once for all receivers (it is a function
//! of the block's messages and the run alone, kept in the block's memo); a receiver then visits
//! only the messages in cells its reach touches, and counts the others as out of range, exactly
//! as it would have dropped them one by one.
//!
//! Exactly means: a message is counted in bulk only if receiving it alone would drop it for
//! [`DropCause::Range`](crate::wire::DropCause::Range) at the same tick. Every message whose
//! header is not of this version, names no sender of the team, or a position off the grid is
//! visited, as is any message whose sender is the receiver itself, every message of a tick
//! after the receiver's, and every message of a tick at which a partition may cut one of the
//! receiver's links.

use crate::config::Scenario;
use crate::grid::Pos;
use crate::transport::{Block, Origin, BLOCK};
use crate::wire;

// A block's messages are bits of a `u128` and positions in a `u8`.
const _: () = assert!(BLOCK <= 128);

/// The index of one [`Block`]'s messages.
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
    /// The index of `block` (at most [`BLOCK`] messages) in the run of `scenario`.
    pub fn new(block: &dyn Block, scenario: &Scenario) -> Self {
        let c = &scenario.config;
        let (w, h) = (c.world.width, c.world.height);
        let team = scenario.team_size();
        // Cells about half the range wide: a receiver's reach spans a few of them a side.
        let shift = (c.comms.range / 2).max(1).ilog2().min(16);
        let mut index = BlockIndex {
            loose: 0,
            ticks: Vec::new(),
            origins: Vec::with_capacity(block.len()),
            senders: Vec::with_capacity(block.len()),
            shift,
        };
        for i in 0..block.len().min(BLOCK) as u8 {
            let Some((origin, head, bytes, _)) = block.get(usize::from(i)) else {
                continue;
            };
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

    /// The messages of `t` sent from a cell that meets the square of half-side `r` around
    /// `pos`: every message of `t` sent at most `r` cells from `pos` along both axes is among
    /// them.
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
    use std::cell::Cell;
    use std::sync::Arc;

    use super::*;
    use crate::agent::Mailbox;
    use crate::transport::Memo;
    use crate::wire::DropCause;
    use crate::world::World;

    /// A block of messages, noting which of them were looked at.
    struct TestBlock {
        entries: Vec<(Origin, Vec<u8>, Memo)>,
        memo: Memo,
        looked_at: Cell<u128>,
    }

    impl Block for TestBlock {
        fn len(&self) -> usize {
            self.entries.len()
        }

        fn get(&self, i: usize) -> Option<(Origin, &[u8], &[u8], &Memo)> {
            let (origin, bytes, memo) = self.entries.get(i)?;
            self.looked_at.set(self.looked_at.get() | 1 << i);
            Some((*origin, &bytes[..bytes.len().min(crate::transport::HEAD)], bytes, memo))
        }

        fn memo(&self) -> &Memo {
            &self.memo
        }
    }

    /// A 64×64 run of 4 + 4 agents with radio range 8, optionally a partition.
    fn scenario(range: u32, cut: bool) -> (Arc<Scenario>, World) {
        let mut sets = vec![
            "world.width=64".to_string(),
            "world.height=64".to_string(),
            "team[0].count=4".to_string(),
            "team[1].count=4".to_string(),
            format!("comms.range={range}"),
        ];
        if cut {
            sets.push(r#"faults=[{ kind = "partition", groups = [[0, 1, 2], [3, 4, 5]], from = 4, to = 6 }]"#.into());
        }
        let s = Arc::new(Scenario::default_with(&sets).expect("scenario"));
        let w = World::generate(&s.config.world, s.config.seed);
        (s, w)
    }

    /// The bytes of an observation by `sender` (of the team's kinds, cycling) with this header.
    fn observation(s: &Scenario, w: &World, sender: u32, seq: u64, tick: u64, pos: Pos) -> Vec<u8> {
        wire::encode_peer(&crate::agent::tests::observation_at(s, w, sender, seq, tick, pos)).expect("encode")
    }

    /// The origin of agent `i`'s endpoint in these tests.
    fn origin_of(i: u32) -> Origin {
        100 + u64::from(i)
    }

    /// One message of a test block: `(what, sender, x, y, tick before now + 2, seq, origin)`.
    type Pick = (u8, u32, i32, i32, u64, u64, u64);

    fn block(s: &Scenario, w: &World, picks: &[Pick], now: u64, own: u32) -> TestBlock {
        let entries = picks
            .iter()
            .map(|&(what, sender, x, y, back, seq, o)| {
                let tick = (now + 1).saturating_sub(back);
                let good = observation(s, w, sender, seq, tick, Pos::new(x, y));
                let (origin, bytes) = match what {
                    // Honest, from the sender's origin.
                    0..=4 => (origin_of(sender), good),
                    // From another origin: forged, if the sender was seen first elsewhere.
                    5 => (origin_of(o as u32 % 10), good),
                    // Garbage, truncated, and another protocol version.
                    6 => (origin_of(sender), o.to_le_bytes().to_vec()),
                    7 => (origin_of(sender), good[..good.len() / 2].to_vec()),
                    8 => {
                        let mut b = good;
                        b[0] = b[0].wrapping_add(1);
                        (origin_of(sender), b)
                    }
                    // The receiver's own (never handed to it), or in its name by another.
                    _ => (
                        origin_of(if o % 2 == 0 { own } else { sender }),
                        observation(s, w, own, seq, tick, Pos::new(x, y)),
                    ),
                };
                (origin, bytes, Memo::new())
            })
            .collect();
        TestBlock {
            entries,
            memo: Memo::new(),
            looked_at: Cell::new(0),
        }
    }

    /// Receive `block` one message at a time, as a transport handing it message by message would.
    fn one_by_one(m: &mut Mailbox, block: &TestBlock, skip: Origin, now: u64) {
        for (origin, bytes, _) in &block.entries {
            if *origin != skip {
                m.receive_headed(
                    *origin,
                    &bytes[..bytes.len().min(crate::transport::HEAD)],
                    bytes,
                    &Memo::new(),
                    now,
                    None,
                );
            }
        }
    }

    proptest::proptest! {
        /// A mailbox that takes in a block through its index ends in the state of one that took
        /// in its messages one by one: the same drops by cause, early or not, and the same
        /// messages delivered, whether it made the index or found it made by another receiver.
        #[test]
        fn a_block_received_through_its_index_is_received_as_one_by_one(
            picks in proptest::collection::vec(
                (0u8..10, 0u32..10, -3i32..68, -3i32..68, 0u64..4, 0u64..3, 0u64..40),
                0..=BLOCK,
            ),
            receivers in proptest::collection::vec((0u32..8, 0i32..64, 0i32..64), 1..4),
            range in proptest::prop_oneof![proptest::strategy::Just(0u32), 1u32..24],
            cut in proptest::bool::ANY,
        ) {
            let (s, w) = scenario(range, cut);
            let now = 5;
            for &(me, x, y) in &receivers {
                let b = block(&s, &w, &picks, now, me);
                // Another receiver makes the index first, in half the cases.
                if x % 2 == 0 {
                    let mut other = Mailbox::new(s.clone(), (me + 1) % 8);
                    other.at(Pos::new(y, x));
                    other.receive_block(&b, origin_of((me + 1) % 8), now, None);
                }
                let (pos, skip) = (Pos::new(x, y), origin_of(me));
                let (mut by_index, mut single) = (Mailbox::new(s.clone(), me), Mailbox::new(s.clone(), me));
                by_index.at(pos);
                single.at(pos);
                by_index.receive_block(&b, skip, now, None);
                one_by_one(&mut single, &b, skip, now);
                proptest::prop_assert_eq!(&by_index.counters, &single.counters);
                for t in [now, now + 1, now + 3] {
                    let (got, want) = (by_index.deliver(t, pos), single.deliver(t, pos));
                    proptest::prop_assert_eq!(got, want);
                    proptest::prop_assert_eq!(&by_index.counters, &single.counters);
                }
                by_index.count_early(u64::MAX);
                single.count_early(u64::MAX);
                proptest::prop_assert_eq!(&by_index.counters, &single.counters);
            }
        }
    }

    /// A receiver looks at none of a block's messages from beyond its reach, and counts them
    /// all: those of past ticks at once, those of its own tick once it is past.
    #[test]
    fn messages_beyond_reach_are_counted_without_being_looked_at() {
        let (s, w) = scenario(8, false);
        let now = 5;
        // 100 messages from the far corner, at ticks 4 and 5, and 8 from next to the receiver.
        let mut picks: Vec<Pick> = (0..100)
            .map(|i| (0, 1 + i % 7, 60, 60, 1 + i as u64 % 2, i as u64, 0))
            .collect();
        picks.extend((0..8).map(|i| (0, 1 + i % 7, 3, 4, 2, 200 + i as u64, 0)));
        let b = block(&s, &w, &picks, now, 0);
        let mut first = Mailbox::new(s.clone(), 7);
        first.at(Pos::new(60, 60));
        first.receive_block(&b, origin_of(7), now, None);
        b.looked_at.set(0);
        let mut m = Mailbox::new(s.clone(), 0);
        m.at(Pos::new(2, 2));
        m.receive_block(&b, origin_of(0), now, None);
        assert_eq!(
            b.looked_at.get(),
            ((1u128 << 8) - 1) << 100,
            "only the 8 near ones are looked at"
        );
        assert_eq!(m.counters.dropped.get(&DropCause::Range), Some(&50));
        m.count_early(now + 1);
        assert_eq!(m.counters.dropped.get(&DropCause::Range), Some(&100));
    }
}

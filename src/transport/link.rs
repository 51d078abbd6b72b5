//! The link model, applied by each receiver to every message it admits.
//!
//! [`LinkModel::admit`] decides, for one message from one sender, whether this receiver gets it
//! and at which tick: a partition fault cuts it, the radio range (from the sender's position in
//! the header) may be too short, the Gilbert–Elliott chain of the directed link may be in its bad
//! state, Bernoulli loss may strike, and delay plus jitter set the delivery tick. Every draw is a
//! stateless function of (run seed, receiver, sender, sequence), so the outcome does not depend
//! on which transport carried the bytes or when they arrived. [`Bandwidth`] caps the bytes a
//! receiver accepts per tick.

use std::collections::BTreeMap;

use crate::config::{CommsConfig, FaultConfig};
use crate::grid::Pos;
use crate::rng::{self, Purpose};
use crate::wire::DropCause;

/// A cut between two groups of agents during `[from, to)`.
#[derive(Debug, Clone, PartialEq)]
struct Cut {
    a: Vec<u32>,
    b: Vec<u32>,
    from: u64,
    to: u64,
}

impl Cut {
    fn separates(&self, x: u32, y: u32) -> bool {
        (self.a.contains(&x) && self.b.contains(&y)) || (self.a.contains(&y) && self.b.contains(&x))
    }
}

/// One receiver's link model.
#[derive(Debug, Clone)]
pub struct LinkModel {
    seed: u64,
    me: u32,
    comms: CommsConfig,
    cuts: Vec<Cut>,
    /// Gilbert–Elliott state per sender: `true` = bad.
    bad: BTreeMap<u32, bool>,
    /// [`first_beyond`] the range, and the range plus the receiver's slack.
    ///
    /// See [`LinkModel::with_slack`] for the slack. The range checks compare squared distances with
    /// these.
    beyond_range: f64,
    beyond_reach: f64,
}

/// The least `d2` whose square root is above `limit`.
///
/// `d2` is a squared distance, as [`Pos::distance_squared`] gives it. For every `d2 ≥ 0`,
/// `d2 >= first_beyond(limit)` exactly when `d2.sqrt() > limit`. The square root is correctly
/// rounded, so it never decreases as `d2` grows, and the `d2` above `limit` are all the floats from
/// one on; this finds that one. A receiver checks every message's sender against its radio range:
/// comparing squares skips a square root per message with the same outcome.
pub fn first_beyond(limit: f64) -> f64 {
    if limit.is_nan() || limit < 0.0 {
        return 0.0;
    }
    if limit == f64::INFINITY {
        return f64::INFINITY;
    }
    let mut x = limit * limit;
    while x > 0.0 && x.next_down().sqrt() > limit {
        x = x.next_down();
    }
    while x.sqrt() <= limit {
        x = x.next_up();
    }
    x
}

impl LinkModel {
    /// The link model of receiver `me`.
    pub fn new(seed: u64, me: u32, comms: &CommsConfig, faults: &[FaultConfig]) -> Self {
        let cuts = faults
            .iter()
            .filter_map(|f| match f {
                FaultConfig::Partition { groups, from, to } => Some(Cut {
                    a: groups[0].iter().map(|&i| i as u32).collect(),
                    b: groups[1].iter().map(|&i| i as u32).collect(),
                    from: *from,
                    to: *to,
                }),
                _ => None,
            })
            .collect();
        let range = f64::from(comms.range);
        Self {
            seed,
            me,
            comms: comms.clone(),
            cuts,
            bad: BTreeMap::new(),
            beyond_range: first_beyond(range),
            beyond_reach: first_beyond(range),
        }
    }

    /// This model for a receiver with a slack of `slack` cells.
    ///
    /// The receiver moves at most `slack` cells between receiving a message and admitting it (see
    /// [`LinkModel::out_of_reach`]).
    pub fn with_slack(mut self, slack: f64) -> Self {
        self.beyond_reach = first_beyond(f64::from(self.comms.range) + slack);
        self
    }

    /// The largest whole `r` with `r²` below the squared reach (the range plus the slack).
    ///
    /// A sender more than `r` cells away along either axis is out of reach (`(r + 1)²` is not below
    /// it). `None` without a range.
    pub fn reach_square(&self) -> Option<i64> {
        if self.comms.range == 0 {
            return None;
        }
        let bound = self.beyond_reach;
        let square = |r: i64| (i128::from(r) * i128::from(r)) as f64;
        let mut r = (bound.sqrt().floor() as i64).max(0);
        while r > 0 && square(r) >= bound {
            r -= 1;
        }
        while square(r + 1) < bound {
            r += 1;
        }
        Some(r)
    }

    /// Whether some link of this receiver may be cut at `tick`.
    ///
    /// If not, [`LinkModel::is_cut`] is false for it and every sender.
    pub fn cut_at(&self, tick: u64) -> bool {
        self.cuts
            .iter()
            .any(|c| tick >= c.from && tick < c.to && (c.a.contains(&self.me) || c.b.contains(&self.me)))
    }

    /// Whether the link between `a` and `b` is cut at `tick`.
    pub fn is_cut(&self, a: u32, b: u32, tick: u64) -> bool {
        self.cuts
            .iter()
            .any(|c| tick >= c.from && tick < c.to && c.separates(a, b))
    }

    /// Whether a message from `sender` will surely be dropped by [`LinkModel::admit`].
    ///
    /// The message was sent at `sent_tick` from `sender_pos`; the receiver is now at `my_pos` and
    /// moves at most its slack ([`LinkModel::with_slack`], 0 unless set) before the message is
    /// admitted. The message is surely dropped when cut by a partition, or out of range by more
    /// than the slack. Both checks are stateless, so dropping such a message early changes no other
    /// decision.
    pub fn out_of_reach(&self, sender: u32, sent_tick: u64, sender_pos: Pos, my_pos: Pos) -> Option<DropCause> {
        if self.is_cut(self.me, sender, sent_tick) {
            return Some(DropCause::Partition);
        }
        if self.comms.range > 0 && sender_pos.distance_squared(my_pos) >= self.beyond_reach {
            return Some(DropCause::Range);
        }
        None
    }

    /// Decide one message from `sender` to this receiver at `my_pos`.
    ///
    /// The message has sequence `seq` and was sent at `sent_tick` from `sender_pos`. Messages from
    /// one sender must be admitted in sequence order. Returns the tick at which it is delivered, or
    /// why it is dropped.
    pub fn admit(
        &mut self,
        sender: u32,
        seq: u64,
        sent_tick: u64,
        sender_pos: Pos,
        my_pos: Pos,
    ) -> Result<u64, DropCause> {
        if self.is_cut(self.me, sender, sent_tick) {
            return Err(DropCause::Partition);
        }
        if self.comms.range > 0 && sender_pos.distance_squared(my_pos) >= self.beyond_range {
            return Err(DropCause::Range);
        }
        let (me, s) = (u64::from(self.me), u64::from(sender));
        if let Some(b) = self.comms.burst {
            let state = self.bad.entry(sender).or_insert(false);
            let u = rng::unit(self.seed, Purpose::Burst, me, s, seq);
            *state = if *state { u >= b.leave } else { u < b.enter };
            if *state {
                let v = rng::unit(self.seed, Purpose::Burst, me, s, seq ^ (1 << 63));
                if v < b.loss {
                    return Err(DropCause::Burst);
                }
            }
        }
        if self.comms.loss > 0.0 && rng::unit(self.seed, Purpose::Loss, me, s, seq) < self.comms.loss {
            return Err(DropCause::Loss);
        }
        let jitter = if self.comms.jitter > 0 {
            let u = rng::unit(self.seed, Purpose::Jitter, me, s, seq);
            ((u * f64::from(self.comms.jitter + 1)) as u64).min(u64::from(self.comms.jitter))
        } else {
            0
        };
        Ok(sent_tick + 1 + u64::from(self.comms.delay) + jitter)
    }
}

/// A receiver's per-tick byte budget.
#[derive(Debug, Clone)]
pub struct Bandwidth {
    limit: u64,
    tick: u64,
    used: u64,
}

impl Bandwidth {
    /// A budget of `limit` bytes per tick; 0 = unlimited.
    pub fn new(limit: u64) -> Self {
        Self {
            limit,
            tick: 0,
            used: 0,
        }
    }

    /// Take `bytes` from the budget of `tick`; false if it does not fit.
    pub fn take(&mut self, tick: u64, bytes: u64) -> bool {
        if self.limit == 0 {
            return true;
        }
        if tick != self.tick {
            self.tick = tick;
            self.used = 0;
        }
        if self.used + bytes > self.limit {
            return false;
        }
        self.used += bytes;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::BurstConfig;

    fn comms() -> CommsConfig {
        CommsConfig::default()
    }

    #[test]
    fn bernoulli_loss_matches_its_rate() {
        let mut c = comms();
        c.loss = 0.3;
        let mut l = LinkModel::new(5, 0, &c, &[]);
        let n = 20_000;
        let lost = (0..n)
            .filter(|&q| l.admit(1, q, 0, Pos::new(0, 0), Pos::new(0, 0)).is_err())
            .count();
        let rate = lost as f64 / n as f64;
        // Binomial std at n = 20,000 is ~0.0032; allow 4 sigma.
        assert!((rate - 0.3).abs() < 0.013, "rate {rate}");
    }

    #[test]
    fn delay_and_jitter_set_the_delivery_tick() {
        let mut c = comms();
        c.delay = 3;
        c.jitter = 2;
        let mut l = LinkModel::new(5, 0, &c, &[]);
        let ticks: Vec<u64> = (0..2000)
            .map(|q| l.admit(1, q, 10, Pos::new(0, 0), Pos::new(0, 0)).unwrap_or(0))
            .collect();
        assert!(ticks.iter().all(|&t| (14..=16).contains(&t)));
        for t in 14..=16 {
            let share = ticks.iter().filter(|&&x| x == t).count() as f64 / 2000.0;
            assert!((share - 1.0 / 3.0).abs() < 0.05, "tick {t}: {share}");
        }
    }

    proptest::proptest! {
        /// Comparing squares with `first_beyond` decides as the square root does.
        ///
        /// This holds for integer squared distances (all a grid gives) and any float.
        #[test]
        fn squares_beyond_decide_as_the_root(limit in 0.0f64..2000.0, d2 in 0u64..5_000_000, x in 0.0f64..1e7) {
            let b = first_beyond(limit);
            for v in [d2 as f64, x, limit * limit, (limit * limit).next_up(), (limit * limit).next_down()] {
                let v = v.max(0.0);
                proptest::prop_assert_eq!(v >= b, v.sqrt() > limit, "limit {} d2 {}", limit, v);
            }
            let r = limit.round();
            for v in [r * r, r * r + 1.0, (r * r - 1.0).max(0.0)] {
                proptest::prop_assert_eq!(v >= first_beyond(r), v.sqrt() > r);
            }
        }
    }

    #[test]
    fn range_and_partition_cut_links() {
        let mut c = comms();
        c.range = 10;
        let faults = [FaultConfig::Partition {
            groups: [vec![0], vec![2]],
            from: 5,
            to: 8,
        }];
        let mut l = LinkModel::new(1, 0, &c, &faults);
        assert_eq!(l.admit(1, 0, 0, Pos::new(20, 0), Pos::new(0, 0)), Err(DropCause::Range));
        assert!(l.admit(1, 1, 0, Pos::new(6, 8), Pos::new(0, 0)).is_ok());
        assert_eq!(
            l.admit(2, 0, 6, Pos::new(1, 1), Pos::new(0, 0)),
            Err(DropCause::Partition)
        );
        assert!(
            l.admit(2, 1, 8, Pos::new(1, 1), Pos::new(0, 0)).is_ok(),
            "healed at tick 8"
        );
    }

    /// Gilbert–Elliott: the long-run loss is enter/(enter+leave) × loss, and losses come in bursts.
    #[test]
    fn burst_loss_has_the_stationary_rate_and_clusters() {
        let mut c = comms();
        c.burst = Some(BurstConfig {
            enter: 0.05,
            leave: 0.2,
            loss: 1.0,
        });
        let mut l = LinkModel::new(9, 0, &c, &[]);
        let n = 50_000;
        let lost: Vec<bool> = (0..n)
            .map(|q| l.admit(1, q, 0, Pos::new(0, 0), Pos::new(0, 0)).is_err())
            .collect();
        let rate = lost.iter().filter(|&&x| x).count() as f64 / n as f64;
        assert!((rate - 0.2).abs() < 0.02, "stationary rate {rate}");
        let after_loss = lost.windows(2).filter(|w| w[0]).count() as f64;
        let both = lost.windows(2).filter(|w| w[0] && w[1]).count() as f64;
        assert!(both / after_loss > 0.7, "a loss is followed by a loss ~80% of the time");
    }

    #[test]
    fn bandwidth_caps_bytes_per_tick() {
        let mut b = Bandwidth::new(100);
        assert!(b.take(1, 60));
        assert!(!b.take(1, 60));
        assert!(b.take(1, 40));
        assert!(b.take(2, 100), "the budget renews each tick");
    }
}

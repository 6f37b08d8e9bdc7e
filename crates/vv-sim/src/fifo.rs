//! Links between units.
//!
//! A FIFO is single-writer/single-reader on purpose: with one writer, the
//! per-cycle width budget and the order of items never depend on which unit
//! is ticked first. Items carry the cycle at which they become visible, so
//! latency costs nothing per cycle (no shifting pipeline registers).

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// Largest capacity accepted; the occupancy histogram has `capacity + 1`
/// buckets, so this bounds its memory.
pub const MAX_CAPACITY: u32 = 1 << 20;

/// Static parameters of a link.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FifoSpec {
    /// Name used in statistics and deadlock reports.
    pub name: String,
    /// Words that may be in the FIFO at once, in flight or waiting (≥ 1). An item
    /// of `w` words takes `w` of them; an item larger than the whole capacity passes
    /// only through an empty FIFO.
    pub capacity: u32,
    /// Cycles from push to earliest pop (≥ 1).
    pub latency: u32,
    /// Words the FIFO transfers per cycle (≥ 1), on both ends: an item of `w` words
    /// occupies the write port for `w / width` cycles (fractions carry over to the next
    /// item) and becomes visible `latency` cycles after its last word was written; the
    /// reader pops at most `width` words a cycle (always at least one item).
    pub width: u32,
}

impl FifoSpec {
    /// A spec with the given parameters; checked by [`FifoSpec::validate`]
    /// when added to an engine.
    pub fn new(name: impl Into<String>, capacity: u32, latency: u32, width: u32) -> Self {
        FifoSpec {
            name: name.into(),
            capacity,
            latency,
            width,
        }
    }

    /// Rejects parameters the timing model cannot honour.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |what: &'static str, value: u32| ConfigError::InvalidFifo {
            fifo: self.name.clone(),
            what,
            value,
        };
        if self.capacity == 0 || self.capacity > MAX_CAPACITY {
            return Err(bad("capacity", self.capacity));
        }
        if self.latency == 0 {
            return Err(bad("latency", self.latency));
        }
        if self.width == 0 {
            return Err(bad("width", self.width));
        }
        Ok(())
    }
}

/// Why a push was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum RefuseReason {
    /// Capacity reached (counting room freed this cycle as still occupied).
    Full,
    /// This cycle's width is used up.
    WidthExhausted,
    /// The pushing unit is not the FIFO's declared writer.
    NotWriter,
}

/// A refused push hands the item back so the sender can keep it and stall.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PushRefused<M> {
    /// The item that was not accepted.
    pub item: M,
    /// Why.
    pub reason: RefuseReason,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct Slot<M> {
    pub ready: u64,
    pub words: u32,
    pub item: M,
}

const NEVER: u64 = u64::MAX;

/// Mutable state of one link; plain data for checkpoints.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct Fifo<M> {
    pub spec: FifoSpec,
    pub writer: u32,
    pub reader: u32,
    pub q: VecDeque<Slot<M>>,
    /// Words in `q`.
    pub words: u64,
    /// Write port time in word slots (`cycle · width + slot`): the first free slot.
    pub port_free: u64,
    pub pop_cycle: u64,
    /// Items and words popped in `pop_cycle`.
    pub pops_in_cycle: u32,
    pub pop_words_in_cycle: u64,
    pub refused_cycle: u64,
    pub refused_in_cycle: u32,
    pub pushes: u64,
    pub pops: u64,
    pub refused: u64,
    /// Words accepted.
    pub words_pushed: u64,
    /// `hist[k]` = number of cycles that ended with occupancy `k` words.
    pub hist: Vec<u64>,
    /// First cycle whose end occupancy is not yet in `hist`.
    pub hist_from: u64,
}

pub(crate) const NO_UNIT: u32 = u32::MAX;

impl<M> Fifo<M> {
    pub fn new(spec: FifoSpec) -> Self {
        let cap = spec.capacity as usize;
        Fifo {
            q: VecDeque::with_capacity(cap),
            hist: vec![0; cap + 1],
            spec,
            writer: NO_UNIT,
            reader: NO_UNIT,
            words: 0,
            port_free: 0,
            pop_cycle: NEVER,
            pops_in_cycle: 0,
            pop_words_in_cycle: 0,
            refused_cycle: NEVER,
            refused_in_cycle: 0,
            pushes: 0,
            pops: 0,
            refused: 0,
            words_pushed: 0,
            hist_from: 0,
        }
    }

    #[inline]
    fn note_occupancy_change(&mut self, now: u64) {
        let k = (self.words as usize).min(self.hist.len() - 1);
        self.hist[k] += now - self.hist_from;
        self.hist_from = now;
    }

    /// Whether the read port can still take `words` words this cycle.
    #[inline]
    fn read_port_takes(&self, now: u64, words: u32) -> bool {
        self.pop_cycle != now
            || self.pop_words_in_cycle + u64::from(words) <= u64::from(self.spec.width)
    }

    /// Items that have arrived at `now` (0 when the read port's width is used up for
    /// the oldest one this cycle).
    #[inline]
    pub fn visible(&self, now: u64) -> usize {
        match self.q.front() {
            Some(f) if f.ready <= now && self.read_port_takes(now, f.words) => {}
            _ => return 0,
        }
        match self.q.back() {
            None => 0,
            Some(s) if s.ready <= now => self.q.len(),
            Some(_) => self.q.partition_point(|s| s.ready <= now),
        }
    }

    /// First cycle at which the write port has a free word slot.
    #[inline]
    pub fn port_free_cycle(&self) -> u64 {
        self.port_free / u64::from(self.spec.width)
    }

    /// Visibility cycle of the first item not yet visible at `now`.
    #[inline]
    pub fn next_arrival(&self, now: u64) -> Option<u64> {
        match self.q.back() {
            Some(s) if s.ready > now => {
                Some(self.q[self.q.partition_point(|s| s.ready <= now)].ready)
            }
            _ => None,
        }
    }

    /// Words popped this cycle (their room is seen by the writer next cycle only).
    #[inline]
    fn popped_now(&self, now: u64) -> u64 {
        if self.pop_cycle == now {
            self.pop_words_in_cycle
        } else {
            0
        }
    }

    /// Room in words as seen by the writer at `now`: pops of this cycle do not count
    /// yet, and the write port's slots left in this cycle bound it.
    #[inline]
    pub fn room(&self, now: u64) -> usize {
        let w = u64::from(self.spec.width);
        let port = (now.saturating_add(1).saturating_mul(w))
            .saturating_sub(self.port_free.max(now.saturating_mul(w)));
        let cap_room =
            u64::from(self.spec.capacity).saturating_sub(self.words + self.popped_now(now));
        cap_room.min(port) as usize
    }

    /// Whether an item of `words` words would be accepted at `now`.
    #[inline]
    pub fn fits(&self, now: u64, words: u32) -> bool {
        self.refusal(now, words).is_none()
    }

    /// Why an item of `words` words (≥ 1) would be refused at `now`, if it would.
    #[inline]
    pub fn refusal(&self, now: u64, words: u32) -> Option<RefuseReason> {
        let w = u64::from(self.spec.width);
        if self.port_free >= now.saturating_add(1).saturating_mul(w) {
            return Some(RefuseReason::WidthExhausted);
        }
        let held = self.words + self.popped_now(now);
        let fits = held + u64::from(words) <= u64::from(self.spec.capacity);
        // An item larger than the whole FIFO passes through an empty one.
        let empty = held == 0 && self.q.is_empty();
        if !(fits || empty) {
            return Some(RefuseReason::Full);
        }
        None
    }

    /// The oldest item, if it may be popped at `now`.
    #[inline]
    pub fn peek(&self, now: u64) -> Option<&M> {
        match self.q.front() {
            Some(s) if s.ready <= now && self.read_port_takes(now, s.words) => Some(&s.item),
            _ => None,
        }
    }

    #[inline]
    pub fn pop(&mut self, now: u64) -> Option<M> {
        match self.q.front() {
            Some(s) if s.ready <= now && self.read_port_takes(now, s.words) => {}
            _ => return None,
        }
        self.note_occupancy_change(now);
        let slot = self.q.pop_front()?;
        if self.pop_cycle != now {
            self.pop_cycle = now;
            self.pops_in_cycle = 0;
            self.pop_words_in_cycle = 0;
        }
        self.pops_in_cycle += 1;
        self.pop_words_in_cycle += u64::from(slot.words);
        self.words -= u64::from(slot.words);
        self.pops += 1;
        Some(slot.item)
    }

    /// Pushes an item of `words` words (≥ 1) or refuses. On success returns the
    /// visibility cycle.
    #[inline]
    pub fn push(&mut self, now: u64, item: M, words: u32) -> Result<u64, PushRefused<M>> {
        let words = words.max(1);
        if let Some(reason) = self.refusal(now, words) {
            self.refuse(now);
            return Err(PushRefused { item, reason });
        }
        self.note_occupancy_change(now);
        let w = u64::from(self.spec.width);
        let start = self.port_free.max(now.saturating_mul(w));
        let end = start.saturating_add(u64::from(words));
        self.port_free = end;
        let ready = ((end - 1) / w).saturating_add(u64::from(self.spec.latency));
        self.q.push_back(Slot { ready, words, item });
        self.words += u64::from(words);
        self.words_pushed += u64::from(words);
        self.pushes += 1;
        Ok(ready)
    }

    #[inline]
    pub fn refuse(&mut self, now: u64) {
        if self.refused_cycle != now {
            self.refused_cycle = now;
            self.refused_in_cycle = 0;
        }
        self.refused_in_cycle += 1;
        self.refused += 1;
    }

    /// Closes the histogram at `end` (exclusive).
    pub fn hist_until(&self, end: u64) -> Vec<u64> {
        let mut h = self.hist.clone();
        let k = (self.words as usize).min(h.len() - 1);
        h[k] += end.saturating_sub(self.hist_from);
        h
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn visibility_room_and_width() {
        let mut f: Fifo<u32> = Fifo::new(FifoSpec::new("f", 3, 2, 2));
        assert_eq!(f.room(0), 2, "width-limited");
        assert_eq!(f.push(0, 10, 1).unwrap(), 2);
        assert_eq!(f.push(0, 11, 1).unwrap(), 2);
        let r = f.push(0, 12, 1).unwrap_err();
        assert_eq!((r.item, r.reason), (12, RefuseReason::WidthExhausted));
        assert_eq!(f.room(1), 1, "capacity-limited");
        assert_eq!(f.push(1, 12, 1).unwrap(), 3);
        assert_eq!(f.push(1, 13, 1).unwrap_err().reason, RefuseReason::Full);
        // Nothing visible before the latency has passed.
        assert_eq!((f.visible(1), f.peek(1)), (0, None));
        assert_eq!(f.next_arrival(1), Some(2));
        assert_eq!(f.visible(2), 2);
        assert_eq!(f.next_arrival(2), Some(3));
        assert_eq!(f.pop(2), Some(10));
        // The pop of cycle 2 does not free room before cycle 3.
        assert_eq!(f.room(2), 0);
        assert_eq!(f.push(2, 13, 1).unwrap_err().reason, RefuseReason::Full);
        assert_eq!(f.room(3), 1);
        assert_eq!(f.pop(2), Some(11));
        assert_eq!(f.pop(2), None, "item 12 visible at 3 only");
        assert_eq!(f.pop(3), Some(12));
        assert_eq!(f.next_arrival(3), None);
        // End-of-cycle occupancy: c0:2 c1:3 c2:1 c3:0, then 0 until 5.
        assert_eq!(f.hist_until(5), vec![2, 1, 1, 1]);
        assert_eq!((f.pushes, f.pops, f.refused), (3, 3, 3));
    }

    #[test]
    fn items_are_sized_in_words() {
        // 8 words of capacity, 2 words a cycle, latency 1.
        let mut f: Fifo<u32> = Fifo::new(FifoSpec::new("f", 8, 1, 2));
        // 5 words take the write port for cycles 0, 1 and half of 2: visible at 2 + 1.
        assert_eq!(f.push(0, 1, 5).unwrap(), 3);
        assert_eq!(
            f.push(0, 2, 1).unwrap_err().reason,
            RefuseReason::WidthExhausted
        );
        assert_eq!(f.port_free_cycle(), 2);
        assert_eq!(f.room(1), 0, "write port busy all of cycle 1");
        // Cycle 2: one slot left on the port, 3 words of capacity.
        assert_eq!(f.room(2), 1);
        assert_eq!(f.push(2, 2, 1).unwrap(), 3);
        assert_eq!(f.push(3, 3, 3).unwrap_err().reason, RefuseReason::Full);
        assert_eq!(f.words, 6);
        // The read port takes 2 words a cycle, but always one item.
        assert_eq!(f.visible(3), 2);
        assert_eq!(f.pop(3), Some(1));
        assert_eq!(f.visible(3), 0, "5 words popped this cycle");
        assert_eq!(f.pop(3), None);
        assert_eq!(f.pop(4), Some(2));
        // An item larger than the FIFO passes an empty one only.
        assert_eq!(f.push(4, 9, 20).unwrap_err().reason, RefuseReason::Full);
        assert!(f.fits(5, 20));
        assert_eq!(f.push(5, 9, 20).unwrap(), 5 + 9 + 1);
        assert_eq!(f.words_pushed, 26);
    }

    #[test]
    fn invalid_specs() {
        assert!(FifoSpec::new("a", 1, 1, 1).validate().is_ok());
        for s in [
            FifoSpec::new("a", 0, 1, 1),
            FifoSpec::new("a", 1, 0, 1),
            FifoSpec::new("a", 1, 1, 0),
            FifoSpec::new("a", MAX_CAPACITY + 1, 1, 1),
        ] {
            assert!(s.validate().is_err(), "{s:?}");
        }
    }
}

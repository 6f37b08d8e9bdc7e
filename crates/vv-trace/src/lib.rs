//! Views of a run, written by engine observers (`vv_sim::observe`): VCD waveforms
//! ([`vcd::VcdWriter`]) and Perfetto / Chrome trace-event timelines
//! ([`perfetto::PerfettoWriter`]). Formats, signals and tracks: `docs/TRACES.md`.
//!
//! Both reproduce the per-cycle picture that naive ticking would show, whatever the tick
//! mode: unit states come from [`vv_sim::StateTracker`] (a sleeping unit keeps the state
//! of the tick that put it to sleep) and link values are per-cycle aggregates (end-of-cycle
//! occupancy, pushes and pops per cycle), which do not depend on the order units are
//! ticked in. A smart run's file is byte for byte the naive run's.

pub mod perfetto;
pub mod vcd;

use std::io::{self, Write};

/// A cycle window `start .. end` (end exclusive).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    /// First cycle written.
    pub start: u64,
    /// One past the last cycle written.
    pub end: u64,
}

impl Window {
    /// Every cycle.
    pub const ALL: Window = Window {
        start: 0,
        end: u64::MAX,
    };

    /// Whether cycle `c` is inside.
    #[inline]
    pub fn contains(self, c: u64) -> bool {
        c >= self.start && c < self.end
    }
}

/// A writer that stops writing past `cap` bytes but keeps counting, so the caller can
/// refuse a file that would be too large and say how large it would have been.
pub struct Capped<W: Write> {
    inner: Option<W>,
    written: u64,
    cap: u64,
    error: Option<io::Error>,
}

impl<W: Write> Capped<W> {
    /// Writes to `inner` up to `cap` bytes (`u64::MAX`: no cap).
    pub fn new(inner: W, cap: u64) -> Self {
        Capped {
            inner: Some(inner),
            written: 0,
            cap,
            error: None,
        }
    }

    /// Bytes written or, past the cap, that would have been written.
    pub fn bytes(&self) -> u64 {
        self.written
    }

    /// Whether the cap was exceeded (the output is then incomplete).
    pub fn over_cap(&self) -> bool {
        self.written > self.cap
    }

    /// The first I/O error of the underlying writer, and the writer if it is still there.
    pub fn finish(mut self) -> Result<Option<W>, io::Error> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        if let Some(w) = self.inner.as_mut() {
            w.flush()?;
        }
        Ok(self.inner)
    }
}

impl<W: Write> Write for Capped<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.written += buf.len() as u64;
        if self.written > self.cap {
            self.inner = None;
        }
        if let Some(w) = self.inner.as_mut() {
            if let Err(e) = w.write_all(buf) {
                self.error.get_or_insert(e);
                self.inner = None;
            }
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// Per-cycle values of every link (end-of-cycle occupancy in words, pushes and pops in the
/// cycle), built from push and pop events that arrive in cycle order. Closing a cycle
/// yields the signals whose value changed, sorted, so the output is tick-order independent.
#[derive(Debug, Clone, Default)]
pub(crate) struct LinkCycles {
    /// Current (open cycle) occupancy, pushes, pops per link.
    pub occ: Vec<u64>,
    pushes: Vec<u64>,
    pops: Vec<u64>,
    /// Links touched in the open cycle (or whose pulse must return to 0).
    dirty: Vec<u32>,
    is_dirty: Vec<bool>,
    /// The values of the last closed cycle (occupancy, pushes, pops).
    pub shadow: Vec<[u64; 3]>,
}

impl LinkCycles {
    pub fn new(occ: Vec<u64>) -> Self {
        let n = occ.len();
        LinkCycles {
            shadow: occ.iter().map(|&o| [o, 0, 0]).collect(),
            occ,
            pushes: vec![0; n],
            pops: vec![0; n],
            dirty: Vec::new(),
            is_dirty: vec![false; n],
        }
    }

    #[inline]
    fn touch(&mut self, l: usize) {
        if !self.is_dirty[l] {
            self.is_dirty[l] = true;
            self.dirty.push(l as u32);
        }
    }

    #[inline]
    pub fn push(&mut self, l: usize, words: u32) {
        self.occ[l] += u64::from(words);
        self.pushes[l] += 1;
        self.touch(l);
    }

    #[inline]
    pub fn pop(&mut self, l: usize, words: u32) {
        self.occ[l] = self.occ[l].saturating_sub(u64::from(words));
        self.pops[l] += 1;
        self.touch(l);
    }

    /// Whether closing the next cycle could change anything (a pulse to reset).
    pub fn pending(&self) -> bool {
        !self.dirty.is_empty()
    }

    /// Closes a cycle: calls `changed(link, old, new)` for each link whose values changed,
    /// in link order, and updates `shadow`.
    pub fn close(&mut self, mut changed: impl FnMut(usize, [u64; 3], [u64; 3])) {
        if self.dirty.is_empty() {
            return;
        }
        self.dirty.sort_unstable();
        let dirty = std::mem::take(&mut self.dirty);
        for &l in &dirty {
            let l = l as usize;
            self.is_dirty[l] = false;
            let new = [self.occ[l], self.pushes[l], self.pops[l]];
            let old = self.shadow[l];
            if new != old {
                changed(l, old, new);
                self.shadow[l] = new;
            }
        }
        for &l in &dirty {
            let l = l as usize;
            if self.pushes[l] != 0 || self.pops[l] != 0 {
                self.pushes[l] = 0;
                self.pops[l] = 0;
                self.touch(l);
            }
        }
        let mut dirty = dirty;
        dirty.clear();
        if self.dirty.is_empty() {
            self.dirty = dirty;
        }
    }
}

/// Splits an engine name `p0.subdivision` into its scope (`p0`) and leaf (`subdivision`);
/// names without a dot are at the top.
pub fn split_scope(name: &str) -> (Option<&str>, &str) {
    match name.split_once('.') {
        Some((a, b)) => (Some(a), b),
        None => (None, name),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn capped_counts_past_the_cap() {
        let mut c = Capped::new(Vec::new(), 5);
        c.write_all(b"abc").unwrap();
        assert!(!c.over_cap());
        c.write_all(b"defg").unwrap();
        assert!(c.over_cap());
        assert_eq!(c.bytes(), 7);
        assert_eq!(c.finish().unwrap(), None);
    }

    #[test]
    fn link_cycles_reset_pulses() {
        let mut l = LinkCycles::new(vec![0, 0]);
        l.push(1, 2);
        l.push(0, 1);
        let mut seen = Vec::new();
        l.close(|k, _, n| seen.push((k, n)));
        assert_eq!(seen, vec![(0, [1, 1, 0]), (1, [2, 1, 0])]);
        assert!(l.pending());
        seen.clear();
        l.pop(1, 2);
        l.close(|k, _, n| seen.push((k, n)));
        assert_eq!(seen, vec![(0, [1, 0, 0]), (1, [0, 0, 1])]);
        seen.clear();
        l.close(|k, _, n| seen.push((k, n)));
        assert_eq!(seen, vec![(1, [0, 0, 0])]);
        assert!(!l.pending());
    }
}

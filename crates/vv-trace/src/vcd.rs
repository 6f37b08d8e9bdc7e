//! VCD waveforms: per unit its state each cycle (a string signal `busy`, `stalled`,
//! `starved` or `idle`), per link its end-of-cycle occupancy in words and its pushes and
//! pops in the cycle, in one scope per pipeline (`p0`, `p1`, ...; units without a pipeline
//! prefix at the top). One time unit is one clock cycle (the header states the clock).

use std::io::{self, Write};

use ::vcd::{IdCode, TimescaleUnit, VarType, Writer};
use vv_sim::{FifoId, Interest, Observer, State, Tick, Topology, UnitId};

use crate::{split_scope, Capped, LinkCycles, Window};

const UNKNOWN: u8 = u8::MAX;

/// What was written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Written {
    /// Bytes written, or that would have been written past the cap.
    pub bytes: u64,
    /// Whether the cap was exceeded (the output is incomplete and should be discarded).
    pub over_cap: bool,
    /// Cycles the run took.
    pub cycles: u64,
}

/// An observer that writes a VCD file.
pub struct VcdWriter<W: Write> {
    out: Capped<W>,
    started: bool,
    window: Window,
    clock_mhz: f64,
    title: String,
    unit_val: Vec<u8>,
    unit_shadow: Vec<u8>,
    unit_dirty: Vec<u32>,
    unit_is_dirty: Vec<bool>,
    unit_ids: Vec<IdCode>,
    link_ids: Vec<[IdCode; 3]>,
    links: LinkCycles,
    open: Option<u64>,
    dumped: bool,
    last_ts: Option<u64>,
    cycles: u64,
    error: Option<io::Error>,
}

fn bits(v: u64) -> u32 {
    (64 - v.leading_zeros()).max(1)
}

fn state_code(s: State) -> u8 {
    s as u8
}

fn state_name(code: u8) -> &'static str {
    State::ALL
        .get(code as usize)
        .map_or("unknown", |s| s.name())
}

/// A VCD reference: the link's leaf name with `->` as `_to_` and anything else that is
/// not a letter, digit or `_` dropped (`subdivision->evaluator` → `subdivision_to_evaluator`).
pub fn reference(name: &str) -> String {
    name.replace("->", "_to_")
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect::<String>()
        .trim_matches('_')
        .to_string()
}

impl<W: Write> VcdWriter<W> {
    /// A writer to `out` of the cycles in `window`, refusing (not writing) more than `cap`
    /// bytes. `title` goes into the header comment with the clock.
    pub fn new(out: W, window: Window, cap: u64, clock_mhz: f64, title: &str) -> Self {
        VcdWriter {
            out: Capped::new(out, cap),
            started: false,
            window,
            clock_mhz,
            title: title.to_string(),
            unit_val: Vec::new(),
            unit_shadow: Vec::new(),
            unit_dirty: Vec::new(),
            unit_is_dirty: Vec::new(),
            unit_ids: Vec::new(),
            link_ids: Vec::new(),
            links: LinkCycles::default(),
            open: None,
            dumped: false,
            last_ts: None,
            cycles: 0,
            error: None,
        }
    }

    /// Flushes and returns the output (None when over the cap: it was not completed) and
    /// what was written (call after the run).
    pub fn finish(self) -> Result<(Option<W>, Written), io::Error> {
        if let Some(e) = self.error {
            return Err(e);
        }
        let capped = self.out;
        let written = Written {
            bytes: capped.bytes(),
            over_cap: capped.over_cap(),
            cycles: self.cycles,
        };
        Ok((capped.finish()?, written))
    }

    fn header(&mut self, t: &Topology) -> io::Result<()> {
        let mut head = Vec::new();
        let mut w = Writer::new(&mut head);
        w.comment(&format!(
            "vvsim {}: one time unit = one clock cycle (clock {} MHz, {} ns per cycle); unit \
             state per cycle: busy, stalled (on output), starved (on input), idle; per link: \
             occupancy (words at the end of the cycle), pushes and pops (items in the cycle)",
            self.title,
            self.clock_mhz,
            1e3 / self.clock_mhz
        ))?;
        w.timescale(1, TimescaleUnit::NS)?;
        w.add_module("vvsim")?;
        // Scopes in order of first appearance; units first, then links, in each.
        let mut scopes: Vec<Option<&str>> = Vec::new();
        for n in t.units.iter().chain(t.links.iter().map(|l| &l.name)) {
            let s = split_scope(n).0;
            if !scopes.contains(&s) {
                scopes.push(s);
            }
        }
        // Top-level names first (no scope), then each pipeline.
        scopes.sort_by_key(|s| s.is_some());
        self.unit_ids = vec![IdCode::FIRST; t.units.len()];
        self.link_ids = vec![[IdCode::FIRST; 3]; t.links.len()];
        for scope in scopes {
            if let Some(s) = scope {
                w.add_module(&reference(s))?;
            }
            for (i, n) in t.units.iter().enumerate() {
                let (s, leaf) = split_scope(n);
                if s == scope {
                    self.unit_ids[i] = w.add_var(VarType::String, 1, &reference(leaf), None)?;
                }
            }
            for (i, l) in t.links.iter().enumerate() {
                let (s, leaf) = split_scope(&l.name);
                if s == scope {
                    w.add_module(&reference(leaf))?;
                    let occ_bits = bits(u64::from(l.capacity).max(l.words));
                    let port_bits = bits(u64::from(l.width));
                    self.link_ids[i] = [
                        w.add_var(VarType::Integer, occ_bits, "occupancy", None)?,
                        w.add_var(VarType::Integer, port_bits, "pushes", None)?,
                        w.add_var(VarType::Integer, port_bits, "pops", None)?,
                    ];
                    w.upscope()?;
                }
            }
            if scope.is_some() {
                w.upscope()?;
            }
        }
        w.upscope()?;
        w.enddefinitions()?;
        self.out.write_all(&head)
    }

    #[inline]
    fn advance(&mut self, n: u64) {
        match self.open {
            Some(c) if n > c => {
                self.close(c);
                if self.links.pending() && c + 1 < n {
                    self.close(c + 1);
                }
                self.open = Some(n);
            }
            Some(_) => {}
            None => self.open = Some(n),
        }
    }

    fn close(&mut self, c: u64) {
        if let Err(e) = self.try_close(c) {
            self.error.get_or_insert(e);
        }
    }

    fn try_close(&mut self, c: u64) -> io::Result<()> {
        let w = self.window;
        if !self.dumped && w.contains(c) && c > w.start {
            self.dump(w.start)?;
        }
        let write = self.dumped && w.contains(c);
        let mut stamped = false;
        let o = &mut self.out;
        self.unit_dirty.sort_unstable();
        for &u in &self.unit_dirty {
            let u = u as usize;
            self.unit_is_dirty[u] = false;
            let v = self.unit_val[u];
            if v != self.unit_shadow[u] {
                self.unit_shadow[u] = v;
                if write {
                    if !stamped {
                        writeln!(o, "#{c}")?;
                        stamped = true;
                    }
                    writeln!(o, "s{} {}", state_name(v), self.unit_ids[u])?;
                }
            }
        }
        self.unit_dirty.clear();
        let ids = &self.link_ids;
        let mut res = Ok(());
        self.links.close(|l, old, new| {
            if !write || res.is_err() {
                return;
            }
            if !stamped {
                res = writeln!(o, "#{c}");
                stamped = true;
            }
            for k in 0..3 {
                if old[k] != new[k] && res.is_ok() {
                    res = writeln!(o, "b{:b} {}", new[k], ids[l][k]);
                }
            }
        });
        res?;
        if stamped {
            self.last_ts = Some(c);
        }
        if !self.dumped && c == w.start {
            self.dump(c)?;
        }
        Ok(())
    }

    /// Every signal's current value at `t`.
    fn dump(&mut self, t: u64) -> io::Result<()> {
        self.dumped = true;
        self.last_ts = Some(t);
        let o = &mut self.out;
        writeln!(o, "#{t}")?;
        writeln!(o, "$dumpvars")?;
        for (u, id) in self.unit_ids.iter().enumerate() {
            writeln!(o, "s{} {}", state_name(self.unit_shadow[u]), id)?;
        }
        for (l, ids) in self.link_ids.iter().enumerate() {
            for k in 0..3 {
                writeln!(o, "b{:b} {}", self.links.shadow[l][k], ids[k])?;
            }
        }
        writeln!(o, "$end")
    }
}

impl<M, W: Write> Observer<M> for VcdWriter<W> {
    fn interest(&self) -> Interest {
        Interest {
            ticks: true,
            links: true,
            cycles: false,
        }
    }

    fn start(&mut self, t: &Topology) {
        if self.started {
            return; // a resumed run
        }
        self.started = true;
        let n = t.units.len();
        self.unit_val = vec![UNKNOWN; n];
        self.unit_shadow = vec![UNKNOWN; n];
        self.unit_is_dirty = vec![false; n];
        self.links = LinkCycles::new(t.links.iter().map(|l| l.words).collect());
        if let Err(e) = self.header(t) {
            self.error.get_or_insert(e);
        }
    }

    #[inline]
    fn tick(&mut self, now: u64, unit: UnitId, outcome: Tick) {
        self.advance(now);
        let u = unit.index();
        self.unit_val[u] = state_code(State::of(outcome));
        if !self.unit_is_dirty[u] {
            self.unit_is_dirty[u] = true;
            self.unit_dirty.push(u as u32);
        }
    }

    #[inline]
    fn push(&mut self, now: u64, link: FifoId, _item: &M, words: u32) {
        self.advance(now);
        self.links.push(link.index(), words);
    }

    #[inline]
    fn pop(&mut self, now: u64, link: FifoId, _item: &M, words: u32) {
        self.advance(now);
        self.links.pop(link.index(), words);
    }

    fn end(&mut self, cycles: u64) {
        self.cycles = cycles;
        if let Some(c) = self.open.take() {
            self.close(c);
            if self.links.pending() && c + 1 < cycles {
                self.close(c + 1);
            }
        }
        let w = self.window;
        let r = (|| -> io::Result<()> {
            if !self.dumped && w.start < cycles {
                self.dump(w.start)?;
            }
            let last = cycles.min(w.end);
            if self.dumped && self.last_ts.is_none_or(|t| t < last) {
                writeln!(self.out, "#{last}")?;
            }
            Ok(())
        })();
        if let Err(e) = r {
            self.error.get_or_insert(e);
        }
    }
}

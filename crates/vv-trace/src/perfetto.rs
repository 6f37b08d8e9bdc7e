//! Perfetto / Chrome trace-event JSON timelines: one process per pipeline (`p0`, ...; the
//! units without a pipeline prefix in a process `top`), one thread track per unit with a
//! slice for each run of cycles it was `busy` or `stalled` (runs of identical state merged;
//! starved and idle cycles are the gaps), one counter track per link with its end-of-cycle
//! occupancy in words. Timestamps are cycles (the viewer shows one cycle as 1 µs); the clock
//! is in `otherData`.
//!
//! Flow arrows ([`PerfettoWriter::with_flows`]): for a sample of the items a key function
//! names (in vvsim the leaves, from subdivision to accumulator), one flow `s` → `t` … → `f`
//! through the slices of the units that pushed or popped it. The sample is chosen by a hash
//! of the key (independent of tick order); a point is kept only where the unit was `busy` or
//! `stalled` in that cycle (so it binds to a slice) and inside the window. Flows are written
//! after every slice, sorted by their first point.

use std::collections::BTreeMap;
use std::io::{self, Write};

use vv_sim::observe::Run;
use vv_sim::{FifoId, Interest, Observer, State, StateTracker, Tick, Topology, UnitId};

use crate::{split_scope, Capped, LinkCycles, Window};

pub use crate::vcd::Written;

/// An observer that writes a trace-event JSON file.
pub struct PerfettoWriter<W: Write, M = ()> {
    out: Capped<W>,
    window: Window,
    clock_mhz: f64,
    title: String,
    tracker: StateTracker,
    unit_pid: Vec<u32>,
    link_pid: Vec<u32>,
    link_names: Vec<String>,
    links: LinkCycles,
    open: Option<u64>,
    dumped: bool,
    started: bool,
    cycles: u64,
    error: Option<io::Error>,
    flows: Option<Flows<M>>,
}

/// What identifies an item to follow (None: not followed).
pub type FlowKey<M> = fn(&M) -> Option<u64>;

/// The flows being collected.
struct Flows<M> {
    key: FlowKey<M>,
    /// Keep a key when `mix(key) % every == 0`.
    every: u64,
    /// Points seen in the tick being run (key, cycle): the ticking unit's.
    pending: Vec<(u64, u64)>,
    /// Per sampled key, its points (cycle, unit), at most one per unit in a row.
    points: BTreeMap<u64, Vec<(u64, u32)>>,
}

/// At most this many flows are followed (a bound on memory and file size).
pub const MAX_FLOWS: usize = 4096;

/// A 64-bit mixer (splitmix64's finaliser): spreads keys so `% every` samples evenly.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

fn json(s: &str) -> String {
    serde_json::to_string(s).unwrap_or_else(|_| "\"?\"".into())
}

impl<W: Write, M> PerfettoWriter<W, M> {
    /// A writer to `out` of the cycles in `window` (slices clipped to it), refusing (not
    /// writing) more than `cap` bytes.
    pub fn new(out: W, window: Window, cap: u64, clock_mhz: f64, title: &str) -> Self {
        PerfettoWriter {
            out: Capped::new(out, cap),
            window,
            clock_mhz,
            title: title.to_string(),
            tracker: StateTracker::default(),
            unit_pid: Vec::new(),
            link_pid: Vec::new(),
            link_names: Vec::new(),
            links: LinkCycles::default(),
            open: None,
            dumped: false,
            started: false,
            cycles: 0,
            error: None,
            flows: None,
        }
    }

    /// Also draws flow arrows for about one in `every` of the items `key` names (at most
    /// [`MAX_FLOWS`]).
    pub fn with_flows(mut self, key: FlowKey<M>, every: u64) -> Self {
        self.flows = Some(Flows {
            key,
            every: every.max(1),
            pending: Vec::new(),
            points: BTreeMap::new(),
        });
        self
    }

    #[inline]
    fn flow_point(&mut self, now: u64, item: &M) {
        if let Some(f) = self.flows.as_mut() {
            if let Some(k) = (f.key)(item) {
                if mix(k).is_multiple_of(f.every) && self.window.contains(now) {
                    f.pending.push((k, now));
                }
            }
        }
    }

    /// The ticking unit's points of this tick: kept when its cycle is in a slice.
    #[inline]
    fn flow_tick(&mut self, unit: UnitId, state: State) {
        let Some(f) = self.flows.as_mut() else {
            return;
        };
        if f.pending.is_empty() {
            return;
        }
        let keep = matches!(state, State::Busy | State::Stalled);
        for (k, now) in f.pending.drain(..) {
            if !keep {
                continue;
            }
            let full = f.points.len() >= MAX_FLOWS;
            let pts = match f.points.get_mut(&k) {
                Some(p) => p,
                None if full => continue,
                None => f.points.entry(k).or_default(),
            };
            if pts.last().map(|&(_, u)| u) != Some(unit.0) {
                pts.push((now, unit.0));
            }
        }
    }

    /// Writes the flows with two points or more, sorted by their first point.
    fn write_flows(&mut self) -> io::Result<()> {
        let Some(f) = self.flows.take() else {
            return Ok(());
        };
        let mut list: Vec<(u64, Vec<(u64, u32)>)> =
            f.points.into_iter().filter(|(_, p)| p.len() >= 2).collect();
        list.sort_by_key(|(k, p)| (p[0].0, p[0].1, *k));
        for (id, (_, pts)) in list.iter().enumerate() {
            for (j, &(ts, u)) in pts.iter().enumerate() {
                let ph = match j {
                    0 => "s",
                    j if j + 1 == pts.len() => "f",
                    _ => "t",
                };
                write!(
                    self.out,
                    ",\n{{\"ph\":\"{ph}\",\"name\":\"leaf\",\"cat\":\"flow\",\"id\":{},\
                     \"pid\":{},\"tid\":{},\"ts\":{ts},\"bp\":\"e\"}}",
                    id + 1,
                    self.unit_pid[u as usize],
                    u + 1
                )?;
            }
        }
        Ok(())
    }

    /// Flushes and returns the output (None when over the cap: it was not completed) and
    /// what was written (call after the run).
    pub fn finish(self) -> Result<(Option<W>, Written), io::Error> {
        if let Some(e) = self.error {
            return Err(e);
        }
        let written = Written {
            bytes: self.out.bytes(),
            over_cap: self.out.over_cap(),
            cycles: self.cycles,
        };
        Ok((self.out.finish()?, written))
    }

    fn note(&mut self, r: io::Result<()>) {
        if let Err(e) = r {
            self.error.get_or_insert(e);
        }
    }

    fn header(&mut self, t: &Topology) -> io::Result<()> {
        let mut scopes: Vec<Option<&str>> = vec![None];
        for n in t.units.iter().chain(t.links.iter().map(|l| &l.name)) {
            let s = split_scope(n).0;
            if !scopes.contains(&s) {
                scopes.push(s);
            }
        }
        let pid = |name: &str| -> u32 {
            let s = split_scope(name).0;
            scopes.iter().position(|x| *x == s).unwrap_or(0) as u32 + 1
        };
        self.unit_pid = t.units.iter().map(|n| pid(n)).collect();
        self.link_pid = t.links.iter().map(|l| pid(&l.name)).collect();
        self.link_names = t.links.iter().map(|l| json(&l.name)).collect();
        let o = &mut self.out;
        write!(
            o,
            "{{\"displayTimeUnit\":\"ns\",\"otherData\":{{\"generator\":\"vvsim\",\"title\":{},\
             \"time_unit\":\"cycle (1 cycle is shown as 1 us)\",\"clock_mhz\":{},\
             \"ns_per_cycle\":{}}},\n\"traceEvents\":[\n",
            json(&self.title),
            self.clock_mhz,
            1e3 / self.clock_mhz
        )?;
        let mut first = true;
        let mut sep = |o: &mut Capped<W>| -> io::Result<()> {
            if !first {
                o.write_all(b",\n")?;
            }
            first = false;
            Ok(())
        };
        for (i, s) in scopes.iter().enumerate() {
            let p = i as u32 + 1;
            sep(o)?;
            write!(
                o,
                "{{\"ph\":\"M\",\"name\":\"process_name\",\"pid\":{p},\"args\":{{\"name\":{}}}}},\n\
                 {{\"ph\":\"M\",\"name\":\"process_sort_index\",\"pid\":{p},\"args\":{{\"sort_index\":{p}}}}}",
                json(s.unwrap_or("top"))
            )?;
        }
        for (u, n) in t.units.iter().enumerate() {
            let tid = u + 1;
            sep(o)?;
            write!(
                o,
                "{{\"ph\":\"M\",\"name\":\"thread_name\",\"pid\":{},\"tid\":{tid},\"args\":{{\"name\":{}}}}},\n\
                 {{\"ph\":\"M\",\"name\":\"thread_sort_index\",\"pid\":{},\"tid\":{tid},\"args\":{{\"sort_index\":{tid}}}}}",
                self.unit_pid[u],
                json(split_scope(n).1),
                self.unit_pid[u]
            )?;
        }
        Ok(())
    }

    fn slice(&mut self, r: Run) -> io::Result<()> {
        let name = match r.state {
            State::Busy => "busy",
            State::Stalled => "stalled",
            State::Starved | State::Idle => return Ok(()),
        };
        let (s, e) = (r.start.max(self.window.start), r.end.min(self.window.end));
        if e <= s {
            return Ok(());
        }
        write!(
            self.out,
            ",\n{{\"ph\":\"X\",\"name\":\"{name}\",\"pid\":{},\"tid\":{},\"ts\":{s},\"dur\":{}}}",
            self.unit_pid[r.unit.index()],
            r.unit.index() + 1,
            e - s
        )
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

    fn counter(o: &mut Capped<W>, pid: u32, name: &str, ts: u64, v: u64) -> io::Result<()> {
        write!(
            o,
            ",\n{{\"ph\":\"C\",\"name\":{name},\"pid\":{pid},\"ts\":{ts},\"args\":{{\"words\":{v}}}}}"
        )
    }

    fn dump(&mut self, t: u64) -> io::Result<()> {
        self.dumped = true;
        for l in 0..self.link_names.len() {
            let v = self.links.shadow[l][0];
            Self::counter(&mut self.out, self.link_pid[l], &self.link_names[l], t, v)?;
        }
        Ok(())
    }

    fn close(&mut self, c: u64) {
        let w = self.window;
        let mut r = Ok(());
        if !self.dumped && w.contains(c) && c > w.start {
            r = self.dump(w.start);
        }
        let write = self.dumped && w.contains(c);
        let (o, pids, names) = (&mut self.out, &self.link_pid, &self.link_names);
        self.links.close(|l, old, new| {
            if write && old[0] != new[0] && r.is_ok() {
                r = Self::counter(o, pids[l], &names[l], c, new[0]);
            }
        });
        if r.is_ok() && !self.dumped && c == w.start {
            r = self.dump(c);
        }
        self.note(r);
    }
}

impl<M, W: Write> Observer<M> for PerfettoWriter<W, M> {
    fn interest(&self) -> Interest {
        Interest {
            ticks: true,
            links: true,
            cycles: false,
        }
    }

    fn start(&mut self, t: &Topology) {
        if self.started {
            return;
        }
        self.started = true;
        self.tracker = StateTracker::new(t.units.len());
        self.links = LinkCycles::new(t.links.iter().map(|l| l.words).collect());
        let r = self.header(t);
        self.note(r);
    }

    #[inline]
    fn tick(&mut self, now: u64, unit: UnitId, outcome: Tick) {
        self.flow_tick(unit, State::of(outcome));
        if let Some(run) = self.tracker.tick(now, unit, outcome) {
            let r = self.slice(run);
            self.note(r);
        }
    }

    #[inline]
    fn push(&mut self, now: u64, link: FifoId, item: &M, words: u32) {
        self.flow_point(now, item);
        self.advance(now);
        self.links.push(link.index(), words);
    }

    #[inline]
    fn pop(&mut self, now: u64, link: FifoId, item: &M, words: u32) {
        self.flow_point(now, item);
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
        let mut r = Ok(());
        if !self.dumped && self.window.start < cycles {
            r = self.dump(self.window.start);
        }
        for run in self.tracker.finish(cycles) {
            if r.is_ok() {
                r = self.slice(run);
            }
        }
        if r.is_ok() {
            r = self.write_flows();
        }
        if r.is_ok() {
            r = self.out.write_all(b"\n]}\n");
        }
        self.note(r);
    }
}

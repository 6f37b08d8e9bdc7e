//! Observers: read-only hooks on a run.
//!
//! An [`Observer`] is told about every accepted push, every pop, every tick outcome and,
//! if it asks, the start of every cycle the engine visits. It sees references only and
//! cannot change the model, so attaching one never changes a cycle, a statistic or an
//! output. With no observer attached ([`Engine::run`](crate::Engine::run)) the engine
//! skips every hook behind one branch per event (measured in `docs/PERFORMANCE.md`).
//!
//! **Smart ticking and gaps.** Under smart ticking a unit that made no progress sleeps and
//! is not ticked, so an observer sees one tick outcome and then nothing until the unit is
//! ticked again. Over the gap the unit's state *is* the outcome of the tick that put it to
//! sleep: that is what naive ticking would report on every skipped cycle, and how the
//! engine's own counters charge those cycles. [`StateTracker`] turns the tick stream into
//! per-cycle states that are identical in both modes; every writer of waveforms or
//! timelines should go through it.
//!
//! Events arrive in non-decreasing cycle order. Within one cycle their order is the order
//! in which units were ticked, which is mode dependent: an observer that wants results
//! independent of the mode (all of this crate's guarantees) should only use per-cycle
//! aggregates (end-of-cycle occupancy, pushes per cycle, the state of each unit).

use crate::engine::Tick;
use crate::{FifoId, UnitId};

/// Which events an observer wants; events nobody wants are not generated.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Interest {
    /// [`Observer::tick`] after every tick.
    pub ticks: bool,
    /// [`Observer::push`] and [`Observer::pop`].
    pub links: bool,
    /// [`Observer::cycle`] at the start of every cycle the engine simulates (under smart
    /// ticking, cycles in which every unit sleeps are jumped over and not reported).
    pub cycles: bool,
}

impl Interest {
    /// Every event.
    pub const ALL: Interest = Interest {
        ticks: true,
        links: true,
        cycles: true,
    };
    /// No event (the observer is skipped entirely).
    pub const NONE: Interest = Interest {
        ticks: false,
        links: false,
        cycles: false,
    };

    /// Whether any event is wanted.
    pub fn any(self) -> bool {
        self.ticks || self.links || self.cycles
    }

    /// Events wanted by either.
    pub fn union(self, o: Interest) -> Interest {
        Interest {
            ticks: self.ticks || o.ticks,
            links: self.links || o.links,
            cycles: self.cycles || o.cycles,
        }
    }
}

/// A link as an observer sees it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LinkInfo {
    /// The FIFO's name.
    pub name: String,
    /// Capacity in words.
    pub capacity: u32,
    /// Latency in cycles.
    pub latency: u32,
    /// Width in words per cycle.
    pub width: u32,
    /// The unit that pushes.
    pub writer: UnitId,
    /// The unit that pops.
    pub reader: UnitId,
    /// Words held at the start of the observed run call.
    pub words: u64,
}

/// The model being run, given to [`Observer::start`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topology {
    /// Unit names, by [`UnitId`].
    pub units: Vec<String>,
    /// Links, by [`FifoId`].
    pub links: Vec<LinkInfo>,
    /// The first cycle of this run call (0 unless the run was paused and resumed).
    pub now: u64,
}

/// A read-only hook on a run; every method has an empty default.
///
/// `M` is the engine's message type: `push` and `pop` see the item.
pub trait Observer<M> {
    /// The events this observer wants (asked once per run call).
    fn interest(&self) -> Interest {
        Interest::ALL
    }
    /// The run call starts (before its first cycle).
    fn start(&mut self, _topology: &Topology) {}
    /// Cycle `now` starts (only with [`Interest::cycles`]).
    fn cycle(&mut self, _now: u64) {}
    /// Unit `unit` was ticked in cycle `now` and reported `outcome` (the category its cycle
    /// is charged to; it stays so until its next tick).
    fn tick(&mut self, _now: u64, _unit: UnitId, _outcome: Tick) {}
    /// `item` of `words` words was accepted by `link` in cycle `now`.
    fn push(&mut self, _now: u64, _link: FifoId, _item: &M, _words: u32) {}
    /// `item` of `words` words was popped from `link` in cycle `now`.
    fn pop(&mut self, _now: u64, _link: FifoId, _item: &M, _words: u32) {}
    /// The run ended after `cycles` cycles (finished, or stopped by the watchdog). Not
    /// called when a run call merely pauses.
    fn end(&mut self, _cycles: u64) {}
}

/// Several observers as one: each gets the events it asked for, in the order given.
pub struct Fanout<'a, M> {
    members: Vec<(&'a mut dyn Observer<M>, Interest)>,
}

impl<'a, M> Fanout<'a, M> {
    /// The observers in `list`.
    pub fn new(list: impl IntoIterator<Item = &'a mut dyn Observer<M>>) -> Self {
        Fanout {
            members: list
                .into_iter()
                .map(|o| {
                    let i = o.interest();
                    (o, i)
                })
                .collect(),
        }
    }
}

impl<M> Observer<M> for Fanout<'_, M> {
    fn interest(&self) -> Interest {
        self.members
            .iter()
            .fold(Interest::NONE, |a, (_, i)| a.union(*i))
    }
    fn start(&mut self, t: &Topology) {
        for (o, i) in &mut self.members {
            *i = o.interest();
            o.start(t);
        }
    }
    fn cycle(&mut self, now: u64) {
        for (o, i) in &mut self.members {
            if i.cycles {
                o.cycle(now);
            }
        }
    }
    fn tick(&mut self, now: u64, unit: UnitId, outcome: Tick) {
        for (o, i) in &mut self.members {
            if i.ticks {
                o.tick(now, unit, outcome);
            }
        }
    }
    fn push(&mut self, now: u64, link: FifoId, item: &M, words: u32) {
        for (o, i) in &mut self.members {
            if i.links {
                o.push(now, link, item, words);
            }
        }
    }
    fn pop(&mut self, now: u64, link: FifoId, item: &M, words: u32) {
        for (o, i) in &mut self.members {
            if i.links {
                o.pop(now, link, item, words);
            }
        }
    }
    fn end(&mut self, cycles: u64) {
        for (o, _) in &mut self.members {
            o.end(cycles);
        }
    }
}

/// The four occupancy categories of a cycle (the statistics' `busy`, `stalled_output`,
/// `starved_input`, `idle`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum State {
    /// `Tick::Busy` or `Tick::Occupied`.
    Busy,
    /// `Tick::StalledOutput`.
    Stalled,
    /// `Tick::StarvedInput`.
    Starved,
    /// `Tick::Idle`.
    Idle,
}

impl State {
    /// All states, in order.
    pub const ALL: [State; 4] = [State::Busy, State::Stalled, State::Starved, State::Idle];

    /// The category a tick outcome is charged to.
    pub fn of(t: Tick) -> State {
        match t {
            Tick::Busy | Tick::Occupied => State::Busy,
            Tick::StalledOutput => State::Stalled,
            Tick::StarvedInput => State::Starved,
            Tick::Idle => State::Idle,
        }
    }

    /// Short lower-case name (`busy`, `stalled`, `starved`, `idle`).
    pub fn name(self) -> &'static str {
        match self {
            State::Busy => "busy",
            State::Stalled => "stalled",
            State::Starved => "starved",
            State::Idle => "idle",
        }
    }
}

/// One run of identical state: cycles `start .. end` of one unit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Run {
    /// The unit.
    pub unit: UnitId,
    /// Its state over the run.
    pub state: State,
    /// First cycle.
    pub start: u64,
    /// One past the last cycle.
    pub end: u64,
}

/// Turns tick outcomes into runs of identical per-cycle state, the same under smart and
/// naive ticking: after a tick the unit keeps that tick's state until its next tick.
///
/// Feed it [`StateTracker::tick`] from [`Observer::tick`] and [`StateTracker::finish`]
/// from [`Observer::end`]; each returns the run it closed, if any.
#[derive(Debug, Clone, Default)]
pub struct StateTracker {
    /// Per unit: the open run's state and first cycle.
    open: Vec<Option<(State, u64)>>,
}

impl StateTracker {
    /// A tracker for `units` units.
    pub fn new(units: usize) -> Self {
        StateTracker {
            open: vec![None; units],
        }
    }

    /// The state unit `u` has had since its last tick (None before its first).
    pub fn state(&self, u: UnitId) -> Option<State> {
        self.open.get(u.index()).copied().flatten().map(|(s, _)| s)
    }

    /// Unit `u` reported `outcome` in cycle `now`: closes its run if the state changes.
    #[inline]
    pub fn tick(&mut self, now: u64, u: UnitId, outcome: Tick) -> Option<Run> {
        let i = u.index();
        if i >= self.open.len() {
            self.open.resize(i + 1, None);
        }
        let s = State::of(outcome);
        match self.open[i] {
            Some((cur, _)) if cur == s => None,
            Some((cur, start)) => {
                self.open[i] = Some((s, now));
                Some(Run {
                    unit: u,
                    state: cur,
                    start,
                    end: now,
                })
            }
            None => {
                self.open[i] = Some((s, now));
                None
            }
        }
    }

    /// The run ended after `cycles` cycles: the open runs, by unit.
    pub fn finish(&mut self, cycles: u64) -> Vec<Run> {
        self.open
            .iter_mut()
            .enumerate()
            .filter_map(|(i, o)| {
                let (state, start) = o.take()?;
                Some(Run {
                    unit: UnitId(i as u32),
                    state,
                    start,
                    end: cycles.max(start),
                })
            })
            .collect()
    }
}

/// Parses a cycle window `START..END` (END exclusive; either side may be empty: `..END`,
/// `START..`).
pub fn parse_window(s: &str) -> Result<(u64, u64), String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("`{s}`: expected START..END (cycles, END exclusive)"))?;
    let num = |t: &str, default: u64| -> Result<u64, String> {
        let t = t.trim().replace('_', "");
        if t.is_empty() {
            return Ok(default);
        }
        t.parse::<u64>()
            .map_err(|e| format!("`{s}`: `{t}` is not a cycle number ({e})"))
    };
    let (start, end) = (num(a, 0)?, num(b, u64::MAX)?);
    if end <= start {
        return Err(format!(
            "`{s}`: the window is empty (END must exceed START)"
        ));
    }
    Ok((start, end))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracker_merges_identical_states_and_closes_at_the_end() {
        let mut t = StateTracker::new(1);
        let u = UnitId(0);
        assert_eq!(t.tick(0, u, Tick::Busy), None);
        assert_eq!(t.tick(1, u, Tick::Occupied), None, "Occupied is busy");
        let r = t.tick(5, u, Tick::StarvedInput).unwrap();
        assert_eq!((r.state, r.start, r.end), (State::Busy, 0, 5));
        assert_eq!(t.state(u), Some(State::Starved));
        let end = t.finish(9);
        assert_eq!(end.len(), 1);
        assert_eq!(
            (end[0].state, end[0].start, end[0].end),
            (State::Starved, 5, 9)
        );
    }

    #[test]
    fn windows() {
        assert_eq!(parse_window("10..20"), Ok((10, 20)));
        assert_eq!(parse_window("..1_000"), Ok((0, 1000)));
        assert_eq!(parse_window("5.."), Ok((5, u64::MAX)));
        assert!(parse_window("20..10").is_err());
        assert!(parse_window("20").is_err());
        assert!(parse_window("a..b").is_err());
    }
}

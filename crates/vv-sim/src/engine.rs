//! The clock, the scheduler and the per-tick context.
//!
//! Smart ticking is only worth having if it is *exactly* as good as ticking
//! everything, so the engine never trusts itself to guess: a unit is skipped
//! only while nothing it can observe changes (no new visible input, no new
//! output room, no requested time reached), and under the unit contract (see
//! [`Unit`]) such a tick would have been a no-op. Everything that could make
//! results depend on tick order (visibility of pushes, visibility of freed
//! room, end-of-cycle statistics) is defined at cycle granularity.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use serde::{Deserialize, Serialize};

use crate::error::{ConfigError, DeadlockReport, FifoReport, PortOp, SimError, UnitReport};
use crate::fifo::{Fifo, FifoSpec, PushRefused, RefuseReason, NO_UNIT};
use crate::observe::{Interest, LinkInfo, Observer, Topology};
use crate::stats::{EngineStats, FifoStats, Sample, UnitCounters, UnitStats};
use crate::{FifoId, UnitId};

const NEVER: u64 = u64::MAX;

/// What a unit did in one tick, and so which category its cycle counts in.
/// Anything but `Busy` promises that the tick changed no state (the engine also
/// counts any push or pop as progress for scheduling, but charges the cycle to the
/// category the unit reported: a handshake alone does not make a unit busy).
///
/// The categories are occupancy, not handshakes: a unit whose datapath holds work
/// (an operation issued this cycle or still in flight) is busy, whether or not it
/// moved an item this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Tick {
    /// Made progress (popped, pushed, or changed internal state); counted busy.
    Busy,
    /// Changed nothing this tick, but the datapath holds work in flight (a multi-cycle
    /// operation, a latency, an outstanding memory request); counted busy. The unit
    /// must ask for a wake-up when that work completes.
    Occupied,
    /// Has a finished item to send but an output FIFO refused it, and nothing in flight.
    StalledOutput,
    /// Nothing to do and nothing in flight: waits for an input item.
    StarvedInput,
    /// Done for the frame (or waits on a requested wake-up with nothing in flight).
    Idle,
}

impl Tick {
    /// Short label used in reports.
    pub fn label(self) -> &'static str {
        match self {
            Tick::Busy => "busy",
            Tick::Occupied => "busy (work in flight)",
            Tick::StalledOutput => "stalled on output",
            Tick::StarvedInput => "starved on input",
            Tick::Idle => "idle",
        }
    }
}

/// How units are scheduled. Both give identical cycle counts, outputs and
/// statistics except `ticks`/`asleep`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum TickMode {
    /// Skip units that made no progress until something they observe changes.
    #[default]
    Smart,
    /// Tick every unit every cycle (the reference).
    Naive,
}

/// Engine options.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct EngineConfig {
    /// Scheduling mode.
    pub mode: TickMode,
    /// Consecutive progress-free cycles (with work remaining) after which the
    /// run stops with [`SimError::Deadlock`]. Must exceed the longest
    /// legitimate wait (memory latency, ...).
    pub watchdog_cycles: u64,
    /// Take a [`Sample`] every this many cycles.
    pub sample_every: Option<u64>,
}

impl Default for EngineConfig {
    fn default() -> Self {
        EngineConfig {
            mode: TickMode::Smart,
            watchdog_cycles: 10_000,
            sample_every: None,
        }
    }
}

impl EngineConfig {
    /// Default configuration in the given mode.
    pub fn with_mode(mode: TickMode) -> Self {
        EngineConfig {
            mode,
            ..Self::default()
        }
    }
}

/// A hardware unit.
///
/// Contract (what makes smart ticking exact): when `tick` returns anything
/// but [`Tick::Busy`] it must not have changed the unit's state, and what it
/// does must depend only on its state and on what its FIFOs show (visible
/// input items, output room) — if it would behave differently at a later
/// cycle merely because time passed, it must ask to be woken by then with
/// [`Ctx::wake_at`] in that same tick. The engine counts a tick that pushed
/// or popped as progress whatever it returns; returning `Busy` without
/// changing anything is allowed (it only costs ticks).
pub trait Unit<M> {
    /// One clock of work.
    fn tick(&mut self, ctx: &mut Ctx<'_, M>) -> Tick;
    /// Whether the unit holds pending work (items, outstanding requests).
    /// The run ends when no unit has work, no FIFO holds an item and no wake
    /// request is pending. Asked at the start and after every tick that made
    /// progress (a tick without progress changed no state, so not its answer).
    fn has_work(&self) -> bool;
    /// Free-form state for deadlock reports.
    fn describe(&self) -> String {
        String::new()
    }
}

impl<M, U: Unit<M> + ?Sized> Unit<M> for Box<U> {
    fn tick(&mut self, ctx: &mut Ctx<'_, M>) -> Tick {
        (**self).tick(ctx)
    }
    fn has_work(&self) -> bool {
        (**self).has_work()
    }
    fn describe(&self) -> String {
        (**self).describe()
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
struct Event {
    cycle: u64,
    unit: u32,
}

impl Ord for Event {
    fn cmp(&self, other: &Self) -> Ordering {
        // BinaryHeap is a max-heap; earliest cycle first.
        other
            .cycle
            .cmp(&self.cycle)
            .then(other.unit.cmp(&self.unit))
    }
}

impl PartialOrd for Event {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// When each unit is next ticked (smart mode).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct Sched {
    /// Next cycle the unit will be ticked; NEVER while asleep without event.
    scheduled: Vec<u64>,
    heap: BinaryHeap<Event>,
    /// Units to tick at `now + 1`.
    next: Vec<u32>,
}

impl Sched {
    /// Makes sure `u` is ticked no later than `cycle` (> now).
    #[inline(always)]
    fn wake(&mut self, now: u64, u: u32, cycle: u64) {
        let s = &mut self.scheduled[u as usize];
        if cycle < *s {
            *s = cycle;
            if cycle == now + 1 {
                self.next.push(u);
            } else {
                self.heap.push(Event { cycle, unit: u });
            }
        }
    }
}

/// What a unit sees during its tick.
pub struct Ctx<'a, M> {
    now: u64,
    unit: u32,
    fifos: &'a mut [Fifo<M>],
    sched: &'a mut Sched,
    fifo_items: &'a mut u64,
    wake: u64,
    pops: u32,
    pushes: u32,
    /// A push of this tick was refused (the engine then charges the refusal to the cycles
    /// the unit sleeps after it).
    refused: bool,
    misuse: Option<(u32, PortOp)>,
    /// The observer of pushes and pops, if one asked for them.
    obs: Option<&'a mut dyn Observer<M>>,
}

impl<M> Ctx<'_, M> {
    /// Current cycle.
    #[inline]
    pub fn now(&self) -> u64 {
        self.now
    }

    /// Id of the unit being ticked.
    #[inline]
    pub fn unit(&self) -> UnitId {
        UnitId(self.unit)
    }

    /// The FIFO `f` if this unit holds its port `op`; records the first misuse otherwise.
    /// One bounds check serves the test and the access.
    #[inline(always)]
    fn port(&mut self, f: FifoId, op: PortOp) -> Option<&mut Fifo<M>> {
        let unit = self.unit;
        if let Some(q) = self.fifos.get_mut(f.index()) {
            let holder = match op {
                PortOp::Push => q.writer,
                PortOp::Pop => q.reader,
            };
            if holder == unit {
                return Some(q);
            }
        }
        if self.misuse.is_none() {
            self.misuse = Some((f.0, op));
        }
        None
    }

    /// Items of input `f` that may be popped this cycle.
    #[inline]
    pub fn available(&mut self, f: FifoId) -> usize {
        let now = self.now;
        self.port(f, PortOp::Pop).map_or(0, |q| q.visible(now))
    }

    /// Oldest visible item of input `f`.
    #[inline]
    pub fn peek(&mut self, f: FifoId) -> Option<&M> {
        let now = self.now;
        self.port(f, PortOp::Pop)?.peek(now)
    }

    /// Removes the oldest visible item of input `f`. The room it frees is
    /// seen by the writer from the next cycle on.
    #[inline]
    pub fn pop(&mut self, f: FifoId) -> Option<M> {
        // One test when no observer is attached; the observed path is out of line.
        if self.obs.is_some() {
            return self.pop_observed(f);
        }
        self.pop_plain(f)
    }

    #[inline(always)]
    fn pop_plain(&mut self, f: FifoId) -> Option<M> {
        let now = self.now;
        let q = self.port(f, PortOp::Pop)?;
        let item = q.pop(now)?;
        let writer = q.writer;
        *self.fifo_items -= 1;
        self.pops += 1;
        // (In naive mode every unit stays scheduled at cycle 0, so this wakes nobody.)
        self.sched.wake(now, writer, now + 1);
        Some(item)
    }

    #[inline(never)]
    fn pop_observed(&mut self, f: FifoId) -> Option<M> {
        let words = self
            .fifos
            .get(f.index())
            .and_then(|q| q.q.front())
            .map_or(0, |s| s.words);
        let item = self.pop_plain(f)?;
        if let Some(o) = self.obs.as_deref_mut() {
            o.pop(self.now, f, &item, words);
        }
        Some(item)
    }

    /// Words output `f` would accept now (capacity and the write port's slots left
    /// this cycle).
    #[inline]
    pub fn room(&mut self, f: FifoId) -> usize {
        let now = self.now;
        self.port(f, PortOp::Push).map_or(0, |q| q.room(now))
    }

    /// Whether output `f` would accept an item of `words` words now.
    #[inline]
    pub fn fits(&mut self, f: FifoId, words: u32) -> bool {
        let now = self.now;
        self.port(f, PortOp::Push)
            .is_some_and(|q| q.fits(now, words))
    }

    /// Sends a one-word `item` on output `f` ([`Ctx::push_words`]).
    #[inline]
    pub fn push(&mut self, f: FifoId, item: M) -> Result<(), PushRefused<M>> {
        self.push_words(f, item, 1)
    }

    /// Sends `item`, `words` words long, on output `f`; it is visible to the reader
    /// `latency` cycles after its last word went over the link. A refusal hands the
    /// item back.
    #[inline]
    pub fn push_words(&mut self, f: FifoId, item: M, words: u32) -> Result<(), PushRefused<M>> {
        // One test when no observer is attached; the observed path is out of line.
        if self.obs.is_some() {
            return self.push_observed(f, item, words);
        }
        self.push_plain(f, item, words)
    }

    #[inline(always)]
    fn push_plain(&mut self, f: FifoId, item: M, words: u32) -> Result<(), PushRefused<M>> {
        let now = self.now;
        let Some(q) = self.port(f, PortOp::Push) else {
            return Err(PushRefused {
                item,
                reason: RefuseReason::NotWriter,
            });
        };
        let ready = match q.push(now, item, words) {
            Ok(r) => r,
            Err(r) => {
                self.refused = true;
                return Err(r);
            }
        };
        let reader = q.reader;
        *self.fifo_items += 1;
        self.pushes += 1;
        self.sched.wake(now, reader, ready);
        Ok(())
    }

    /// [`Ctx::push_words`] of the item `take` hands over, called only once the item is
    /// accepted: a refused push is counted as such but leaves the item where it is (no
    /// move out and back). The refusal's reason is returned.
    #[inline]
    pub fn push_words_with(
        &mut self,
        f: FifoId,
        words: u32,
        take: impl FnOnce() -> M,
    ) -> Result<(), RefuseReason> {
        let now = self.now;
        let Some(q) = self.port(f, PortOp::Push) else {
            return Err(RefuseReason::NotWriter);
        };
        // The test `Fifo::push` makes first, and its count of a refusal.
        if let Some(reason) = q.refusal(now, words.max(1)) {
            q.refuse(now);
            self.refused = true;
            return Err(reason);
        }
        // Accepted: only now is the item taken (an observer sees the push as any other).
        if self.obs.is_some() {
            return self.push_observed(f, take(), words).map_err(|r| r.reason);
        }
        let q = &mut self.fifos[f.index()];
        let Ok(ready) = q.push(now, take(), words) else {
            unreachable!("a push that fits is accepted");
        };
        let reader = q.reader;
        *self.fifo_items += 1;
        self.pushes += 1;
        self.sched.wake(now, reader, ready);
        Ok(())
    }

    #[inline(never)]
    fn push_observed(&mut self, f: FifoId, item: M, words: u32) -> Result<(), PushRefused<M>> {
        self.push_plain(f, item, words)?;
        if let Some(o) = self.obs.as_deref_mut() {
            if let Some(s) = self.fifos[f.index()].q.back() {
                o.push(self.now, f, &s.item, s.words);
            }
        }
        Ok(())
    }

    /// Asks to be ticked again at `cycle` (clamped to the next cycle). Only
    /// matters if this tick makes no progress: a busy unit is ticked next
    /// cycle anyway and must ask again when it goes idle.
    #[inline]
    pub fn wake_at(&mut self, cycle: u64) {
        let c = cycle.max(self.now + 1);
        self.wake = self.wake.min(c);
    }

    /// [`Ctx::wake_at`] `now + delay`.
    #[inline]
    pub fn wake_in(&mut self, delay: u64) {
        self.wake_at(self.now.saturating_add(delay));
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct UnitState {
    name: String,
    inputs: Vec<u32>,
    outputs: Vec<u32>,
    last_tick: u64,
    last_outcome: Tick,
    /// A push of its last tick was refused (only then can an output's refusals of that
    /// cycle repeat over the cycles it sleeps).
    #[serde(default)]
    refused_last: bool,
    /// Cycles `< accounted` are in `counters`.
    accounted: u64,
    has_work: bool,
    pending_wake: u64,
    counters: UnitCounters,
    ticks: u64,
    asleep: u64,
    listed: u64,
    items_in: u64,
    items_out: u64,
}

/// Whether a run ended or paused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum RunStatus {
    /// All work done; `cycles` cycles were simulated.
    Finished {
        /// Cycle count of the run.
        cycles: u64,
    },
    /// Stopped at the requested limit before ticking `cycle`.
    Paused {
        /// Next cycle to simulate.
        cycle: u64,
    },
}

/// The simulator: units of type `U` exchanging messages of type `M`.
///
/// `U` is typically an enum of the model's units (serialisable, so the whole
/// engine is a checkpoint) or `Box<dyn Unit<M>>`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(bound(
    serialize = "M: Serialize, U: Serialize",
    deserialize = "M: Deserialize<'de>, U: Deserialize<'de>"
))]
pub struct Engine<M, U> {
    config: EngineConfig,
    now: u64,
    units: Vec<U>,
    state: Vec<UnitState>,
    fifos: Vec<Fifo<M>>,
    sched: Sched,
    current: Vec<u32>,
    started: bool,
    last_progress_end: u64,
    units_with_work: u64,
    pending_wakes: u64,
    fifo_items: u64,
    unit_ticks: u64,
    samples: Vec<Sample>,
    next_sample: u64,
    end: Option<u64>,
    deadlock: Option<Box<DeadlockReport>>,
    /// A unit broke the port rules; the cycle was abandoned half-way, so
    /// the engine refuses to continue. Not part of checkpoints.
    #[serde(skip)]
    misuse: Option<SimError>,
}

impl<M, U: Unit<M>> Engine<M, U> {
    /// An empty engine.
    pub fn new(config: EngineConfig) -> Self {
        Engine {
            next_sample: config.sample_every.unwrap_or(0),
            config,
            now: 0,
            units: Vec::new(),
            state: Vec::new(),
            fifos: Vec::new(),
            sched: Sched::default(),
            current: Vec::new(),
            started: false,
            last_progress_end: 0,
            units_with_work: 0,
            pending_wakes: 0,
            fifo_items: 0,
            unit_ticks: 0,
            samples: Vec::new(),
            end: None,
            deadlock: None,
            misuse: None,
        }
    }

    /// Configuration.
    pub fn config(&self) -> &EngineConfig {
        &self.config
    }

    fn not_started(&self) -> Result<(), ConfigError> {
        if self.started {
            Err(ConfigError::InvalidConfig(
                "the model cannot change after the run started".into(),
            ))
        } else {
            Ok(())
        }
    }

    /// Adds a link. Invalid parameters are an error.
    pub fn add_fifo(&mut self, spec: FifoSpec) -> Result<FifoId, ConfigError> {
        self.not_started()?;
        spec.validate()?;
        self.fifos.push(Fifo::new(spec));
        Ok(FifoId(self.fifos.len() as u32 - 1))
    }

    /// Adds a unit that reads `inputs` and writes `outputs`. Each FIFO has
    /// exactly one writer and one reader.
    pub fn add_unit(
        &mut self,
        name: impl Into<String>,
        unit: U,
        inputs: &[FifoId],
        outputs: &[FifoId],
    ) -> Result<UnitId, ConfigError> {
        self.not_started()?;
        let name = name.into();
        let id = self.units.len() as u32;
        for (list, role) in [(inputs, "reader"), (outputs, "writer")] {
            for (i, f) in list.iter().enumerate() {
                let Some(q) = self.fifos.get(f.index()) else {
                    return Err(ConfigError::UnknownFifo {
                        unit: name,
                        fifo: f.0,
                    });
                };
                let holder = if role == "reader" { q.reader } else { q.writer };
                let dup = list[..i].contains(f);
                if holder != NO_UNIT || dup {
                    let existing = if dup {
                        name.clone()
                    } else {
                        self.state[holder as usize].name.clone()
                    };
                    return Err(ConfigError::PortTaken {
                        fifo: q.spec.name.clone(),
                        role,
                        existing,
                        unit: name,
                    });
                }
            }
        }
        for f in inputs {
            self.fifos[f.index()].reader = id;
        }
        for f in outputs {
            self.fifos[f.index()].writer = id;
        }
        self.units.push(unit);
        self.state.push(UnitState {
            name,
            inputs: inputs.iter().map(|f| f.0).collect(),
            outputs: outputs.iter().map(|f| f.0).collect(),
            last_tick: NEVER,
            last_outcome: Tick::Idle,
            refused_last: false,
            accounted: 0,
            has_work: false,
            pending_wake: NEVER,
            counters: UnitCounters::default(),
            ticks: 0,
            asleep: 0,
            listed: NEVER,
            items_in: 0,
            items_out: 0,
        });
        Ok(UnitId(id))
    }

    /// The unit with this id.
    pub fn unit(&self, id: UnitId) -> Option<&U> {
        self.units.get(id.index())
    }

    /// The unit with this id, mutably (e.g. to read out results).
    pub fn unit_mut(&mut self, id: UnitId) -> Option<&mut U> {
        self.units.get_mut(id.index())
    }

    /// Id of the first unit with this name.
    pub fn unit_id(&self, name: &str) -> Option<UnitId> {
        self.state
            .iter()
            .position(|s| s.name == name)
            .map(|i| UnitId(i as u32))
    }

    /// Id of the first FIFO with this name.
    pub fn fifo_id(&self, name: &str) -> Option<FifoId> {
        self.fifos
            .iter()
            .position(|q| q.spec.name == name)
            .map(|i| FifoId(i as u32))
    }

    /// Items currently in a FIFO (in flight plus waiting).
    pub fn fifo_len(&self, id: FifoId) -> Option<usize> {
        self.fifos.get(id.index()).map(|q| q.q.len())
    }

    /// Next cycle to simulate (or the cycle count once ended).
    pub fn now(&self) -> u64 {
        self.end.unwrap_or(self.now)
    }

    /// Samples taken so far.
    pub fn samples(&self) -> &[Sample] {
        &self.samples
    }

    fn start(&mut self) -> Result<(), ConfigError> {
        if self.config.sample_every == Some(0) {
            return Err(ConfigError::InvalidConfig(
                "sample_every must be >= 1".into(),
            ));
        }
        if self.config.watchdog_cycles == 0 {
            return Err(ConfigError::InvalidConfig(
                "watchdog_cycles must be >= 1".into(),
            ));
        }
        for q in &self.fifos {
            for (who, role) in [(q.writer, "writer"), (q.reader, "reader")] {
                if who == NO_UNIT {
                    return Err(ConfigError::Unconnected {
                        fifo: q.spec.name.clone(),
                        role,
                    });
                }
            }
        }
        let n = self.units.len();
        self.units_with_work = 0;
        for (u, s) in self.units.iter().zip(self.state.iter_mut()) {
            s.has_work = u.has_work();
            self.units_with_work += u64::from(s.has_work);
        }
        self.sched.scheduled = vec![0; n];
        self.sched.next = (0..n as u32).collect();
        // The lists of units to tick swap places every cycle and may list a unit more than
        // once (stale entries are skipped); the heap keeps a unit's earlier wake-ups until
        // their cycle passes. Reserved here so the run loop does not grow them.
        self.sched.next.reserve(3 * n);
        self.sched.heap.reserve(4 * n);
        self.current = Vec::with_capacity(4 * n);
        self.started = true;
        Ok(())
    }

    fn work_remains(&self) -> bool {
        self.units_with_work > 0 || self.fifo_items > 0 || self.pending_wakes > 0
    }

    /// Runs to the end. Returns the cycle count.
    pub fn run(&mut self) -> Result<u64, SimError> {
        match self.run_until(NEVER)? {
            RunStatus::Finished { cycles } => Ok(cycles),
            RunStatus::Paused { cycle } => Ok(cycle),
        }
    }

    /// Runs until the end or until cycle `limit` is reached (not ticked).
    /// A paused engine can be serialised and resumed.
    pub fn run_until(&mut self, limit: u64) -> Result<RunStatus, SimError> {
        self.run_inner(limit, Hooks::none())
    }

    /// [`Engine::run`] with an observer (read-only: cycles, statistics and outputs are
    /// those of an unobserved run). Its [`Observer::end`] is called when the run ends.
    pub fn run_observed(&mut self, obs: &mut dyn Observer<M>) -> Result<u64, SimError> {
        match self.run_until_observed(NEVER, obs)? {
            RunStatus::Finished { cycles } => Ok(cycles),
            RunStatus::Paused { cycle } => Ok(cycle),
        }
    }

    /// [`Engine::run_until`] with an observer.
    pub fn run_until_observed(
        &mut self,
        limit: u64,
        obs: &mut dyn Observer<M>,
    ) -> Result<RunStatus, SimError> {
        let interest = obs.interest();
        if !interest.any() {
            return self.run_inner(limit, Hooks::none());
        }
        if self.deadlock.is_none() && self.misuse.is_none() && self.end.is_none() {
            obs.start(&self.topology());
        }
        self.run_inner(
            limit,
            Hooks {
                obs: Some(obs),
                interest,
            },
        )
    }

    /// Names and links of the model, as given to [`Observer::start`].
    pub fn topology(&self) -> Topology {
        Topology {
            units: self.state.iter().map(|s| s.name.clone()).collect(),
            links: self
                .fifos
                .iter()
                .map(|q| LinkInfo {
                    name: q.spec.name.clone(),
                    capacity: q.spec.capacity,
                    latency: q.spec.latency,
                    width: q.spec.width,
                    writer: UnitId(q.writer),
                    reader: UnitId(q.reader),
                    words: q.words,
                })
                .collect(),
            now: self.now,
        }
    }

    fn run_inner(&mut self, limit: u64, mut hooks: Hooks<'_, M>) -> Result<RunStatus, SimError> {
        let ended_before = self.end.is_some();
        // Monomorphised twice: without an observer no hook is even tested per tick.
        let r = if hooks.obs.is_some() {
            self.run_loop::<true>(limit, &mut hooks)
        } else {
            self.run_loop::<false>(limit, &mut hooks)
        };
        if let (Some(o), Some(end)) = (hooks.obs, self.end) {
            if !ended_before {
                o.end(end);
            }
        }
        r
    }

    fn run_loop<const OBSERVED: bool>(
        &mut self,
        limit: u64,
        hooks: &mut Hooks<'_, M>,
    ) -> Result<RunStatus, SimError> {
        if let Some(r) = &self.deadlock {
            return Err(SimError::Deadlock(r.clone()));
        }
        if let Some(e) = &self.misuse {
            return Err(e.clone());
        }
        if let Some(cycles) = self.end {
            return Ok(RunStatus::Finished { cycles });
        }
        if !self.started {
            self.start()?;
        }
        let smart = self.config.mode == TickMode::Smart;
        let watchdog = self.config.watchdog_cycles;
        loop {
            let now = self.now;
            self.take_samples(now);
            if now >= limit {
                return Ok(RunStatus::Paused { cycle: now });
            }
            if OBSERVED && hooks.interest.cycles {
                if let Some(o) = hooks.obs.as_deref_mut() {
                    o.cycle(now);
                }
            }
            let ticked = if smart {
                self.tick_smart::<OBSERVED>(now, hooks)
            } else {
                self.tick_naive::<OBSERVED>(now, hooks)
            };
            let progress = match ticked {
                Ok(p) => p,
                Err(e) => {
                    self.misuse = Some(e.clone());
                    return Err(e);
                }
            };
            if !self.work_remains() {
                return Ok(self.finish(now + 1));
            }
            if progress {
                self.last_progress_end = now + 1;
            } else if now + 1 - self.last_progress_end >= watchdog {
                return Err(self.fire(now));
            }
            if !smart {
                self.now = now + 1;
                continue;
            }
            let next = self.next_event(now);
            let fire_at = self.last_progress_end.saturating_add(watchdog - 1);
            if next > fire_at {
                // Nothing changes before the watchdog would fire.
                if fire_at >= limit {
                    self.now = limit;
                    continue;
                }
                self.take_samples(fire_at);
                return Err(self.fire(fire_at));
            }
            self.now = next.min(limit);
        }
    }

    fn next_event(&mut self, now: u64) -> u64 {
        if !self.sched.next.is_empty() {
            return now + 1;
        }
        while let Some(ev) = self.sched.heap.peek() {
            if self.sched.scheduled[ev.unit as usize] == ev.cycle {
                return ev.cycle;
            }
            self.sched.heap.pop();
        }
        NEVER
    }

    fn finish(&mut self, cycles: u64) -> RunStatus {
        self.end = Some(cycles);
        self.take_samples(cycles);
        RunStatus::Finished { cycles }
    }

    fn fire(&mut self, cycle: u64) -> SimError {
        let end = cycle + 1;
        self.end = Some(end);
        self.take_samples(end);
        let units = self
            .units
            .iter()
            .zip(&self.state)
            .map(|(u, s)| UnitReport {
                name: s.name.clone(),
                state: s.last_outcome,
                has_work: s.has_work,
                detail: u.describe(),
            })
            .collect();
        let report = |q: &Fifo<M>| FifoReport {
            name: q.spec.name.clone(),
            occupancy: q.words as u32,
            capacity: q.spec.capacity,
        };
        let full_fifos = self
            .fifos
            .iter()
            .filter(|q| q.words >= u64::from(q.spec.capacity))
            .map(report)
            .collect();
        let empty_fifos = self
            .fifos
            .iter()
            .filter(|q| q.q.is_empty())
            .map(report)
            .collect();
        let r = Box::new(DeadlockReport {
            cycle,
            stalled_since: self.last_progress_end,
            units,
            full_fifos,
            empty_fifos,
        });
        self.deadlock = Some(r.clone());
        SimError::Deadlock(r)
    }

    fn tick_naive<const OBSERVED: bool>(
        &mut self,
        now: u64,
        hooks: &mut Hooks<'_, M>,
    ) -> Result<bool, SimError> {
        let mut progress = false;
        for u in 0..self.units.len() as u32 {
            match self.tick_unit::<OBSERVED>(u, now, false, hooks) {
                Some(p) => progress |= p,
                None => return Err(self.take_misuse()),
            }
        }
        Ok(progress)
    }

    /// The port misuse [`Engine::tick_unit`] recorded (it returned `None`).
    #[cold]
    fn take_misuse(&mut self) -> SimError {
        self.misuse
            .take()
            .expect("tick_unit returns None only after recording a misuse")
    }

    fn tick_smart<const OBSERVED: bool>(
        &mut self,
        now: u64,
        hooks: &mut Hooks<'_, M>,
    ) -> Result<bool, SimError> {
        // The list filled last cycle for this one changes places with the list this cycle's
        // ticks fill for the next (two swapped vectors, neither reallocated).
        std::mem::swap(&mut self.current, &mut self.sched.next);
        self.sched.next.clear();
        // `current` now holds the units scheduled for now + those from the
        // heap; filter duplicates and stale entries.
        while let Some(ev) = self.sched.heap.peek() {
            if ev.cycle > now {
                break;
            }
            let ev = *ev;
            self.sched.heap.pop();
            if ev.cycle == now {
                self.current.push(ev.unit);
            }
        }
        let mut progress = false;
        let mut ok = true;
        // By index: the ticks push onto `sched.next`, never onto `current`.
        let mut k = 0;
        while let Some(&u) = self.current.get(k) {
            k += 1;
            let s = &mut self.state[u as usize];
            if self.sched.scheduled[u as usize] != now || s.listed == now {
                continue;
            }
            s.listed = now;
            match self.tick_unit::<OBSERVED>(u, now, true, hooks) {
                Some(p) => progress |= p,
                None => {
                    ok = false;
                    break;
                }
            }
        }
        if ok {
            Ok(progress)
        } else {
            Err(self.take_misuse())
        }
    }

    /// Ticks unit `u`: whether it made progress, or `None` when it broke the port rules
    /// (the error is then in `self.misuse`, for the caller to take).
    #[inline(always)]
    fn tick_unit<const OBSERVED: bool>(
        &mut self,
        u: u32,
        now: u64,
        smart: bool,
        hooks: &mut Hooks<'_, M>,
    ) -> Option<bool> {
        let i = u as usize;
        // One bounds check each for the unit and its state, held across the tick (the
        // context borrows the FIFOs and the scheduler, disjoint fields).
        let s = &mut self.state[i];
        let unit = &mut self.units[i];
        // Charge the cycles it slept to the outcome that put it to sleep.
        let gap = now - s.accounted;
        if gap > 0 {
            add(&mut s.counters, s.last_outcome, gap);
            s.asleep += gap;
            if s.refused_last {
                for &f in &s.outputs {
                    let q = &mut self.fifos[f as usize];
                    if q.refused_cycle == s.last_tick {
                        q.refused += gap * u64::from(q.refused_in_cycle);
                    }
                }
            }
        }
        let mut ctx = Ctx {
            now,
            unit: u,
            fifos: &mut self.fifos,
            sched: &mut self.sched,
            fifo_items: &mut self.fifo_items,
            wake: NEVER,
            pops: 0,
            pushes: 0,
            refused: false,
            misuse: None,
            obs: if OBSERVED && hooks.interest.links {
                hooks.obs.as_deref_mut().map(|o| o as &mut dyn Observer<M>)
            } else {
                None
            },
        };
        let outcome = unit.tick(&mut ctx);
        let (pops, pushes, wake, misuse) = (ctx.pops, ctx.pushes, ctx.wake, ctx.misuse);
        let refused = ctx.refused;
        if OBSERVED && hooks.interest.ticks {
            if let Some(o) = hooks.obs.as_deref_mut() {
                o.tick(now, UnitId(u), outcome);
            }
        }
        if let Some((f, op)) = misuse {
            self.misuse = Some(misuse_error(now, &s.name, &self.fifos, f, op));
            return None;
        }
        let progress = outcome == Tick::Busy || (pops | pushes) != 0;
        s.items_in += u64::from(pops);
        s.items_out += u64::from(pushes);
        add(&mut s.counters, outcome, 1);
        s.accounted = now + 1;
        s.last_tick = now;
        s.last_outcome = outcome;
        s.refused_last = refused;
        s.ticks += 1;
        self.unit_ticks += 1;
        // A tick without progress changed no state (the unit contract), so whether the
        // unit has work cannot have changed either: asked only after progress.
        if progress {
            let hw = unit.has_work();
            if hw != s.has_work {
                s.has_work = hw;
                if hw {
                    self.units_with_work += 1;
                } else {
                    self.units_with_work -= 1;
                }
            }
        }
        let pw = if progress { NEVER } else { wake };
        if (pw != NEVER) != (s.pending_wake != NEVER) {
            if pw != NEVER {
                self.pending_wakes += 1;
            } else {
                self.pending_wakes -= 1;
            }
        }
        s.pending_wake = pw;
        if smart {
            if progress {
                self.sched.scheduled[i] = now + 1;
                self.sched.next.push(u);
            } else {
                // The earliest cycle something it observes changes. No candidate is before
                // the next cycle, so the scan stops at one that is the next cycle.
                let soon = now + 1;
                let mut at = pw;
                'scan: {
                    if at == soon {
                        break 'scan;
                    }
                    for &f in &s.outputs {
                        let q = &self.fifos[f as usize];
                        // Room freed this cycle is seen by the writer from the next.
                        if q.pop_cycle == now {
                            at = soon;
                            break 'scan;
                        }
                        // A write port still busy with a long item frees up later.
                        let free = q.port_free_cycle();
                        if free > now {
                            at = at.min(free);
                        }
                    }
                    for &f in &s.inputs {
                        if let Some(a) = self.fifos[f as usize].next_arrival(now) {
                            at = at.min(a);
                        }
                    }
                }
                self.sched.scheduled[i] = NEVER;
                if at != NEVER {
                    self.sched.wake(now, u, at);
                }
            }
        }
        Some(progress)
    }

    /// Counters of unit `i` over cycles `< end`, including cycles it slept.
    fn counters_until(&self, i: usize, end: u64) -> UnitCounters {
        let s = &self.state[i];
        let mut c = s.counters;
        if end > s.accounted && s.last_tick != NEVER {
            add(&mut c, s.last_outcome, end - s.accounted);
        }
        c
    }

    /// Takes the samples due up to `upto` (one test per cycle when sampling is off).
    #[inline(always)]
    fn take_samples(&mut self, upto: u64) {
        if self.config.sample_every.is_some() && self.next_sample <= upto {
            self.take_samples_due(upto);
        }
    }

    #[inline(never)]
    fn take_samples_due(&mut self, upto: u64) {
        let Some(every) = self.config.sample_every else {
            return;
        };
        while self.next_sample <= upto {
            let c = self.next_sample;
            let sample = Sample {
                cycle: c,
                fifo_occupancy: self.fifos.iter().map(|q| q.words as u32).collect(),
                units: (0..self.units.len())
                    .map(|i| self.counters_until(i, c))
                    .collect(),
            };
            self.samples.push(sample);
            self.next_sample += every;
        }
    }

    /// Statistics of the run so far (complete once it ended).
    pub fn stats(&self) -> EngineStats {
        let end = self.now();
        let units = self
            .state
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let mut asleep = s.asleep;
                if s.last_tick != NEVER && self.config.mode == TickMode::Smart {
                    asleep += end.saturating_sub(s.accounted);
                }
                UnitStats {
                    name: s.name.clone(),
                    cycles: self.counters_until(i, end),
                    ticks: s.ticks,
                    asleep,
                    items_in: s.items_in,
                    items_out: s.items_out,
                }
            })
            .collect();
        let fifos = self
            .fifos
            .iter()
            .map(|q| {
                let w = &self.state.get(q.writer as usize);
                let mut refused = q.refused;
                if let Some(w) = w {
                    if w.last_tick != NEVER && q.refused_cycle == w.last_tick {
                        refused += end.saturating_sub(w.accounted) * u64::from(q.refused_in_cycle);
                    }
                }
                let histogram = q.hist_until(end);
                let total: u64 = histogram.iter().sum();
                let weighted: u64 = histogram
                    .iter()
                    .enumerate()
                    .map(|(k, n)| k as u64 * n)
                    .sum();
                FifoStats {
                    name: q.spec.name.clone(),
                    capacity: q.spec.capacity,
                    latency: q.spec.latency,
                    width: q.spec.width,
                    pushes: q.pushes,
                    words: q.words_pushed,
                    pops: q.pops,
                    refused_pushes: refused,
                    max_occupancy: histogram.iter().rposition(|&n| n > 0).unwrap_or(0) as u32,
                    mean_occupancy: if total == 0 {
                        0.0
                    } else {
                        weighted as f64 / total as f64
                    },
                    histogram,
                }
            })
            .collect();
        EngineStats {
            mode: self.config.mode,
            cycles: end,
            unit_ticks: self.unit_ticks,
            units,
            fifos,
        }
    }

    /// All units, in registration order.
    pub fn units(&self) -> &[U] {
        &self.units
    }
}

/// The observer of one run call and what it asked for.
struct Hooks<'o, M> {
    obs: Option<&'o mut dyn Observer<M>>,
    interest: Interest,
}

impl<M> Hooks<'_, M> {
    fn none() -> Self {
        Hooks {
            obs: None,
            interest: Interest::NONE,
        }
    }
}

/// The error of a unit that used a port it does not hold.
#[cold]
#[inline(never)]
fn misuse_error<M>(now: u64, unit: &str, fifos: &[Fifo<M>], f: u32, op: PortOp) -> SimError {
    SimError::PortMisuse {
        cycle: now,
        unit: unit.to_string(),
        fifo: fifos
            .get(f as usize)
            .map_or_else(|| format!("#{f}"), |q| q.spec.name.clone()),
        op,
    }
}

#[inline]
fn add(c: &mut UnitCounters, t: Tick, n: u64) {
    match t {
        Tick::Busy | Tick::Occupied => c.busy += n,
        Tick::StalledOutput => c.stalled_output += n,
        Tick::StarvedInput => c.starved_input += n,
        Tick::Idle => c.idle += n,
    }
}
